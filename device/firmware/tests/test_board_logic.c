/* The C board logic against the behaviours of tests/device/test_board_logic.py (one function
 * per Python test, same names), plus the calibration against device/calibration.py. */
#include <string.h>

#include "board_logic.h"
#include "calib.h"
#include "check.h"

static const struct bl_config CFG = BL_CONFIG_DEFAULT;

static struct proto_command cmd(uint16_t seq, uint16_t valve_mv, uint8_t mask, int8_t lift,
                                bool estop, bool ack)
{
    return (struct proto_command){seq, valve_mv, mask, lift,
                                  (uint8_t)((estop ? CMD_FLAG_ESTOP : 0) |
                                            (ack ? CMD_FLAG_ACK_FAULTS : 0))};
}

static struct proto_command plain(uint16_t seq) { return cmd(seq, 6000, 1, 0, false, false); }

/* test_board_logic.py's frame(): every force the same, raw 1000, supply 120 kPa, LIFT_UP */
static struct proto_sensor frame(int16_t force_mn, uint16_t raw, uint16_t supply_dkpa,
                                 int nan_at)
{
    struct proto_sensor s = {0};
    for (int i = 0; i < N_SENSORS; i++) {
        s.raw[i] = raw;
        s.force_mn[i] = i == nan_at ? FORCE_NAN_MN : force_mn;
    }
    s.supply_dkpa = supply_dkpa;
    s.status = ST_LIFT_UP;
    return s;
}

static struct proto_sensor ok_frame(int16_t force_mn) { return frame(force_mn, 1000, 1200, -1); }

static unsigned take_codes(struct board_logic *bl, uint16_t *codes, struct bl_notice *last)
{
    unsigned n = 0;
    struct bl_notice x;
    while (bl_take_notice(bl, &x)) {
        if (n < 8)
            codes[n] = x.code;
        n++;
        if (last)
            *last = x;
    }
    return n;
}

static void drain(struct board_logic *bl) { take_codes(bl, (uint16_t[8]){0}, NULL); }

static void running(struct board_logic *bl, uint32_t now)
{
    uint8_t acks[2];
    bl_init(bl, &CFG, 0);
    struct proto_command c = cmd(1, 6000, 1, 0, false, true);
    CHECK(bl_on_command(bl, &c, now, acks) == 1 && acks[0] == ACK_OK, "boot ack");
    drain(bl);
}

static unsigned on(struct board_logic *bl, struct proto_command c, uint32_t now, uint8_t *acks)
{
    return bl_on_command(bl, &c, now, acks);
}

static bool is_vent(struct bl_outputs o)
{
    return o.valve_mv == BL_VENT_VALVE_MV && o.solenoid_mask == BL_VENT_MASK && o.lift == 0;
}

static void test_boots_latched_in_the_vent_state_not_the_locked_one(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    bl_init(&bl, &CFG, 0);
    CHECK_EQ(bl.latched, ST_DEADMAN, "boot latch");
    struct bl_outputs o = bl_outputs(&bl);
    CHECK(is_vent(o) && o.solenoid_mask == 0x0F && o.valve_mv < 5000, "boot outputs vent");
    CHECK_EQ(on(&bl, plain(7), 0, acks), 0, "no ack");
    CHECK(is_vent(bl_outputs(&bl)) && bl.cmd_seq == 7, "command without ACK_FAULTS");
}

static void test_acknowledged_commands_are_applied_and_echoed(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    running(&bl, 0);
    CHECK_EQ(on(&bl, cmd(2, 6250, 0x5, -1, false, false), 5000, acks), 0, "no ack");
    struct bl_outputs o = bl_outputs(&bl);
    CHECK(o.valve_mv == 6250 && o.solenoid_mask == 0x5 && o.lift == -1, "applied");
    struct proto_sensor s = ok_frame(1000);
    bl_report(&bl, &s);
    CHECK_EQ(s.cmd_seq, 2, "cmd_seq");
    CHECK_EQ(s.status, ST_LIFT_UP | ST_HATCH_OPEN, "status");
    uint16_t codes[8];
    CHECK_EQ(take_codes(&bl, codes, NULL), 0, "no notices");
}

