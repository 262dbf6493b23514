/* The portable firmware (app.c) on a fake hardware layer with a hand-driven clock: the session,
 * the frames it sends, and the rules app.c adds around the board logic (session timeout, lift
 * end switches and timeout, cycle overrun, watchdog report, FAULT rate limit) — deterministic,
 * unlike the real-time tests of tests/firmware/test_serial.py. */
#include <string.h>

#include "app.h"
#include "check.h"

/* --- the fake hardware ---------------------------------------------------------------------- */
static uint32_t now_us = 1000000u;
static uint8_t rx_buf[4096];
static size_t rx_len, rx_pos;
static uint8_t tx_buf[65536];
static size_t tx_len;
static struct hal_inputs inputs;
static struct bl_outputs outputs;

void hal_safe_outputs(void) { outputs = (struct bl_outputs){0, BL_VENT_MASK, 0}; }
void hal_init(void) {}
uint32_t hal_now_us(void) { return now_us; }
uint32_t hal_wait_cycle(void) { return 0; }
size_t hal_serial_read(uint8_t *buf, size_t max)
{
    size_t n = rx_len - rx_pos < max ? rx_len - rx_pos : max;
    memcpy(buf, rx_buf + rx_pos, n);
    rx_pos += n;
    if (rx_pos == rx_len)
        rx_pos = rx_len = 0;
    return n;
}
void hal_serial_write(const uint8_t *buf, size_t n)
{
    if (tx_len + n <= sizeof tx_buf) {
        memcpy(tx_buf + tx_len, buf, n);
        tx_len += n;
    }
}
static uint32_t serial_lost;
uint32_t hal_serial_lost(void) { return serial_lost; }
void hal_read_inputs(struct hal_inputs *in) { *in = inputs; }
void hal_set_outputs(const struct bl_outputs *out) { outputs = *out; }
void hal_watchdog_kick(void) {}
bool hal_reset_by_watchdog(void) { return false; }
void hal_board_id(uint8_t id[BOARD_ID_SIZE])
{
    for (int i = 0; i < BOARD_ID_SIZE; i++)
        id[i] = (uint8_t)(0xA0 + i);
}

/* --- host side: frames to the board, frames from it ---------------------------------------- */
static uint16_t host_seq;

static void host_send(uint8_t type, const uint8_t *payload, size_t len)
{
    rx_len += proto_build_frame(rx_buf + rx_len, host_seq++, type, payload, len);
}

static void hello(uint8_t version) { host_send(MSG_HELLO, &version, 1); }

static void command(uint16_t valve_mv, uint8_t mask, int8_t lift, uint8_t flags)
{
    uint8_t p[COMMAND_SIZE] = {(uint8_t)valve_mv, (uint8_t)(valve_mv >> 8), mask, (uint8_t)lift,
                               flags};
    host_send(MSG_COMMAND, p, sizeof p);
}

struct frame {
    uint16_t seq;
    uint8_t type, len;
    uint8_t payload[PROTO_MAX_PAYLOAD];
};

/* Split what the board sent into frames (unstuffed, CRC checked); clears the capture. */
static size_t board_frames(struct frame *out, size_t max)
{
    size_t n = 0;
    for (size_t i = 0; i < tx_len;) {
        CHECK(tx_buf[i] == PROTO_FLAG, "frame starts with a flag at %zu", i);
        uint8_t body[PROTO_MAX_BODY];
        size_t k = 0, j = i + 1;
        while (j < tx_len && tx_buf[j] != PROTO_FLAG && k < sizeof body) {
            uint8_t b = tx_buf[j++];
            body[k++] = b == PROTO_ESC ? (uint8_t)(tx_buf[j++] ^ PROTO_ESC_XOR) : b;
        }
        i = j;
        CHECK(k >= PROTO_OVERHEAD && k == body[0] + PROTO_OVERHEAD, "length %zu", k);
        uint16_t crc = (uint16_t)(body[k - 2] | body[k - 1] << 8);
        CHECK(proto_crc16(body, k - 2) == crc, "crc");
        if (n < max) {
            out[n].len = body[0];
            out[n].seq = (uint16_t)(body[1] | body[2] << 8);
            out[n].type = body[3];
            memcpy(out[n].payload, body + 4, body[0]);
        }
        n++;
    }
    tx_len = 0;
    return n;
}

static uint16_t u16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }

static struct app app;
static struct frame fr[64];

static void cycle(uint32_t missed)
{
    app_cycle(&app, missed);
    now_us += SENSOR_PERIOD_US;
}

