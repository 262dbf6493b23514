# The STM32F103ZE firmware (docs/FIRMWARE.md). Driven by the top Makefile's `firmware` target;
# usable on its own:
#   make -C device/firmware arm     the ARM image (build/arm/shieldcare-fw.{elf,bin,hex}) + size
#   make -C device/firmware host    the host build and the C unit tests (build/host/)
#   make -C device/firmware check   host, then run the C unit tests
#   make -C device/firmware clean
# Portable code (src/proto.c, board_logic.c, calib.c, app.c) is built for both; the hardware
# layer is src/hal_stm32.c on the board and host/hal_host.c (a pty + simulated plant) on Linux.

PYTHON ?= python3
CC ?= cc
ARM_PREFIX ?= arm-none-eabi-
BUILD := build
VECTORS_JSON := ../protocol_vectors.json

PORTABLE := src/proto.c src/board_logic.c src/calib.c src/app.c
HEADERS := $(wildcard src/*.h include/*.h tests/*.h)
WARN := -Wall -Wextra -Werror -Wshadow -Wconversion -Wno-sign-conversion

# --- host --------------------------------------------------------------------------------------
HOST_CFLAGS := -std=c11 -O2 -g $(WARN) -Isrc -I$(BUILD)/host -Itests
HOST_BIN := $(BUILD)/host/shieldcare-fw-host
HOST_TESTS := $(BUILD)/host/test_proto $(BUILD)/host/test_board_logic $(BUILD)/host/test_app

.PHONY: all arm host check clean
all: arm host

host: $(HOST_BIN) $(HOST_TESTS)

$(BUILD)/host:
	mkdir -p $@

$(BUILD)/host/vectors.h: $(VECTORS_JSON) tests/gen_vectors.py | $(BUILD)/host
	$(PYTHON) tests/gen_vectors.py $(VECTORS_JSON) $@

$(HOST_BIN): $(PORTABLE) host/hal_host.c $(HEADERS) | $(BUILD)/host
	$(CC) $(HOST_CFLAGS) -o $@ $(PORTABLE) host/hal_host.c

$(BUILD)/host/test_proto: tests/test_proto.c src/proto.c $(HEADERS) $(BUILD)/host/vectors.h
	$(CC) $(HOST_CFLAGS) -o $@ tests/test_proto.c src/proto.c

$(BUILD)/host/test_board_logic: tests/test_board_logic.c src/board_logic.c src/calib.c $(HEADERS) | $(BUILD)/host
	$(CC) $(HOST_CFLAGS) -o $@ tests/test_board_logic.c src/board_logic.c src/calib.c

$(BUILD)/host/test_app: tests/test_app.c $(PORTABLE) $(HEADERS) | $(BUILD)/host
	$(CC) $(HOST_CFLAGS) -o $@ tests/test_app.c $(PORTABLE)

check: host
	$(BUILD)/host/test_proto
	$(BUILD)/host/test_board_logic
	$(BUILD)/host/test_app

# --- ARM (Cortex-M3, no FPU) -------------------------------------------------------------------
ARM_CC := $(ARM_PREFIX)gcc
ARM_CFLAGS := -std=c11 -mcpu=cortex-m3 -mthumb -Os -g -ffreestanding -ffunction-sections \
  -fdata-sections -fno-common $(WARN) -Isrc -Iinclude
ARM_LDFLAGS := -nostdlib -T stm32f103ze.ld -Wl,--gc-sections -Wl,-Map=$(BUILD)/arm/shieldcare-fw.map
ARM_SRC := $(PORTABLE) src/hal_stm32.c src/main_stm32.c src/startup_stm32f103.c src/libc_min.c
ARM_ELF := $(BUILD)/arm/shieldcare-fw.elf

arm: $(ARM_ELF) $(BUILD)/arm/shieldcare-fw.bin $(BUILD)/arm/shieldcare-fw.hex
	$(ARM_PREFIX)size $(ARM_ELF)

$(BUILD)/arm:
	mkdir -p $@

# -lgcc: the compiler's own helpers (64-bit division in calib.c); still no C library
$(ARM_ELF): $(ARM_SRC) $(HEADERS) stm32f103ze.ld | $(BUILD)/arm
	$(ARM_CC) $(ARM_CFLAGS) $(ARM_LDFLAGS) -o $@ $(ARM_SRC) -lgcc

$(BUILD)/arm/shieldcare-fw.bin: $(ARM_ELF)
	$(ARM_PREFIX)objcopy -O binary $< $@

$(BUILD)/arm/shieldcare-fw.hex: $(ARM_ELF)
	$(ARM_PREFIX)objcopy -O ihex $< $@

clean:
	rm -rf $(BUILD)
