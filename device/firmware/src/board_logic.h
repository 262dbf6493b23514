/* The board's own safety logic: a transcription of device/board_logic.py (PROTOCOL.md §8, §13).
 * Deadman, force ceiling (a saturated reading counts as above it), E-STOP latch, ACK_FAULTS,
 * sensor and supply fault bits, hatch interlock, FAULT notices on rising edges, and the sliding
 * 1 s rate limit of FAULT and ACK frames. Pure: the caller hands in the board time in µs (a
 * wrapping u32, compared by differences) and does all the I/O. */
#ifndef BOARD_LOGIC_H
#define BOARD_LOGIC_H

#include <stdbool.h>
#include <stdint.h>

#include "proto.h"

/* Status bits (SENSOR.status) */
#define ST_LIFT_DOWN 0x0001u
#define ST_LIFT_UP 0x0002u
#define ST_LIFT_MOVING 0x0004u
#define ST_DEADMAN 0x0008u
#define ST_ESTOP 0x0010u
#define ST_CEILING 0x0020u
#define ST_HATCH_OPEN 0x0040u
#define ST_LATCHES (ST_DEADMAN | ST_ESTOP | ST_CEILING)

/* Fault bits (SENSOR.faults): bits 0..6 are the sensors */
#define FLT_SUPPLY 0x0080u
#define FLT_WATCHDOG 0x0100u
#define FLT_OVERRUN 0x0200u

#define BL_DEADMAN_US 50000u
#define BL_CEILING_MN 9000 /* a margin above the host's 8 N, so the host trips first */
#define BL_SUPPLY_MIN_DKPA 600u  /* 60 kPa: wider than the host's 80..140 kPa */
#define BL_SUPPLY_MAX_DKPA 2000u /* 200 kPa */
#define BL_VENT_VALVE_MV 0u      /* safe state: valve fully towards retraction ... */
#define BL_VENT_MASK 0x0Fu       /* ... every cylinder open to it, lift held */
#define BL_NOTICES 16
#define BL_RATE_MAX 10

struct bl_config {
    uint32_t deadman_us;
    int32_t ceiling_mn; /* strictly above trips: 9000 mN does not */
    uint16_t supply_min_dkpa, supply_max_dkpa;
};

#define BL_CONFIG_DEFAULT {BL_DEADMAN_US, BL_CEILING_MN, BL_SUPPLY_MIN_DKPA, BL_SUPPLY_MAX_DKPA}

struct bl_outputs {
    uint16_t valve_mv;
    uint8_t solenoid_mask;
    int8_t lift;
};

struct bl_notice {
    uint16_t code, faults;
    char text[FAULT_TEXT_MAX + 1];
};

/* At most BL_RATE_MAX events in any sliding window_us. */
struct bl_rate {
    uint32_t window_us;
    uint32_t times[BL_RATE_MAX];
    unsigned head, count;
    uint32_t suppressed;
};

struct board_logic {
    struct bl_config cfg;
    uint16_t latched;   /* ST_DEADMAN | ST_ESTOP | ST_CEILING */
    uint16_t cmd_seq;   /* SEQ of the last valid COMMAND taken */
    uint16_t faults;    /* fault bits of the last report */
    uint16_t sticky;    /* FLT_WATCHDOG after a watchdog reset, until an ACK_FAULTS */
    bool overrun;       /* the current cycle overran (set by the caller before bl_report) */
    bool hatch_open;
    uint32_t last_cmd_us;
    bool have_cmd;
    struct proto_command commanded;
    bool over_ceiling;  /* a force above the ceiling in the last report */
    struct bl_notice notices[BL_NOTICES];
    unsigned n_head, n_count;
    uint32_t notices_lost;
};

/* Reset: DEADMAN latched, safe outputs, cmd_seq 0. */
void bl_init(struct board_logic *bl, const struct bl_config *cfg, uint32_t now_us);
/* After a reset by the watchdog: fault bit WATCHDOG in every report until an ACK_FAULTS. */
void bl_watchdog_reset(struct board_logic *bl);
/* Queue a FAULT notice (code, text) with the current fault bits. */
void bl_notify(struct board_logic *bl, uint16_t code, const char *text);
uint16_t bl_status(const struct board_logic *bl);
/* §8 steps 1-5 for one valid COMMAND; the ACK results it earns into acks[], their number. */
unsigned bl_on_command(struct board_logic *bl, const struct proto_command *cmd, uint32_t now_us,
                       uint8_t acks[2]);
/* The deadman: no valid command for deadman_us -> DEADMAN latched. */
void bl_tick(struct board_logic *bl, uint32_t now_us);
/* What to drive now: the host's command, or the safe state while anything is latched. */
struct bl_outputs bl_outputs(const struct board_logic *bl);
/* Judge a measured report (raw, force_mn, supply_dkpa filled in): ceiling, sensor and supply
 * faults; then OR in the board's status, set faults and cmd_seq. */
void bl_report(struct board_logic *bl, struct proto_sensor *s);
/* Pop the oldest pending FAULT notice; false when none. */
bool bl_take_notice(struct board_logic *bl, struct bl_notice *out);

void bl_rate_init(struct bl_rate *r, uint32_t window_us);
/* Forget the events older than the window; call it at least every 2^31 µs (app.c: every
 * cycle), or an entry 2^32 µs old looks recent again and suppresses a FAULT or an ACK. */
void bl_rate_expire(struct bl_rate *r, uint32_t now_us);
bool bl_rate_allow(struct bl_rate *r, uint32_t now_us);

#endif