static void boot(bool watchdog_reset)
{
    static const struct calib cal = CALIB_DEFAULT;
    tx_len = rx_len = rx_pos = 0;
    serial_lost = 0;
    host_seq = 100;
    memset(&inputs, 0, sizeof inputs);
    for (int i = 0; i < N_SENSORS; i++)
        inputs.raw[i] = calib_counts(&cal, 1000); /* 1 N everywhere */
    inputs.supply_raw = 1211;                     /* 118.3 kPa */
    inputs.lift_down = true;
    inputs.hatch_open = true;
    app_init(&app, now_us, watchdog_reset);
}

/* HELLO, then ACK_FAULTS (the boot DEADMAN): a running session, capture cleared */
static void open_session(void)
{
    hello(PROTO_VERSION);
    cycle(0);
    command(5000, 0, 0, CMD_FLAG_ACK_FAULTS);
    cycle(0);
    board_frames(fr, 0);
}

static void test_silent_until_hello_then_identify_ack_and_sensor(void)
{
    boot(false);
    for (int k = 0; k < 20; k++)
        cycle(0);
    CHECK_EQ(tx_len, 0, "silent before HELLO");
    CHECK_EQ(outputs.valve_mv, 0, "safe valve");
    CHECK_EQ(outputs.solenoid_mask, BL_VENT_MASK, "safe solenoids");
    hello(PROTO_VERSION);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK_EQ(n, 3, "IDENTIFY, ACK, SENSOR");
    CHECK(fr[0].type == MSG_IDENTIFY && fr[0].seq == 0 && fr[0].len == IDENTIFY_SIZE, "identify");
    CHECK_EQ(fr[0].payload[0], PROTO_VERSION, "protocol");
    CHECK_EQ(fr[0].payload[4], 0xA0, "board id");
    CHECK_EQ(u16(fr[0].payload + 16), FW_CAPABILITIES, "capabilities");
    CHECK_EQ(u16(fr[0].payload + 18), 5000, "sensor_period_us");
    CHECK_EQ(u16(fr[0].payload + 20), 50, "deadman_ms");
    CHECK_EQ(u16(fr[0].payload + 22), 9000, "force_ceiling_mn");
    CHECK(fr[1].type == MSG_ACK && fr[1].seq == 1, "ack");
    CHECK_EQ(u16(fr[1].payload), 100, "ack ref_seq");
    CHECK_EQ(fr[1].payload[3], ACK_OK, "ack result");
    CHECK(u16(fr[1].payload + 4) & ST_DEADMAN, "DEADMAN latched from reset");
    CHECK(fr[2].type == MSG_SENSOR && fr[2].seq == 2 && fr[2].len == SENSOR_SIZE, "sensor");
    int16_t mn = (int16_t)u16(fr[2].payload + 14);
    CHECK(mn >= 995 && mn <= 1005, "1 N within a count (5 mN): %d", mn);
    CHECK_EQ(u16(fr[2].payload + 44), 1183, "supply");
    CHECK_EQ(u16(fr[2].payload + 54), 0, "cmd_seq 0 until the first command");
}

static void test_commands_apply_and_cmd_seq_follows(void)
{
    boot(false);
    open_session();
    command(7500, 0x3, 0, 0);
    uint16_t seq = (uint16_t)(host_seq - 1);
    cycle(0);
    CHECK(outputs.valve_mv == 7500 && outputs.solenoid_mask == 0x3, "applied");
    CHECK(board_frames(fr, 64) == 1 && u16(fr[0].payload + 54) == seq, "cmd_seq");
}

static void test_version_mismatch_opens_no_session(void)
{
    boot(false);
    hello(2);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK(n == 2 && fr[1].type == MSG_ACK && fr[1].payload[3] == ACK_VERSION_MISMATCH, "refused");
    command(7500, 1, 0, CMD_FLAG_ACK_FAULTS);
    for (int k = 0; k < 5; k++)
        cycle(0);
    CHECK_EQ(board_frames(fr, 64), 0, "no SENSOR, no ACK");
    CHECK_EQ(app.counts.commands_ignored, 1, "command ignored");
    CHECK_EQ(outputs.solenoid_mask, BL_VENT_MASK, "still safe");
}