static void test_deadman_fires_after_50_ms_without_a_command_and_latches(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    uint16_t codes[8];
    running(&bl, 0);
    bl_tick(&bl, BL_DEADMAN_US - 5000);
    CHECK_EQ(bl.latched, 0, "before 50 ms");
    bl_tick(&bl, BL_DEADMAN_US);
    CHECK_EQ(bl.latched, ST_DEADMAN, "at 50 ms");
    struct bl_notice last;
    CHECK(take_codes(&bl, codes, &last) == 1 && codes[0] == FAULT_DEADMAN, "DEADMAN notice");
    CHECK(strcmp(last.text, "no command for 50 ms: vented") == 0, "text '%s'", last.text);
    CHECK(is_vent(bl_outputs(&bl)), "vented");
    on(&bl, plain(2), BL_DEADMAN_US + 5000, acks);
    CHECK(is_vent(bl_outputs(&bl)), "still venting");
    bl_tick(&bl, BL_DEADMAN_US * 3);
    CHECK_EQ(take_codes(&bl, codes, NULL), 0, "no second report");
    CHECK(on(&bl, cmd(3, 6000, 1, 0, false, true), BL_DEADMAN_US * 3, acks) == 1 &&
              acks[0] == ACK_OK, "acknowledged");
    struct bl_outputs o = bl_outputs(&bl);
    CHECK(o.valve_mv == 6000 && o.solenoid_mask == 1, "applied again");
}

static void test_each_command_restarts_the_deadman(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    running(&bl, 0);
    for (uint32_t k = 1; k < 40; k++) {
        on(&bl, plain((uint16_t)(k + 1)), k * 45000u, acks);
        bl_tick(&bl, k * 45000u + 40000u);
    }
    CHECK_EQ(bl.latched, 0, "never latched");
    /* the clock wraps every 2^32 µs: differences, not comparisons */
    running(&bl, 0xFFFFFFF0u);
    bl_tick(&bl, 0xFFFFFFF0u + 40000u);
    CHECK_EQ(bl.latched, 0, "across the wrap");
    bl_tick(&bl, 0xFFFFFFF0u + BL_DEADMAN_US);
    CHECK_EQ(bl.latched, ST_DEADMAN, "deadman across the wrap");
}

static void test_force_ceiling_vents_and_stays_latched_while_the_force_is_there(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    uint16_t codes[8];
    struct bl_notice last;
    running(&bl, 0);
    struct proto_sensor s = ok_frame(9000); /* at the ceiling: not above it */
    bl_report(&bl, &s);
    CHECK_EQ(bl.latched, 0, "9.000 N");
    s = ok_frame(9200);
    bl_report(&bl, &s);
    CHECK(bl.latched == ST_CEILING && (s.status & ST_CEILING), "tripped");
    CHECK(take_codes(&bl, codes, &last) == 1 && codes[0] == FAULT_FORCE_CEILING, "notice");
    CHECK(strstr(last.text, "9.2 N") != NULL, "text '%s'", last.text);
    CHECK(is_vent(bl_outputs(&bl)), "vented");
    CHECK(on(&bl, cmd(2, 6000, 1, 0, false, true), 0, acks) == 1 && acks[0] == ACK_FAULT_PRESENT,
          "force still there");
    s = ok_frame(3000);
    bl_report(&bl, &s);
    CHECK(on(&bl, cmd(3, 6000, 1, 0, false, true), 0, acks) == 1 && acks[0] == ACK_OK, "ok");
    CHECK_EQ(bl.latched, 0, "cleared");
}

