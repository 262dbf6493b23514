/* The firmware proper, portable: the session (HELLO/IDENTIFY/ACK), the 200 Hz board cycle and
 * the safety logic, over the hardware layer of hal.h. main_stm32.c and host/hal_host.c only
 * call app_init() once and app_cycle() every 5 ms. */
#ifndef APP_H
#define APP_H

#include "board_logic.h"
#include "calib.h"
#include "hal.h"
#include "proto.h"

#define FW_MAJOR 1
#define FW_MINOR 0
#define FW_PATCH 0
#define SENSOR_PERIOD_US 5000u
#define SESSION_TIMEOUT_US 1000000u /* no valid host frame for 1 s: stop sending */
#define LIFT_TIMEOUT_US 20000000u   /* the lift must reach its end switch within 20 s */
#define REPORT_WINDOW_US 1000000u   /* FAULT and ACK frames: at most 10 per second each */

#define CAP_HATCH_INPUT 0x0001u
#define CAP_LIFT_LIMITS 0x0002u
#define CAP_SUPPLY_SENSOR 0x0004u
#define CAP_FORCE_CEILING 0x0008u
#define FW_CAPABILITIES (CAP_HATCH_INPUT | CAP_LIFT_LIMITS | CAP_SUPPLY_SENSOR | CAP_FORCE_CEILING)

struct app_counts {
    uint32_t cycles, sensor_frames, hellos, commands, commands_ignored, acks, faults;
    uint32_t overruns;
    uint32_t serial_lost; /* frames dropped from the full TX ring + bytes lost to the full RX ring */
};

struct app {
    struct proto_rx rx;
    struct board_logic bl;
    struct bl_rate ack_rate, fault_rate;
    struct proto_identify id;
    struct calib cal[N_SENSORS];
    bool session, watchdog_reported;
    uint32_t last_host_us;
    uint16_t tx_seq;
    int8_t lift_dir;        /* the lift direction being driven, for its timeout */
    uint32_t lift_start_us;
    bool lift_timed_out;
    uint16_t lift_status;   /* ST_LIFT_* of the last cycle (for ACK.status) */
    struct bl_outputs applied;
    struct proto_sensor last;
    struct app_counts counts;
    uint32_t serial_lost;   /* hal_serial_lost() at the last cycle */
};

void app_init(struct app *a, uint32_t now_us, bool watchdog_reset);
/* One board cycle; missed = cycle ticks missed before it (an overrun). */
void app_cycle(struct app *a, uint32_t missed);

#endif