static void test_session_ends_after_1_s_without_host_frames(void)
{
    boot(false);
    open_session();
    for (int k = 0; k < 200; k++) /* 1.0 s: still in session (strictly longer ends it) */
        cycle(0);
    CHECK(app.session, "in session at 1 s");
    size_t n = board_frames(fr, 64);
    CHECK(n >= 200, "SENSOR frames (and the DEADMAN fault) sent: %zu", n);
    cycle(0);
    cycle(0);
    CHECK(!app.session, "session over");
    board_frames(fr, 0);
    cycle(0);
    CHECK_EQ(tx_len, 0, "silent again");
    CHECK(app.bl.latched & ST_DEADMAN, "and the deadman latched long before");
}

static size_t count_type(size_t n, uint8_t type, uint16_t code)
{
    size_t c = 0;
    for (size_t i = 0; i < n && i < 64; i++)
        if (fr[i].type == type && (type != MSG_FAULT || u16(fr[i].payload + 6) == code))
            c++;
    return c;
}

static void test_lift_stops_at_its_end_switch_and_after_20_s(void)
{
    boot(false);
    open_session();
    inputs.lift_down = false;
    command(5000, 0, -1, 0);
    cycle(0);
    CHECK_EQ(outputs.lift, -1, "lowering");
    CHECK(app.last.status & ST_LIFT_MOVING, "LIFT_MOVING");
    inputs.lift_down = true;
    command(5000, 0, -1, 0);
    cycle(0);
    CHECK_EQ(outputs.lift, 0, "stopped at the bottom switch");
    inputs.lift_down = false;
    uint32_t faults_before = app.counts.faults;
    size_t lift_faults = 0;
    for (uint32_t k = 0; k < LIFT_TIMEOUT_US / SENSOR_PERIOD_US + 5; k++) {
        command(5000, 0, 1, 0); /* raising, and the top switch never comes */
        cycle(0);
        lift_faults += count_type(board_frames(fr, 64), MSG_FAULT, FAULT_LIFT);
    }
    CHECK_EQ(outputs.lift, 0, "given up after 20 s");
    CHECK_EQ(lift_faults, 1, "FAULT LIFT once");
    CHECK_EQ(app.counts.faults - faults_before, 1, "no other fault");
    command(5000, 0, 0, 0);
    cycle(0);
    command(5000, 0, 1, 0);
    cycle(0);
    CHECK_EQ(outputs.lift, 1, "a new raise after a hold is allowed again");
}

static void test_an_overrun_sets_the_bit_and_reports_once(void)
{
    boot(false);
    open_session();
    command(5000, 0, 0, 0);
    app_cycle(&app, 2);
    now_us += 3 * SENSOR_PERIOD_US;
    size_t n = board_frames(fr, 64);
    CHECK(n == 2 && fr[0].type == MSG_SENSOR, "SENSOR then FAULT");
    CHECK(u16(fr[0].payload + 52) & FLT_OVERRUN, "OVERRUN bit");
    CHECK_EQ(count_type(n, MSG_FAULT, FAULT_CYCLE_OVERRUN), 1, "FAULT CYCLE_OVERRUN");
    command(5000, 0, 0, 0);
    cycle(0);
    CHECK(!(app.last.faults & FLT_OVERRUN), "live bit");
    CHECK_EQ(app.counts.overruns, 1, "counted");
}

static void test_watchdog_restart_reported_at_the_first_command(void)
{
    boot(true);
    hello(PROTO_VERSION);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK_EQ(count_type(n, MSG_FAULT, FAULT_WATCHDOG_RESET), 0, "not during the handshake");
    CHECK(u16(fr[2].payload + 52) & FLT_WATCHDOG, "WATCHDOG bit at once");
    command(5000, 0, 0, 0);
    cycle(0);
    CHECK_EQ(count_type(board_frames(fr, 64), MSG_FAULT, FAULT_WATCHDOG_RESET), 1, "reported");
    command(5000, 0, 0, 0);
    cycle(0);
    CHECK_EQ(count_type(board_frames(fr, 64), MSG_FAULT, FAULT_WATCHDOG_RESET), 0, "once");
}

static void test_fault_reports_at_most_10_per_second(void)
{
    boot(false);
    open_session();
    size_t faults = 0;
    for (int k = 0; k < 200; k++) { /* 1 s of sensor 0 flapping: 100 rising edges */
        inputs.raw[0] = k % 2 ? 0 : 1500;
        command(5000, 0, 0, 0);
        cycle(0);
        faults += count_type(board_frames(fr, 64), MSG_FAULT, FAULT_SENSOR_RANGE);
    }
    CHECK_EQ(faults, 10, "rate limited");
    CHECK(app.fault_rate.suppressed >= 80, "suppressed %u", app.fault_rate.suppressed);
}

