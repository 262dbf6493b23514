/* Board side of device/PROTOCOL.md: see proto.h. The receiver is a transcription of the C
 * state machine in PROTOCOL.md §4, so its counters match the Python Decoder's byte for byte
 * (checked against device/protocol_vectors.json by tests/test_proto.c). */
#include "proto.h"

/* Klipper's table-free form of CRC-16/MCRF4XX (PROTOCOL.md §3): no 512-byte table in flash. */
uint16_t proto_crc16(const uint8_t *p, size_t n)
{
    uint16_t crc = 0xFFFF;
    while (n--) {
        uint8_t d = (uint8_t)(*p++ ^ (uint8_t)crc);
        d ^= (uint8_t)(d << 4);
        crc = (uint16_t)((((uint16_t)d << 8) | (crc >> 8)) ^ (uint8_t)(d >> 4) ^ ((uint16_t)d << 3));
    }
    return crc;
}

static size_t put_stuffed(uint8_t *out, size_t k, uint8_t b)
{
    if (b == PROTO_FLAG || b == PROTO_ESC) {
        out[k++] = PROTO_ESC;
        out[k++] = (uint8_t)(b ^ PROTO_ESC_XOR);
    } else {
        out[k++] = b;
    }
    return k;
}

size_t proto_build_frame(uint8_t *out, uint16_t seq, uint8_t type, const uint8_t *payload,
                         size_t len)
{
    uint8_t body[PROTO_MAX_BODY];
    if (len > PROTO_MAX_PAYLOAD)
        return 0;
    body[0] = (uint8_t)len;
    body[1] = (uint8_t)seq;
    body[2] = (uint8_t)(seq >> 8);
    body[3] = type;
    for (size_t i = 0; i < len; i++)
        body[4 + i] = payload[i];
    uint16_t crc = proto_crc16(body, len + 4);
    body[len + 4] = (uint8_t)crc;
    body[len + 5] = (uint8_t)(crc >> 8);
    size_t k = 0;
    out[k++] = PROTO_FLAG;
    for (size_t i = 0; i < len + PROTO_OVERHEAD; i++)
        k = put_stuffed(out, k, body[i]);
    return k;
}

/* --- little-endian helpers ------------------------------------------------------------------ */
static uint8_t *put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    return p + 2;
}

static uint8_t *put32(uint8_t *p, uint32_t v)
{
    p = put16(p, (uint16_t)v);
    return put16(p, (uint16_t)(v >> 16));
}

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

size_t proto_encode_identify(uint8_t out[IDENTIFY_SIZE], const struct proto_identify *id)
{
    uint8_t *p = out;
    *p++ = id->protocol_version;
    for (int i = 0; i < 3; i++)
        *p++ = id->fw[i];
    for (int i = 0; i < BOARD_ID_SIZE; i++)
        *p++ = id->board_id[i];
    p = put16(p, id->capabilities);
    p = put16(p, id->sensor_period_us);
    p = put16(p, id->deadman_ms);
    p = put16(p, id->force_ceiling_mn);
    return (size_t)(p - out);
}

size_t proto_encode_sensor(uint8_t out[SENSOR_SIZE], const struct proto_sensor *s)
{
    uint8_t *p = out;
    for (int i = 0; i < N_SENSORS; i++)
        p = put16(p, s->raw[i] > 4095u ? 4095u : s->raw[i]); /* above 4095 is a bad frame */
    for (int i = 0; i < N_SENSORS; i++)
        p = put16(p, (uint16_t)s->force_mn[i]);
    for (int j = 0; j < N_JOINTS; j++)
        p = put16(p, s->position_um[j]);
    for (int j = 0; j < N_JOINTS; j++)
        p = put16(p, (uint16_t)s->angle_cdeg[j]);
    p = put16(p, s->supply_dkpa);
    p = put32(p, s->board_time_us);
    p = put16(p, s->status);
    p = put16(p, s->faults);
    p = put16(p, s->cmd_seq);
    return (size_t)(p - out);
}

size_t proto_encode_ack(uint8_t out[ACK_SIZE], uint16_t ref_seq, uint8_t ref_type,
                        uint8_t result, uint16_t status)
{
    uint8_t *p = put16(out, ref_seq);
    *p++ = ref_type;
    *p++ = result;
    p = put16(p, status);
    return (size_t)(p - out);
}

size_t proto_encode_fault(uint8_t out[FAULT_HEAD_SIZE + FAULT_TEXT_MAX], uint32_t board_time_us,
                          uint16_t faults, uint16_t code, const char *text)
{
    uint8_t *p = put32(out, board_time_us);
    p = put16(p, faults);
    p = put16(p, code);
    /* the receiver refuses a FAULT with anything but printable ASCII: never send one */
    for (size_t i = 0; text && i < FAULT_TEXT_MAX && text[i]; i++) {
        uint8_t c = (uint8_t)text[i];
        *p++ = (c >= 0x20 && c <= 0x7E) ? c : (uint8_t)'?';
    }
    return (size_t)(p - out);
}

