/* The hardware layer: what the portable firmware (app.c) needs from a board. Two
 * implementations: hal_stm32.c (registers of the STM32F103ZE) and host/hal_host.c (a pty and a
 * simulated plant, for the tests against the service's SerialBoard). */
#ifndef HAL_H
#define HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "board_logic.h"

struct hal_inputs {
    uint16_t raw[N_SENSORS];    /* pressure sensors, 12-bit counts */
    uint16_t supply_raw;        /* supply gauge */
    uint16_t stroke_raw[N_JOINTS]; /* cylinder stroke potentiometers */
    bool lift_up, lift_down;    /* end switches reached */
    bool hatch_open;
};

/* The safe state (valve 0 V, every solenoid open, lift stopped) on the output pins. Callable
 * first thing at reset, before the clocks are set up. */
void hal_safe_outputs(void);
/* Board only (hal_stm32.c; the fault handlers): the safe outputs, the watchdog started if it
 * was not, and wait for it to reset the board. Registers only, any stack. */
__attribute__((noreturn)) void hal_fault_stop(void);
/* Clocks, GPIO, ADC, DAC, USART, timers, watchdog. */
void hal_init(void);
/* The free-running µs clock (wraps every 2^32 µs). */
uint32_t hal_now_us(void);
/* Block until the next 5 ms cycle; returns how many cycle ticks were missed (0 = on time). */
uint32_t hal_wait_cycle(void);
/* Host bytes received since the last call, at most max; never blocks. */
size_t hal_serial_read(uint8_t *buf, size_t max);
/* Queue one whole frame to the host; never blocks. A frame that does not fit is dropped whole
 * (never half a frame on the wire) and counted. */
void hal_serial_write(const uint8_t *buf, size_t n);
/* Since reset: frames dropped by hal_serial_write plus bytes lost to a full receive buffer. */
uint32_t hal_serial_lost(void);
void hal_read_inputs(struct hal_inputs *in);
void hal_set_outputs(const struct bl_outputs *out);
void hal_watchdog_kick(void);
/* The last reset came from the independent watchdog. */
bool hal_reset_by_watchdog(void);
void hal_board_id(uint8_t id[BOARD_ID_SIZE]);

#endif