static void test_estop_edge_and_ack_in_one_command_give_two_acks(void)
{
    boot(false);
    open_session();
    command(5000, 0, 0, CMD_FLAG_ESTOP | CMD_FLAG_ACK_FAULTS);
    uint16_t seq = (uint16_t)(host_seq - 1);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK(n >= 3 && fr[0].type == MSG_ACK && fr[1].type == MSG_ACK, "two ACKs first");
    CHECK(u16(fr[0].payload) == seq && fr[0].payload[3] == ACK_OK, "E-STOP's ACK first");
    CHECK(u16(fr[1].payload) == seq && fr[1].payload[3] == ACK_FAULT_PRESENT, "then FAULT_PRESENT");
    CHECK(u16(fr[1].payload + 4) & ST_ESTOP, "ACK.status shows ESTOP");
    CHECK_EQ(outputs.solenoid_mask, BL_VENT_MASK, "vented");
}

static bool outputs_safe(void)
{
    return outputs.valve_mv == 0 && outputs.solenoid_mask == BL_VENT_MASK && outputs.lift == 0;
}

/* The sample is judged before the outputs are driven: the cycle whose sample is above the
 * ceiling (or saturated) already drives the safe state, and its SENSOR frame shows CEILING. */
static void test_a_ceiling_trip_vents_in_the_same_cycle(void)
{
    static const struct calib cal = CALIB_DEFAULT;
    static const struct {
        int sensor;
        uint16_t raw;
        const char *what;
    } trips[] = {
        {2, 0, "9.5 N"}, /* raw filled in below */
        {4, 4090, "raw 4090 (saturated)"},
        {6, 4095, "raw 4095"},
    };
    for (size_t k = 0; k < sizeof trips / sizeof trips[0]; k++) {
        boot(false);
        open_session();
        inputs.lift_down = false; /* the lift may move: a command that drives everything */
        command(7500, 0x3, 1, 0);
        cycle(0);
        CHECK(outputs.valve_mv == 7500 && outputs.solenoid_mask == 0x3 && outputs.lift == 1,
              "%s: command applied", trips[k].what);
        board_frames(fr, 0);
        inputs.raw[trips[k].sensor] = trips[k].raw ? trips[k].raw : calib_counts(&cal, 9500);
        command(7500, 0x3, 1, 0);
        app_cycle(&app, 0);
        CHECK(outputs_safe(), "%s: safe outputs in the tripping cycle: %u mV mask %u lift %d",
              trips[k].what, outputs.valve_mv, outputs.solenoid_mask, outputs.lift);
        CHECK(app.applied.valve_mv == 0 && app.applied.solenoid_mask == BL_VENT_MASK &&
                  app.applied.lift == 0, "%s: applied", trips[k].what);
        size_t n = board_frames(fr, 64);
        CHECK(n >= 1 && fr[0].type == MSG_SENSOR && (u16(fr[0].payload + 50) & ST_CEILING),
              "%s: the SENSOR frame of the tripping cycle shows CEILING", trips[k].what);
        CHECK(!(u16(fr[0].payload + 50) & ST_LIFT_MOVING), "%s: lift not moving", trips[k].what);
        CHECK_EQ(count_type(n, MSG_FAULT, FAULT_FORCE_CEILING), 1, trips[k].what);
        now_us += SENSOR_PERIOD_US;
    }
}

/* PROTOCOL.md §13: latched at the first cycle with now - last command >= 50 ms: the tenth
 * cycle without a command, not the ninth; that cycle's frame shows it and drives safe. */
static void test_deadman_latches_on_the_tenth_cycle_without_a_command(void)
{
    boot(false);
    open_session();
    command(7500, 0x1, 0, 0);
    cycle(0); /* the command arrives: the deadman restarts at this cycle's time */
    board_frames(fr, 0);
    for (int k = 1; k <= 9; k++) {
        cycle(0);
        CHECK(!(app.bl.latched & ST_DEADMAN), "not latched after %d cycles (%d ms)", k, 5 * k);
        CHECK_EQ(outputs.valve_mv, 7500, "still applied");
    }
    CHECK_EQ(count_type(board_frames(fr, 64), MSG_FAULT, FAULT_DEADMAN), 0, "no fault yet");
    cycle(0);
    CHECK(app.bl.latched & ST_DEADMAN, "latched at the 10th cycle (50 ms)");
    CHECK(outputs_safe(), "vented in that cycle");
    size_t n = board_frames(fr, 64);
    CHECK(n >= 2 && fr[0].type == MSG_SENSOR && (u16(fr[0].payload + 50) & ST_DEADMAN),
          "its SENSOR frame shows DEADMAN");
    CHECK_EQ(count_type(n, MSG_FAULT, FAULT_DEADMAN), 1, "FAULT DEADMAN");
}

