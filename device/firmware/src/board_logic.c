/* See board_logic.h; each function names the device/board_logic.py method it transcribes. */
#include "board_logic.h"

#include "calib.h"

static const char *const SENSOR_NAMES[N_SENSORS] = {"P1,1", "P1,2", "P2,1", "P2,2",
                                                    "P3,1", "P3,2", "P4"};

/* --- a tiny text builder: no printf on a -nostdlib image ------------------------------------- */
struct text {
    char *p;
    unsigned n;
};

static void t_str(struct text *t, const char *s)
{
    while (*s && t->n < FAULT_TEXT_MAX)
        t->p[t->n++] = *s++;
    t->p[t->n] = '\0';
}

static void t_uint(struct text *t, uint32_t v)
{
    char digits[11];
    unsigned k = 0;
    do {
        digits[k++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (k && t->n < FAULT_TEXT_MAX)
        t->p[t->n++] = digits[--k];
    t->p[t->n] = '\0';
}

/* mN as "x.y" N (tenths, rounded half away from zero) */
static void t_newtons(struct text *t, int32_t mn)
{
    if (mn < 0) {
        t_str(t, "-");
        mn = -mn;
    }
    uint32_t tenths = ((uint32_t)mn + 50u) / 100u;
    t_uint(t, tenths / 10u);
    t_str(t, ".");
    t_uint(t, tenths % 10u);
}

static struct bl_notice *notice_slot(struct board_logic *bl, uint16_t code, uint16_t faults)
{
    if (bl->n_count == BL_NOTICES) { /* full: the oldest goes (the status bits stay true) */
        bl->n_head = (bl->n_head + 1u) % BL_NOTICES;
        bl->n_count--;
        bl->notices_lost++;
    }
    struct bl_notice *n = &bl->notices[(bl->n_head + bl->n_count) % BL_NOTICES];
    bl->n_count++;
    n->code = code;
    n->faults = faults;
    n->text[0] = '\0';
    return n;
}

static void notify(struct board_logic *bl, uint16_t code, uint16_t faults, const char *text)
{
    struct text t = {notice_slot(bl, code, faults)->text, 0};
    t_str(&t, text);
}

/* BoardLogic.__init__ */
void bl_init(struct board_logic *bl, const struct bl_config *cfg, uint32_t now_us)
{
    *bl = (struct board_logic){0};
    bl->cfg = *cfg;
    bl->latched = ST_DEADMAN; /* after reset the board is safe, DEADMAN latched */
    bl->hatch_open = true;
    bl->last_cmd_us = now_us;
}

void bl_watchdog_reset(struct board_logic *bl) { bl->sticky |= FLT_WATCHDOG; }

void bl_notify(struct board_logic *bl, uint16_t code, const char *text)
{
    notify(bl, code, (uint16_t)(bl->faults | bl->sticky), text);
}

uint16_t bl_status(const struct board_logic *bl)
{
    return (uint16_t)(bl->latched | (bl->hatch_open ? ST_HATCH_OPEN : 0u));
}

/* BoardLogic.on_command */
unsigned bl_on_command(struct board_logic *bl, const struct proto_command *cmd, uint32_t now_us,
                       uint8_t acks[2])
{
    unsigned n = 0;
    bool estop = cmd->flags & CMD_FLAG_ESTOP;
    if (estop && !(bl->latched & ST_ESTOP)) { /* rising edge only: the host repeats it */
        bl->latched |= ST_ESTOP;
        acks[n++] = ACK_OK;
        notify(bl, FAULT_ESTOP, bl->faults, "E-STOP latched");
    }
    if (cmd->flags & CMD_FLAG_ACK_FAULTS) {
        uint16_t before = bl->latched;
        bl->latched &= (uint16_t)~ST_DEADMAN;
        if (!bl->over_ceiling)
            bl->latched &= (uint16_t)~ST_CEILING;
        if (!estop)
            bl->latched &= (uint16_t)~ST_ESTOP;
        bl->sticky = 0; /* the watchdog restart has been seen by a person */
        if (before & ~bl->latched)
            notify(bl, FAULT_NONE, bl->faults, "latched state acknowledged");
        acks[n++] = (bl->latched & ST_LATCHES) ? ACK_FAULT_PRESENT : ACK_OK;
    }
    bl->last_cmd_us = now_us; /* restarts the deadman, also while latched */
    bl->commanded = *cmd;
    bl->have_cmd = true;
    bl->cmd_seq = cmd->seq;
    return n;
}

/* BoardLogic.tick */
void bl_tick(struct board_logic *bl, uint32_t now_us)
{
    if (bl->latched & ST_DEADMAN)
        return;
    if ((uint32_t)(now_us - bl->last_cmd_us) >= bl->cfg.deadman_us) {
        bl->latched |= ST_DEADMAN;
        struct text t = {notice_slot(bl, FAULT_DEADMAN, bl->faults)->text, 0};
        t_str(&t, "no command for ");
        t_uint(&t, bl->cfg.deadman_us / 1000u);
        t_str(&t, " ms: vented");
    }
}

/* BoardLogic.outputs: never the E-STOP flag, never the host's command while latched */
struct bl_outputs bl_outputs(const struct board_logic *bl)
{
    struct bl_outputs out = {BL_VENT_VALVE_MV, BL_VENT_MASK, 0};
    if ((bl->latched & ST_LATCHES) || !bl->have_cmd)
        return out;
    out.valve_mv = bl->commanded.valve_mv;
    out.solenoid_mask = bl->commanded.solenoid_mask;
    out.lift = bl->commanded.lift;
    if (out.lift > 0 && !bl->hatch_open) /* interlock: raise only with the hatch open */
        out.lift = 0;
    return out;
}

static void fault_edges(struct board_logic *bl, uint16_t old, uint16_t new_faults,
                        uint16_t supply_dkpa)
{
    uint16_t rising = (uint16_t)(new_faults & ~old);
    for (int i = 0; i < N_SENSORS; i++) {
        if (rising & (1u << i)) {
            struct text t = {notice_slot(bl, FAULT_SENSOR_RANGE, new_faults)->text, 0};
            t_str(&t, SENSOR_NAMES[i]);
            t_str(&t, " no valid reading");
        }
    }
    if (rising & FLT_SUPPLY) {
        struct text t = {notice_slot(bl, FAULT_SUPPLY_RANGE, new_faults)->text, 0};
        t_str(&t, "supply ");
        t_uint(&t, (supply_dkpa + 5u) / 10u);
        t_str(&t, " kPa");
    }
    if (rising & FLT_OVERRUN)
        notify(bl, FAULT_CYCLE_OVERRUN, new_faults, "board cycle overran");
}

/* BoardLogic.report */
void bl_report(struct board_logic *bl, struct proto_sensor *s)
{
    uint16_t faults = 0;
    int over = -1;
    for (int i = 0; i < N_SENSORS; i++) {
        if (s->force_mn[i] == FORCE_NAN_MN)
            faults |= (uint16_t)(1u << i);
        /* a saturated sensor may be an overload: treated as above the ceiling */
        bool above = s->force_mn[i] != FORCE_NAN_MN && s->force_mn[i] > bl->cfg.ceiling_mn;
        if ((above || s->raw[i] >= RAW_MAX_VALID) && over < 0)
            over = i;
    }
    if (s->supply_dkpa < bl->cfg.supply_min_dkpa || s->supply_dkpa > bl->cfg.supply_max_dkpa)
        faults |= FLT_SUPPLY;
    if (bl->overrun)
        faults |= FLT_OVERRUN;
    faults |= bl->sticky;
    bl->over_ceiling = over >= 0;
    if (over >= 0 && !(bl->latched & ST_CEILING)) {
        bl->latched |= ST_CEILING;
        struct text t = {notice_slot(bl, FAULT_FORCE_CEILING, faults)->text, 0};
        t_str(&t, SENSOR_NAMES[over]);
        t_str(&t, " ");
        if (s->force_mn[over] == FORCE_NAN_MN) {
            t_str(&t, "saturated");
        } else {
            t_newtons(&t, s->force_mn[over]);
            t_str(&t, " N");
        }
        t_str(&t, ": vented");
    }
    fault_edges(bl, bl->faults, faults, s->supply_dkpa);
    bl->faults = faults;
    s->status = (uint16_t)(s->status | bl_status(bl));
    s->faults = faults;
    s->cmd_seq = bl->cmd_seq;
}

bool bl_take_notice(struct board_logic *bl, struct bl_notice *out)
{
    if (!bl->n_count)
        return false;
    *out = bl->notices[bl->n_head];
    bl->n_head = (bl->n_head + 1u) % BL_NOTICES;
    bl->n_count--;
    return true;
}

/* RateLimiter */
void bl_rate_init(struct bl_rate *r, uint32_t window_us)
{
    *r = (struct bl_rate){0};
    r->window_us = window_us;
}

/* Entries are compared by wrapping differences: one older than 2^32 µs (71.6 min) would look
 * recent again, so the caller expires them every cycle (bl_rate_expire), not only when an
 * event comes. */
void bl_rate_expire(struct bl_rate *r, uint32_t now_us)
{
    while (r->count && (uint32_t)(now_us - r->times[r->head]) >= r->window_us) {
        r->head = (r->head + 1u) % BL_RATE_MAX;
        r->count--;
    }
}

bool bl_rate_allow(struct bl_rate *r, uint32_t now_us)
{
    bl_rate_expire(r, now_us);
    if (r->count >= BL_RATE_MAX) {
        r->suppressed++;
        return false;
    }
    r->times[(r->head + r->count) % BL_RATE_MAX] = now_us;
    r->count++;
    return true;
}
