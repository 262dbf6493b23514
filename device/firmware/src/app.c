/* See app.h. One cycle, in the order of the reference emulator (PROTOCOL.md §13) except that
 * the sample is judged before the outputs are driven: take the host frames received since the
 * last cycle, the session timeout, the deadman, sample, judge the sample (ceiling, faults),
 * drive the outputs (the safe state if the sample just latched CEILING), then send SENSOR and
 * any FAULT reports. The emulator's plant only moves between samples, so on the wire the two
 * orders look the same; on a real board the actuators see the trip ~5 ms earlier. */
#include "app.h"

static uint16_t next_seq(struct app *a) { return a->tx_seq++; /* wraps 65535 -> 0 */ }

static void send(struct app *a, uint8_t type, const uint8_t *payload, size_t len)
{
    uint8_t wire[PROTO_MAX_WIRE];
    size_t n = proto_build_frame(wire, next_seq(a), type, payload, len);
    hal_serial_write(wire, n);
}

static uint16_t status_now(const struct app *a)
{
    return (uint16_t)(a->lift_status | bl_status(&a->bl));
}

static void send_ack(struct app *a, uint16_t ref_seq, uint8_t ref_type, uint8_t result)
{
    uint8_t p[ACK_SIZE];
    send(a, MSG_ACK, p, proto_encode_ack(p, ref_seq, ref_type, result, status_now(a)));
    a->counts.acks++;
}

void app_init(struct app *a, uint32_t now_us, bool watchdog_reset)
{
    static const struct bl_config cfg = BL_CONFIG_DEFAULT;
    static const struct calib cal = CALIB_DEFAULT;
    *a = (struct app){0};
    proto_rx_init(&a->rx);
    bl_init(&a->bl, &cfg, now_us);
    if (watchdog_reset)
        bl_watchdog_reset(&a->bl);
    bl_rate_init(&a->ack_rate, REPORT_WINDOW_US);
    bl_rate_init(&a->fault_rate, REPORT_WINDOW_US);
    for (int i = 0; i < N_SENSORS; i++)
        a->cal[i] = cal;
    a->id = (struct proto_identify){
        .protocol_version = PROTO_VERSION,
        .fw = {FW_MAJOR, FW_MINOR, FW_PATCH},
        .capabilities = FW_CAPABILITIES,
        .sensor_period_us = SENSOR_PERIOD_US,
        .deadman_ms = (uint16_t)(cfg.deadman_us / 1000u),
        .force_ceiling_mn = (uint16_t)cfg.ceiling_mn,
    };
    hal_board_id(a->id.board_id);
    a->applied = bl_outputs(&a->bl);
    hal_set_outputs(&a->applied);
}

/* §8 "Session": every HELLO gets IDENTIFY then ACK; only our version opens a session. */
static void on_hello(struct app *a, const struct proto_msg *m, uint32_t now)
{
    uint8_t p[IDENTIFY_SIZE];
    a->counts.hellos++;
    send(a, MSG_IDENTIFY, p, proto_encode_identify(p, &a->id));
    bool ok = m->hello_version == PROTO_VERSION;
    send_ack(a, m->seq, MSG_HELLO, ok ? ACK_OK : ACK_VERSION_MISMATCH);
    a->session = ok;
    a->last_host_us = now;
}

static void on_command(struct app *a, const struct proto_msg *m, uint32_t now)
{
    if (!a->session) { /* COMMANDs outside a session are ignored */
        a->counts.commands_ignored++;
        return;
    }
    uint8_t results[2];
    a->counts.commands++;
    a->last_host_us = now;
    if ((a->bl.sticky & FLT_WATCHDOG) && !a->watchdog_reported) {
        /* the board was silent when it restarted; a host that commands has finished its
         * handshake and reads FAULT reports (it drops what arrives during the handshake) */
        a->watchdog_reported = true;
        bl_notify(&a->bl, FAULT_WATCHDOG_RESET, "restarted by the watchdog");
    }
    unsigned n = bl_on_command(&a->bl, &m->cmd, now, results);
    for (unsigned i = 0; i < n; i++)
        if (bl_rate_allow(&a->ack_rate, now))
            send_ack(a, m->seq, MSG_COMMAND, results[i]);
}