/* Only valid COMMANDs restart the deadman: bad payloads are counted and otherwise ignored. */
static void test_bad_payload_commands_leave_the_deadman_to_fire(void)
{
    static const uint8_t bad[][COMMAND_SIZE] = {
        {0x11, 0x27, 0x01, 0, 0},    /* valve 10001 mV */
        {0x4C, 0x1D, 0x11, 0, 0},    /* mask bit 4 */
        {0x4C, 0x1D, 0x01, 2, 0},    /* lift +2 */
        {0x4C, 0x1D, 0x01, 0, 0x04}, /* flag bit 2 */
    };
    boot(false);
    open_session();
    command(7500, 0x1, 0, 0);
    cycle(0);
    for (int k = 1; k <= 10; k++) {
        host_send(MSG_COMMAND, bad[k % 4], COMMAND_SIZE);
        uint8_t shortcmd[4] = {0x4C, 0x1D, 0x01, 0};
        host_send(MSG_COMMAND, shortcmd, sizeof shortcmd);
        cycle(0);
        CHECK_EQ((app.bl.latched & ST_DEADMAN) != 0, k == 10, "deadman at the 10th cycle");
    }
    CHECK(outputs_safe(), "vented");
    CHECK_EQ(app.rx.stats.bad_payload, 20, "bad payloads counted");
    CHECK_EQ(app.counts.commands, 2, "none of them taken as a command");
    CHECK(app.session, "the session itself goes on (host frames arrive)");
}

/* A re-HELLO: IDENTIFY + ACK(OK) again, session kept, latches NOT cleared (§8); its SEQ is
 * checked against the last host frame like any frame (the emulator's Decoder does the same). */
static void test_a_re_hello_keeps_the_latches(void)
{
    boot(false);
    open_session();
    command(7500, 0x1, 0, CMD_FLAG_ESTOP);
    cycle(0);
    CHECK(app.bl.latched & ST_ESTOP, "ESTOP latched");
    board_frames(fr, 0);
    uint32_t seq_errors = app.rx.stats.sequence_errors;
    host_seq = (uint16_t)(host_seq + 3); /* three host frames lost before the re-HELLO */
    hello(PROTO_VERSION);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK(n == 3 && fr[0].type == MSG_IDENTIFY && fr[1].type == MSG_ACK, "IDENTIFY, ACK");
    CHECK_EQ(fr[1].payload[3], ACK_OK, "OK");
    CHECK(u16(fr[1].payload + 4) & ST_ESTOP, "ACK.status still ESTOP");
    CHECK(app.bl.latched & ST_ESTOP, "still latched");
    CHECK(outputs_safe(), "still safe");
    CHECK_EQ(app.rx.stats.sequence_errors - seq_errors, 1, "the re-HELLO's gap is counted");
    command(7500, 0x1, 0, 0);
    cycle(0);
    CHECK_EQ(app.rx.stats.sequence_errors - seq_errors, 1, "the next frame follows it");
    CHECK(app.bl.latched & ST_ESTOP, "a command without ACK_FAULTS does not clear it");
    CHECK(outputs_safe(), "safe");
    /* the deadman's latch too */
    for (int k = 0; k < 10; k++)
        cycle(0);
    CHECK(app.bl.latched & ST_DEADMAN, "deadman");
    hello(PROTO_VERSION);
    cycle(0);
    CHECK(app.bl.latched & ST_DEADMAN, "a re-HELLO keeps DEADMAN");
}

static size_t count_acks(size_t n, uint8_t ref_type)
{
    size_t c = 0;
    for (size_t i = 0; i < n && i < 64; i++)
        if (fr[i].type == MSG_ACK && fr[i].payload[2] == ref_type)
            c++;
    return c;
}

