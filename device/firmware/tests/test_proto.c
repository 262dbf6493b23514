/* The firmware codec against device/protocol_vectors.json (through the generated vectors.h):
 * every board -> host frame encodes to the vector's bytes, every host -> board frame decodes to
 * its fields, and every damaged stream gives the delivered messages and all twelve counters the
 * Python Decoder gives. */
#include <string.h>

#include "check.h"
#include "proto.h"
#include "vectors.h"

#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

static void check_bytes(const uint8_t *got, size_t n_got, const uint8_t *want, size_t n_want,
                        const char *ctx)
{
    CHECK(n_got == n_want && memcmp(got, want, n_want) == 0, "%s: %zu bytes vs %zu expected",
          ctx, n_got, n_want);
}

static void test_protocol_version(void)
{
    /* the vectors were made for the protocol the firmware speaks (PROTOCOL.md §12) */
    CHECK_EQ(VEC_PROTOCOL_VERSION, PROTO_VERSION, "vectors' protocol_version");
}

static void test_crc(void)
{
    const char *s = VEC_CRC_CHECK_INPUT;
    CHECK_EQ(proto_crc16((const uint8_t *)s, strlen(s)), VEC_CRC_CHECK, "crc check value");
}

/* The payload the firmware's encoder makes for a board -> host vector (0 = not a board frame) */
static size_t encode_payload(const struct vec_frame *v, uint8_t *p)
{
    switch (v->type) {
    case MSG_IDENTIFY:
        return proto_encode_identify(p, &v->identify);
    case MSG_SENSOR:
        return proto_encode_sensor(p, &v->sensor);
    case MSG_ACK:
        return proto_encode_ack(p, v->ack.ref_seq, v->ack.ref_type, v->ack.result, v->ack.status);
    case MSG_FAULT:
        return proto_encode_fault(p, v->fault.board_time_us, v->fault.faults, v->fault.code,
                                  v->fault.text);
    default:
        return 0;
    }
}

static void test_frames(void)
{
    int board_frames = 0, host_frames = 0;
    for (size_t k = 0; k < COUNT(VEC_FRAMES); k++) {
        const struct vec_frame *v = &VEC_FRAMES[k];
        uint8_t wire[PROTO_MAX_WIRE];
        /* framing of the vector's payload: flag, stuffing, CRC */
        size_t n = proto_build_frame(wire, v->seq, v->type, v->payload, v->payload_len);
        check_bytes(wire, n, v->wire, v->wire_len, v->name);
        uint8_t payload[PROTO_MAX_PAYLOAD];
        size_t len = encode_payload(v, payload);
        if (len) { /* the firmware's own encoder, from the wire fields */
            board_frames++;
            check_bytes(payload, len, v->payload, v->payload_len, v->name);
        }
        if (v->type == MSG_HELLO || v->type == MSG_COMMAND) { /* what the board receives */
            host_frames++;
            struct proto_rx rx;
            struct proto_msg m;
            proto_rx_init(&rx);
            int got = 0;
            for (size_t i = 0; i < v->wire_len; i++)
                got += proto_rx_byte(&rx, v->wire[i], &m);
            CHECK_EQ(got, 1, v->name);
            CHECK_EQ(m.type, v->type, v->name);
            CHECK_EQ(m.seq, v->seq, v->name);
            if (v->type == MSG_HELLO) {
                CHECK_EQ(m.hello_version, v->hello_version, v->name);
            } else {
                CHECK_EQ(m.cmd.seq, v->command.seq, v->name);
                CHECK_EQ(m.cmd.valve_mv, v->command.valve_mv, v->name);
                CHECK_EQ(m.cmd.solenoid_mask, v->command.solenoid_mask, v->name);
                CHECK_EQ(m.cmd.lift, v->command.lift, v->name);
                CHECK_EQ(m.cmd.flags, v->command.flags, v->name);
            }
            CHECK_EQ(rx.stats.bytes_ok, v->wire_len, v->name);
        }
    }
    CHECK(board_frames >= 4 && host_frames >= 3, "vectors: %d board, %d host frames",
          board_frames, host_frames);
}

static void check_stats(const struct proto_stats *got, const struct proto_stats *want,
                        const char *name)
{
    static const char *const names[] = {
        "frames_ok", "crc_errors", "length_errors", "unknown_type", "unexpected_type",
        "bad_payload", "garbage_runs", "sequence_errors", "frames_missed", "bytes_received",
        "bytes_ok", "bytes_discarded"};
    const uint32_t *g = &got->frames_ok, *w = &want->frames_ok;
    for (size_t i = 0; i < COUNT(names); i++) {
        char ctx[96];
        snprintf(ctx, sizeof ctx, "%s.%s", name, names[i]);
        CHECK_EQ(g[i], w[i], ctx);
    }
}

static void test_streams(void)
{
    CHECK(COUNT(VEC_STREAMS) >= 9, "only %zu streams", COUNT(VEC_STREAMS));
    for (size_t k = 0; k < COUNT(VEC_STREAMS); k++) {
        const struct vec_stream *s = &VEC_STREAMS[k];
        /* one pass: the C receiver takes one byte at a time, so how the stream is split into
         * reads cannot change anything (the Python Decoder, which works on whole reads, is
         * checked for that in tests/device) */
        struct proto_rx rx;
        proto_rx_init(&rx);
        size_t got = 0;
        for (size_t i = 0; i < s->len; i++) {
            struct proto_msg m;
            if (proto_rx_byte(&rx, s->data[i], &m)) {
                if (got < s->n_msgs) {
                    CHECK_EQ(m.type, s->msgs[got].type, s->name);
                    CHECK_EQ(m.seq, s->msgs[got].seq, s->name);
                }
                got++;
            }
        }
        CHECK_EQ(got, s->n_msgs, s->name);
        check_stats(&rx.stats, &s->stats, s->name);
    }
}