static void receive(struct app *a, uint32_t now)
{
    uint8_t buf[64];
    size_t n;
    while ((n = hal_serial_read(buf, sizeof buf)) > 0) {
        for (size_t i = 0; i < n; i++) {
            struct proto_msg m;
            if (!proto_rx_byte(&a->rx, buf[i], &m))
                continue;
            if (m.type == MSG_HELLO)
                on_hello(a, &m, now);
            else
                on_command(a, &m, now);
        }
    }
}

/* The lift's own interlocks (§8 step 4: they stay the board's): stop at the end switch of the
 * direction driven, and give up (FAULT LIFT) if that switch is not reached in time. */
static void lift_guard(struct app *a, struct bl_outputs *out, const struct hal_inputs *in,
                       uint32_t now)
{
    if ((out->lift > 0 && in->lift_up) || (out->lift < 0 && in->lift_down))
        out->lift = 0;
    if (out->lift != a->lift_dir) {
        a->lift_dir = out->lift;
        a->lift_start_us = now;
        a->lift_timed_out = false;
    }
    if (out->lift != 0 && !a->lift_timed_out &&
        (uint32_t)(now - a->lift_start_us) >= LIFT_TIMEOUT_US) {
        a->lift_timed_out = true;
        bl_notify(&a->bl, FAULT_LIFT, "lift end switch not reached: stopped");
    }
    if (a->lift_timed_out)
        out->lift = 0;
}

void app_cycle(struct app *a, uint32_t missed)
{
    uint32_t now = hal_now_us();
    a->counts.cycles++;
    receive(a, now);
    if (a->session && (uint32_t)(now - a->last_host_us) > SESSION_TIMEOUT_US)
        a->session = false;
    bl_tick(&a->bl, now);
    bl_rate_expire(&a->ack_rate, now); /* every cycle: an old entry never wraps to look new */
    bl_rate_expire(&a->fault_rate, now);

    /* sample and judge first: a force above the ceiling (or a saturated reading) latches
     * CEILING before this cycle's outputs are computed, so the host's command never stays on
     * the actuators for a cycle after the sample that tripped (PROTOCOL.md §8) */
    struct hal_inputs in;
    hal_read_inputs(&in);
    a->bl.hatch_open = in.hatch_open;
    struct proto_sensor s = {0};
    for (int i = 0; i < N_SENSORS; i++) {
        s.raw[i] = in.raw[i] > ADC_MAX ? (uint16_t)ADC_MAX : in.raw[i];
        s.force_mn[i] = calib_force_mn(&a->cal[i], s.raw[i]);
    }
    for (int j = 0; j < N_JOINTS; j++) {
        s.position_um[j] = calib_position_um(in.stroke_raw[j]);
        s.angle_cdeg[j] = calib_angle_cdeg(j + 1, s.position_um[j]);
    }
    s.supply_dkpa = calib_supply_dkpa(in.supply_raw);
    s.board_time_us = now;
    uint32_t lost = hal_serial_lost();
    bool link_lost = lost != a->serial_lost;
    if (link_lost)
        a->counts.serial_lost += lost - a->serial_lost;
    a->serial_lost = lost;
    if (missed)
        a->counts.overruns++;
    /* OVERRUN: the board did not keep up, with its cycle or with its serial rings */
    a->bl.overrun = missed != 0 || link_lost;
    bl_report(&a->bl, &s);

    struct bl_outputs out = bl_outputs(&a->bl); /* the safe state if anything is latched */
    lift_guard(a, &out, &in, now);
    hal_set_outputs(&out);
    a->applied = out;
    a->lift_status = (uint16_t)((in.lift_down ? ST_LIFT_DOWN : 0u) |
                                (in.lift_up ? ST_LIFT_UP : 0u) |
                                (out.lift != 0 ? ST_LIFT_MOVING : 0u));
    s.status = (uint16_t)(s.status | a->lift_status);
    a->last = s;

    if (!a->session) { /* silent outside a session; the status bits hold the truth */
        struct bl_notice dropped;
        while (bl_take_notice(&a->bl, &dropped)) {
        }
        return;
    }
    uint8_t p[SENSOR_SIZE];
    send(a, MSG_SENSOR, p, proto_encode_sensor(p, &s));
    a->counts.sensor_frames++;
    struct bl_notice n;
    while (bl_take_notice(&a->bl, &n)) {
        if (!bl_rate_allow(&a->fault_rate, now))
            continue;
        uint8_t f[FAULT_HEAD_SIZE + FAULT_TEXT_MAX];
        send(a, MSG_FAULT, f, proto_encode_fault(f, now, n.faults, n.code, n.text));
        a->counts.faults++;
    }
}