bool proto_decode_command(const uint8_t *payload, size_t len, uint16_t seq,
                          struct proto_command *cmd)
{
    if (len != COMMAND_SIZE)
        return false;
    uint16_t valve = get16(payload);
    uint8_t mask = payload[2];
    int8_t lift = (int8_t)payload[3];
    uint8_t flags = payload[4];
    /* reserved bits or an out-of-range value: the board must not guess what was meant */
    if (valve > CMD_VALVE_MV_MAX || mask > CMD_MASK_MAX || lift < -1 || lift > 1 ||
        (flags & ~(CMD_FLAG_ESTOP | CMD_FLAG_ACK_FAULTS)))
        return false;
    cmd->seq = seq;
    cmd->valve_mv = valve;
    cmd->solenoid_mask = mask;
    cmd->lift = lift;
    cmd->flags = flags;
    return true;
}

/* --- receiver ------------------------------------------------------------------------------- */
void proto_rx_init(struct proto_rx *rx)
{
    *rx = (struct proto_rx){0};
}

void proto_rx_reset_sequence(struct proto_rx *rx) { rx->have_last = false; }

static void drop(struct proto_rx *rx)
{
    rx->stats.bytes_discarded += rx->w;
    rx->in_frame = false;
    rx->quiet = true;
}

static bool known_type(uint8_t t)
{
    return t == MSG_HELLO || t == MSG_IDENTIFY || t == MSG_COMMAND || t == MSG_SENSOR ||
           t == MSG_FAULT || t == MSG_ACK;
}

/* §4 handle_frame: exactly one outcome per complete body, in the spec's order. */
static bool handle_frame(struct proto_rx *rx, struct proto_msg *msg)
{
    const uint8_t *b = rx->buf;
    unsigned n = rx->n;
    if (proto_crc16(b, n - 2) != get16(b + n - 2)) {
        rx->stats.crc_errors++;
        drop(rx);
        return false;
    }
    uint16_t seq = get16(b + 1);
    if (rx->have_last) { /* §5: every CRC-good frame used up a SEQ, whatever it carries */
        uint16_t gap = (uint16_t)(seq - rx->last_seq - 1u);
        if (gap != 0) {
            rx->stats.sequence_errors++;
            if (gap < 32768u)
                rx->stats.frames_missed += gap;
        }
    }
    rx->have_last = true;
    rx->last_seq = seq;
    uint8_t type = b[3];
    const uint8_t *payload = b + 4;
    size_t len = b[0];
    if (!known_type(type)) {
        rx->stats.unknown_type++;
        drop(rx);
        return false;
    }
    if (type != MSG_HELLO && type != MSG_COMMAND) {
        rx->stats.unexpected_type++;
        drop(rx);
        return false;
    }
    struct proto_msg m = {.type = type, .seq = seq};
    bool ok = type == MSG_HELLO ? len == 1u : proto_decode_command(payload, len, seq, &m.cmd);
    if (!ok) {
        rx->stats.bad_payload++;
        drop(rx);
        return false;
    }
    if (type == MSG_HELLO)
        m.hello_version = payload[0];
    rx->stats.frames_ok++;
    rx->stats.bytes_ok += rx->w;
    rx->in_frame = false;
    rx->quiet = false; /* bytes before the next flag start a garbage run */
    *msg = m;
    return true;
}

bool proto_rx_byte(struct proto_rx *rx, uint8_t b, struct proto_msg *msg)
{
    rx->stats.bytes_received++;
    if (b == PROTO_FLAG) { /* a flag always starts a frame */
        if (rx->in_frame) {
            if (rx->n > 0 || rx->esc)
                rx->stats.length_errors++; /* cut short */
            rx->stats.bytes_discarded += rx->w; /* that frame, or an idle flag */
        }
        rx->in_frame = true;
        rx->n = 0;
        rx->w = 1;
        rx->esc = false;
        rx->quiet = false;
        return false;
    }
    if (!rx->in_frame) { /* garbage outside any frame */
        rx->stats.bytes_discarded++;
        if (!rx->quiet) {
            rx->stats.garbage_runs++;
            rx->quiet = true;
        }
        return false;
    }
    rx->w++;
    if (rx->esc) {
        if (b != 0x5D && b != 0x5E) { /* bad escape */
            rx->stats.length_errors++;
            drop(rx);
            return false;
        }
        b ^= PROTO_ESC_XOR;
        rx->esc = false;
    } else if (b == PROTO_ESC) {
        rx->esc = true;
        return false;
    }
    rx->buf[rx->n++] = b;
    if (rx->n == 1 && rx->buf[0] > PROTO_MAX_PAYLOAD) { /* LEN judged at once */
        rx->stats.length_errors++;
        drop(rx);
        return false;
    }
    if (rx->n == rx->buf[0] + PROTO_OVERHEAD) /* complete: judge now, don't wait for a flag */
        return handle_frame(rx, msg);
    return false;
}