/* COMMAND ACKs: at most 10 in any sliding second; HELLOs are always answered. */
static void test_command_acks_are_limited_hello_acks_are_not(void)
{
    boot(false);
    open_session();
    for (int k = 0; k < 200; k++) { /* 1 s: the open_session ACK leaves the window */
        command(5000, 0, 0, 0);
        cycle(0);
    }
    board_frames(fr, 0);
    size_t cmd_acks = 0, hello_acks = 0, identifies = 0;
    for (int k = 0; k < 30; k++) {
        command(5000, 0, 0, CMD_FLAG_ACK_FAULTS);
        hello(PROTO_VERSION);
        cycle(0);
        size_t n = board_frames(fr, 64);
        cmd_acks += count_acks(n, MSG_COMMAND);
        hello_acks += count_acks(n, MSG_HELLO);
        identifies += count_type(n, MSG_IDENTIFY, 0);
    }
    CHECK_EQ(cmd_acks, 10, "COMMAND ACKs in 150 ms");
    CHECK_EQ(hello_acks, 30, "every HELLO answered");
    CHECK_EQ(identifies, 30, "every HELLO's IDENTIFY");
    CHECK_EQ(app.ack_rate.suppressed, 20, "suppressed");
    for (int k = 0; k < 200; k++) { /* the window slides on */
        command(5000, 0, 0, 0);
        cycle(0);
    }
    board_frames(fr, 0);
    command(5000, 0, 0, CMD_FLAG_ACK_FAULTS);
    cycle(0);
    CHECK_EQ(count_acks(board_frames(fr, 64), MSG_COMMAND), 1, "answered again after 1 s");
}

/* The host repeats E-STOP in every command while it holds: only the rising edge is answered. */
static void test_repeated_estops_get_no_ack(void)
{
    boot(false);
    open_session();
    command(7500, 0x1, 0, CMD_FLAG_ESTOP);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK_EQ(count_acks(n, MSG_COMMAND), 1, "the edge's ACK");
    CHECK_EQ(count_type(n, MSG_FAULT, FAULT_ESTOP), 1, "the edge's FAULT");
    size_t acks = 0, estop_faults = 0;
    for (int k = 0; k < 50; k++) {
        command(7500, 0x1, 0, CMD_FLAG_ESTOP);
        cycle(0);
        n = board_frames(fr, 64);
        acks += count_acks(n, MSG_COMMAND);
        estop_faults += count_type(n, MSG_FAULT, FAULT_ESTOP);
        CHECK(outputs_safe(), "safe while held");
    }
    CHECK_EQ(acks, 0, "repeats: no ACK");
    CHECK_EQ(estop_faults, 0, "repeats: no FAULT");
    CHECK_EQ(app.ack_rate.suppressed, 0, "not merely rate limited");
}

/* A frame the full TX ring (or a byte the full RX ring) lost: fault bit OVERRUN in the next
 * report and FAULT CYCLE_OVERRUN on its rising edge; live, like the cycle overrun. */
static void test_lost_serial_data_sets_overrun(void)
{
    boot(false);
    open_session();
    serial_lost += 2;
    command(5000, 0, 0, 0);
    cycle(0);
    size_t n = board_frames(fr, 64);
    CHECK(n >= 1 && fr[0].type == MSG_SENSOR && (u16(fr[0].payload + 52) & FLT_OVERRUN),
          "OVERRUN bit");
    CHECK_EQ(count_type(n, MSG_FAULT, FAULT_CYCLE_OVERRUN), 1, "FAULT");
    CHECK_EQ(app.counts.serial_lost, 2, "counted");
    CHECK_EQ(app.counts.overruns, 0, "not a cycle overrun");
    command(5000, 0, 0, 0);
    cycle(0);
    CHECK(!(app.last.faults & FLT_OVERRUN), "live bit");
}

int main(void)
{
    test_silent_until_hello_then_identify_ack_and_sensor();
    test_commands_apply_and_cmd_seq_follows();
    test_version_mismatch_opens_no_session();
    test_session_ends_after_1_s_without_host_frames();
    test_lift_stops_at_its_end_switch_and_after_20_s();
    test_an_overrun_sets_the_bit_and_reports_once();
    test_watchdog_restart_reported_at_the_first_command();
    test_fault_reports_at_most_10_per_second();
    test_estop_edge_and_ack_in_one_command_give_two_acks();
    test_a_ceiling_trip_vents_in_the_same_cycle();
    test_deadman_latches_on_the_tenth_cycle_without_a_command();
    test_bad_payload_commands_leave_the_deadman_to_fire();
    test_a_re_hello_keeps_the_latches();
    test_command_acks_are_limited_hello_acks_are_not();
    test_repeated_estops_get_no_ack();
    test_lost_serial_data_sets_overrun();
    return check_summary("test_app");
}