static void test_a_saturated_sensor_counts_as_above_the_ceiling(void)
{
    struct board_logic bl;
    running(&bl, 0);
    struct proto_sensor s = frame(FORCE_NAN_MN, 4095, 1200, -1);
    bl_report(&bl, &s);
    CHECK_EQ(bl.latched, ST_CEILING, "saturated");
    CHECK_EQ(s.faults, 0x7F, "every force NaN");
    /* the real conversion agrees: 4095 counts is NaN, saturated */
    struct calib c = CALIB_DEFAULT;
    CHECK_EQ(calib_force_mn(&c, 4095), FORCE_NAN_MN, "4095 -> NaN");
}

/* One sensor at raw 4090 (the first saturated count), its force as the calibration gives it
 * (NaN), the others at 1 N: that alone trips; 4089 (a valid ~16.65 N) trips as a force. */
static void test_raw_4090_alone_trips_the_ceiling(void)
{
    struct board_logic bl;
    struct calib c = CALIB_DEFAULT;
    running(&bl, 0);
    struct proto_sensor s = ok_frame(1000);
    s.raw[5] = 4090;
    s.force_mn[5] = calib_force_mn(&c, 4090);
    CHECK_EQ(s.force_mn[5], FORCE_NAN_MN, "4090 -> NaN");
    bl_report(&bl, &s);
    CHECK_EQ(bl.latched, ST_CEILING, "raw 4090 alone trips");
    CHECK(s.status & ST_CEILING, "reported in this same frame");
    CHECK(is_vent(bl_outputs(&bl)), "vent");
    struct bl_notice last;
    uint16_t codes[8];
    take_codes(&bl, codes, &last);
    CHECK(codes[0] == FAULT_FORCE_CEILING && strcmp(last.text, "P3,2 no valid reading") == 0,
          "ceiling first, then the sensor's own fault: %s", last.text);
    /* a NaN from the low end (unplugged, raw < 200) is a sensor fault, not a ceiling */
    running(&bl, 0);
    s = ok_frame(1000);
    s.raw[5] = 199;
    s.force_mn[5] = calib_force_mn(&c, 199);
    bl_report(&bl, &s);
    CHECK_EQ(bl.latched, 0, "raw 199: no ceiling");
    CHECK_EQ(s.faults, 1u << 5, "raw 199: sensor fault");
}

static void test_nan_sensors_and_supply_set_fault_bits_reported_on_the_rising_edge(void)
{
    struct board_logic bl;
    uint16_t codes[8];
    running(&bl, 0);
    struct proto_sensor s = frame(1000, 1000, 1200, 2);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, 0x0004, "SENSOR_2");
    CHECK(take_codes(&bl, codes, NULL) == 1 && codes[0] == FAULT_SENSOR_RANGE, "notice");
    s = frame(1000, 1000, 1200, 2);
    bl_report(&bl, &s);
    CHECK_EQ(take_codes(&bl, codes, NULL), 0, "no repeat");
    s = ok_frame(1000);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, 0, "live, not latched");
    s = frame(1000, 1000, 300, -1);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, FLT_SUPPLY, "supply 30 kPa");
    CHECK(take_codes(&bl, codes, NULL) == 1 && codes[0] == FAULT_SUPPLY_RANGE, "notice");
    s = frame(1000, 1000, 2001, -1);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, FLT_SUPPLY, "supply 200.1 kPa");
    s = frame(1000, 1000, 600, -1);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, 0, "supply 60 kPa is in range");
    CHECK_EQ(bl.latched, 0, "the host decides");
}