/* Beyond the vectors: the rules of §4/§5 the streams do not reach. */
static void test_rules(void)
{
    struct proto_rx rx;
    struct proto_msg m;
    uint8_t wire[PROTO_MAX_WIRE];
    uint8_t cmd[COMMAND_SIZE] = {0x88, 0x13, 0x00, 0x00, 0x00};
    /* a board -> host type is unexpected here */
    proto_rx_init(&rx);
    uint8_t ack[ACK_SIZE] = {0};
    size_t n = proto_build_frame(wire, 1, MSG_ACK, ack, sizeof ack);
    for (size_t i = 0; i < n; i++)
        proto_rx_byte(&rx, wire[i], &m);
    CHECK_EQ(rx.stats.unexpected_type, 1, "unexpected ACK");
    /* reserved bits and ranges of COMMAND */
    static const uint8_t bad[][COMMAND_SIZE] = {
        {0x11, 0x27, 0, 0, 0},    /* valve 10001 mV */
        {0x88, 0x13, 0x10, 0, 0}, /* mask bit 4 */
        {0x88, 0x13, 0, 0xFE, 0}, /* lift -2 */
        {0x88, 0x13, 0, 0, 0x04}, /* flag bit 2 */
    };
    struct proto_command c;
    for (size_t k = 0; k < COUNT(bad); k++)
        CHECK(!proto_decode_command(bad[k], COMMAND_SIZE, 7, &c), "bad command %zu accepted", k);
    CHECK(!proto_decode_command(cmd, 4, 7, &c), "short command accepted");
    CHECK(!proto_decode_command(cmd, 6, 7, &c), "long command accepted");
    /* the edges of every range are valid */
    static const struct {
        uint8_t p[COMMAND_SIZE];
        uint16_t valve;
        uint8_t mask;
        int8_t lift;
        uint8_t flags;
    } edges[] = {
        {{0x10, 0x27, 0x0F, 0x01, 0x03}, 10000, 0x0F, 1, 0x03},
        {{0x00, 0x00, 0x00, 0xFF, 0x00}, 0, 0, -1, 0},
        {{0x10, 0x27, 0x00, 0x00, 0x01}, 10000, 0, 0, CMD_FLAG_ESTOP},
        {{0x00, 0x00, 0x0F, 0x00, 0x02}, 0, 0x0F, 0, CMD_FLAG_ACK_FAULTS},
    };
    for (size_t k = 0; k < COUNT(edges); k++) {
        struct proto_command e = {0};
        CHECK(proto_decode_command(edges[k].p, COMMAND_SIZE, (uint16_t)(40 + k), &e),
              "edge command %zu refused", k);
        CHECK(e.seq == 40 + k && e.valve_mv == edges[k].valve &&
                  e.solenoid_mask == edges[k].mask && e.lift == edges[k].lift &&
                  e.flags == edges[k].flags,
              "edge command %zu decoded", k);
    }
    /* and through the receiver: one frame of the edges, delivered */
    proto_rx_init(&rx);
    n = proto_build_frame(wire, 9, MSG_COMMAND, edges[0].p, COMMAND_SIZE);
    int got = 0;
    for (size_t i = 0; i < n; i++)
        got += proto_rx_byte(&rx, wire[i], &m);
    CHECK(got == 1 && m.cmd.valve_mv == 10000 && m.cmd.lift == 1 && m.cmd.flags == 0x03,
          "edge frame delivered");
    CHECK(proto_decode_command(cmd, COMMAND_SIZE, 7, &c) && c.valve_mv == 5000, "centre");
    /* SEQ wraps 65535 -> 0 without an error; a step back is an error, not missed frames */
    proto_rx_init(&rx);
    static const uint16_t seqs[] = {65535, 0, 1, 0};
    for (size_t k = 0; k < COUNT(seqs); k++) {
        n = proto_build_frame(wire, seqs[k], MSG_COMMAND, cmd, sizeof cmd);
        for (size_t i = 0; i < n; i++)
            proto_rx_byte(&rx, wire[i], &m);
    }
    CHECK_EQ(rx.stats.frames_ok, 4, "wrap frames");
    CHECK_EQ(rx.stats.sequence_errors, 1, "wrap sequence_errors");
    CHECK_EQ(rx.stats.frames_missed, 0, "wrap frames_missed");
    /* the largest frame: 64 payload bytes, all stuffed */
    uint8_t big[PROTO_MAX_PAYLOAD];
    memset(big, 0x7E, sizeof big);
    n = proto_build_frame(wire, 0x7E7D, 0x7E, big, sizeof big);
    CHECK(n <= PROTO_MAX_WIRE && n >= 1 + 2 * 64 + 2, "max frame %zu", n);
    CHECK_EQ(proto_build_frame(wire, 0, MSG_FAULT, big, 65), 0, "65-byte payload refused");
    /* a FAULT text is printable ASCII, at most 40 bytes */
    uint8_t f[FAULT_HEAD_SIZE + FAULT_TEXT_MAX];
    n = proto_encode_fault(f, 1, 2, 3, "tab\there and then far more than forty characters long");
    CHECK_EQ(n, FAULT_HEAD_SIZE + FAULT_TEXT_MAX, "fault text cut");
    CHECK_EQ(f[FAULT_HEAD_SIZE + 3], '?', "non-printable replaced");
}

int main(void)
{
    test_protocol_version();
    test_crc();
    test_frames();
    test_streams();
    test_rules();
    return check_summary("test_proto");
}