static void test_estop_latches_acks_its_rising_edge_and_clears_only_without_the_flag(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    uint16_t codes[8];
    running(&bl, 0);
    CHECK(on(&bl, cmd(2, 6000, 1, 0, true, false), 0, acks) == 1 && acks[0] == ACK_OK, "edge");
    CHECK(bl.latched == ST_ESTOP && is_vent(bl_outputs(&bl)), "latched, vented");
    CHECK(take_codes(&bl, codes, NULL) == 1 && codes[0] == FAULT_ESTOP, "notice");
    CHECK_EQ(on(&bl, cmd(3, 6000, 1, 0, true, false), 0, acks), 0, "repeat: no ACK");
    CHECK_EQ(on(&bl, plain(4), 0, acks), 0, "released");
    CHECK_EQ(bl.latched, ST_ESTOP, "still latched");
    CHECK(on(&bl, cmd(5, 6000, 1, 0, true, true), 0, acks) == 1 && acks[0] == ACK_FAULT_PRESENT,
          "ack with the flag");
    CHECK(on(&bl, cmd(6, 6000, 1, 0, false, true), 0, acks) == 1 && acks[0] == ACK_OK, "ack");
    CHECK(bl.latched == 0 && bl_outputs(&bl).valve_mv == 6000, "cleared");
}

static void test_estop_and_ack_in_one_command_on_the_rising_edge(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    running(&bl, 0);
    CHECK(on(&bl, cmd(2, 6000, 1, 0, true, true), 0, acks) == 2 && acks[0] == ACK_OK &&
              acks[1] == ACK_FAULT_PRESENT, "OK then FAULT_PRESENT");
}

static void test_the_plant_never_gets_the_estop_flag(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    running(&bl, 0);
    on(&bl, cmd(2, 10000, 0, 1, true, false), 0, acks);
    CHECK(is_vent(bl_outputs(&bl)), "only the safe state reaches the actuators");
}

static void test_hatch_interlock_blocks_raising_only(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    running(&bl, 0);
    bl.hatch_open = false;
    on(&bl, cmd(2, 6000, 1, 1, false, false), 0, acks);
    CHECK_EQ(bl_outputs(&bl).lift, 0, "raise held");
    on(&bl, cmd(3, 6000, 1, -1, false, false), 0, acks);
    CHECK_EQ(bl_outputs(&bl).lift, -1, "lower applied");
    CHECK(!(bl_status(&bl) & ST_HATCH_OPEN), "status");
}

static void test_rate_limiter_allows_ten_per_second(void)
{
    struct bl_rate r;
    bl_rate_init(&r, 1000000u);
    for (uint32_t k = 0; k < 12; k++)
        CHECK_EQ(bl_rate_allow(&r, k * 1000u), k < 10, "first twelve");
    CHECK_EQ(r.suppressed, 2, "suppressed");
    CHECK(bl_rate_allow(&r, 1000000u) && !bl_rate_allow(&r, 1000500u), "sliding");
    CHECK(bl_rate_allow(&r, 1002000u), "sliding 2");
}

/* Entries are compared by wrapping u32 differences: expired every cycle, ten events stay
 * forgotten even 2^32 µs (71.6 min) later, where the difference alone would look recent. */
static void test_rate_limiter_expiry_survives_the_clock_wrap(void)
{
    struct bl_rate r, unexpired;
    uint32_t t0 = 4000000000u;
    bl_rate_init(&r, 1000000u);
    for (uint32_t k = 0; k < 10; k++)
        CHECK(bl_rate_allow(&r, t0 + k), "ten at t0");
    unexpired = r;
    uint64_t t = t0;
    for (; t < (uint64_t)t0 + 0x100000000ull + 5u; t += 5000u) /* a cycle's expiry */
        bl_rate_expire(&r, (uint32_t)t);
    CHECK_EQ(r.count, 0, "all expired");
    CHECK(bl_rate_allow(&r, (uint32_t)t), "allowed after the wrap");
    /* the failure this prevents: without the expiry the stale entries look 5 µs old */
    CHECK(!bl_rate_allow(&unexpired, (uint32_t)(t0 + 5u)), "stale entries would suppress");
}

static void test_watchdog_reset_is_reported_until_acknowledged(void)
{
    struct board_logic bl;
    uint8_t acks[2];
    bl_init(&bl, &CFG, 0);
    bl_watchdog_reset(&bl);
    struct proto_sensor s = ok_frame(1000);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, FLT_WATCHDOG, "WATCHDOG bit");
    on(&bl, cmd(1, 5000, 0, 0, false, true), 0, acks);
    s = ok_frame(1000);
    bl_report(&bl, &s);
    CHECK_EQ(s.faults, 0, "cleared by ACK_FAULTS");
}

static void test_notices_overflow_drops_the_oldest(void)
{
    struct board_logic bl;
    bl_init(&bl, &CFG, 0);
    for (int k = 0; k < BL_NOTICES + 3; k++)
        bl_notify(&bl, (uint16_t)k, "x");
    struct bl_notice n;
    CHECK(bl_take_notice(&bl, &n) && n.code == 3, "oldest kept is #3, got %u", n.code);
    CHECK_EQ(bl.notices_lost, 3, "lost");
}

/* device/calibration.py: counts = 195.298 F + 837.397, valid 200..4089, rounding to nearest */
static void test_calibration(void)
{
    struct calib c = CALIB_DEFAULT;
    CHECK_EQ(calib_force_mn(&c, 2009), 5999, "2009");
    CHECK_EQ(calib_force_mn(&c, 836), -7, "836");
    CHECK_EQ(calib_force_mn(&c, 845), 39, "845");
    CHECK_EQ(calib_force_mn(&c, RAW_MIN_VALID - 1), FORCE_NAN_MN, "below range");
    CHECK(calib_force_mn(&c, RAW_MIN_VALID) != FORCE_NAN_MN, "lowest valid");
    CHECK(calib_force_mn(&c, RAW_MAX_VALID - 1) != FORCE_NAN_MN, "highest valid");
    CHECK_EQ(calib_force_mn(&c, RAW_MAX_VALID), FORCE_NAN_MN, "saturated");
    CHECK_EQ(calib_counts(&c, 14700), 3708, "14.7 N -> 3708 counts");
    CHECK_EQ(calib_counts(&c, 0), 837, "0 N");
    for (uint16_t raw = RAW_MIN_VALID; raw < RAW_MAX_VALID; raw += 97)
        CHECK_EQ(calib_counts(&c, calib_force_mn(&c, raw)), raw, "round trip");
    CHECK_EQ(calib_supply_dkpa(4095), 4000, "supply full scale");
    CHECK_EQ(calib_position_um(4095), 45000, "stroke full scale");
    CHECK_EQ(calib_angle_cdeg(1, 45000), 2000, "joint 1 range");
    CHECK_EQ(calib_angle_cdeg(4, 0), 0, "joint 4 at 0");
    /* geometry.py: 20 * (0.85 * 0.5 + 0.15 * 0.25) = 9.25 deg at half stroke */
    CHECK_EQ(calib_angle_cdeg(1, 22500), 925, "joint 1 half stroke");
}

int main(void)
{
    test_boots_latched_in_the_vent_state_not_the_locked_one();
    test_acknowledged_commands_are_applied_and_echoed();
    test_deadman_fires_after_50_ms_without_a_command_and_latches();
    test_each_command_restarts_the_deadman();
    test_force_ceiling_vents_and_stays_latched_while_the_force_is_there();
    test_a_saturated_sensor_counts_as_above_the_ceiling();
    test_raw_4090_alone_trips_the_ceiling();
    test_nan_sensors_and_supply_set_fault_bits_reported_on_the_rising_edge();
    test_estop_latches_acks_its_rising_edge_and_clears_only_without_the_flag();
    test_estop_and_ack_in_one_command_on_the_rising_edge();
    test_the_plant_never_gets_the_estop_flag();
    test_hatch_interlock_blocks_raising_only();
    test_rate_limiter_allows_ten_per_second();
    test_rate_limiter_expiry_survives_the_clock_wrap();
    test_watchdog_reset_is_reported_until_acknowledged();
    test_notices_overflow_drops_the_oldest();
    test_calibration();
    return check_summary("test_board_logic");
}
