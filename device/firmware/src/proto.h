/* The host <-> board wire protocol of device/PROTOCOL.md, board side: framing (flag, HDLC
 * stuffing, CRC-16/MCRF4XX), the receiver state machine of §4 with its counters, the SEQ rule
 * of §5 and the payloads of §7. Portable C11: no hardware, no allocation, no libc beyond
 * <stdint.h>/<stddef.h>/<stdbool.h>, so the same file runs on the STM32 and in the host tests. */
#ifndef PROTO_H
#define PROTO_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define PROTO_VERSION 1u
#define PROTO_FLAG 0x7Eu
#define PROTO_ESC 0x7Du
#define PROTO_ESC_XOR 0x20u
#define PROTO_MAX_PAYLOAD 64u
#define PROTO_OVERHEAD 6u /* LEN, SEQ lo/hi, TYPE, CRC lo/hi */
#define PROTO_MAX_BODY (PROTO_MAX_PAYLOAD + PROTO_OVERHEAD)
#define PROTO_MAX_WIRE (1u + 2u * PROTO_MAX_BODY) /* every body byte stuffed: 141 */

enum proto_type {
    MSG_HELLO = 0x01,
    MSG_IDENTIFY = 0x02,
    MSG_COMMAND = 0x10,
    MSG_SENSOR = 0x20,
    MSG_FAULT = 0x21,
    MSG_ACK = 0x30,
};

enum proto_ack_result { ACK_OK = 0, ACK_VERSION_MISMATCH = 1, ACK_FAULT_PRESENT = 2 };

enum proto_fault_code {
    FAULT_NONE = 0x0000,
    FAULT_SENSOR_RANGE = 0x0001,
    FAULT_SENSOR_STUCK = 0x0002,
    FAULT_SUPPLY_RANGE = 0x0003,
    FAULT_WATCHDOG_RESET = 0x0004,
    FAULT_CYCLE_OVERRUN = 0x0005,
    FAULT_FORCE_CEILING = 0x0006,
    FAULT_DEADMAN = 0x0007,
    FAULT_ESTOP = 0x0008,
    FAULT_LIFT = 0x0009,
};

#define CMD_FLAG_ESTOP 0x01u
#define CMD_FLAG_ACK_FAULTS 0x02u
#define CMD_VALVE_MV_MAX 10000u
#define CMD_MASK_MAX 0x0Fu
#define FORCE_NAN_MN 0x7FFF /* int16 force reserved for "no valid reading" */
#define FAULT_TEXT_MAX 40u
#define N_SENSORS 7
#define N_JOINTS 4
#define BOARD_ID_SIZE 12

uint16_t proto_crc16(const uint8_t *p, size_t n);

/* One complete wire frame (flag + stuffed body) into out (>= PROTO_MAX_WIRE bytes); returns
 * its length, or 0 if the payload is longer than PROTO_MAX_PAYLOAD. */
size_t proto_build_frame(uint8_t *out, uint16_t seq, uint8_t type, const uint8_t *payload,
                         size_t len);

/* --- payloads (§7) ------------------------------------------------------------------------ */
struct proto_identify {
    uint8_t protocol_version;
    uint8_t fw[3];
    uint8_t board_id[BOARD_ID_SIZE];
    uint16_t capabilities, sensor_period_us, deadman_ms, force_ceiling_mn;
};

struct proto_sensor {
    uint16_t raw[N_SENSORS];
    int16_t force_mn[N_SENSORS]; /* FORCE_NAN_MN = NaN */
    uint16_t position_um[N_JOINTS];
    int16_t angle_cdeg[N_JOINTS];
    uint16_t supply_dkpa;
    uint32_t board_time_us;
    uint16_t status, faults, cmd_seq;
};

struct proto_command {
    uint16_t seq; /* the frame SEQ is the command's sequence number */
    uint16_t valve_mv;
    uint8_t solenoid_mask;
    int8_t lift;
    uint8_t flags;
};

#define IDENTIFY_SIZE 24u
#define SENSOR_SIZE 56u
#define COMMAND_SIZE 5u
#define ACK_SIZE 6u
#define FAULT_HEAD_SIZE 8u

size_t proto_encode_identify(uint8_t out[IDENTIFY_SIZE], const struct proto_identify *id);
size_t proto_encode_sensor(uint8_t out[SENSOR_SIZE], const struct proto_sensor *s);
size_t proto_encode_ack(uint8_t out[ACK_SIZE], uint16_t ref_seq, uint8_t ref_type,
                        uint8_t result, uint16_t status);
/* text: NUL-terminated; non-printable bytes become '?', cut at FAULT_TEXT_MAX. */
size_t proto_encode_fault(uint8_t out[FAULT_HEAD_SIZE + FAULT_TEXT_MAX], uint32_t board_time_us,
                          uint16_t faults, uint16_t code, const char *text);
/* The COMMAND payload's ranges (§7.3); false = bad_payload, *cmd untouched. */
bool proto_decode_command(const uint8_t *payload, size_t len, uint16_t seq,
                          struct proto_command *cmd);

/* --- receiving (§4, §5) ------------------------------------------------------------------- */
struct proto_stats {
    uint32_t frames_ok, crc_errors, length_errors, unknown_type, unexpected_type, bad_payload;
    uint32_t garbage_runs, sequence_errors, frames_missed;
    uint32_t bytes_received, bytes_ok, bytes_discarded;
};

/* A delivered message: HELLO (protocol_version) or COMMAND. */
struct proto_msg {
    uint8_t type;
    uint16_t seq;
    uint8_t hello_version;
    struct proto_command cmd;
};

struct proto_rx {
    struct proto_stats stats;
    uint8_t buf[PROTO_MAX_BODY];
    unsigned n, w;
    bool in_frame, esc, quiet;
    bool have_last;
    uint16_t last_seq;
};

void proto_rx_init(struct proto_rx *rx);
/* The first frame after this sets the SEQ baseline without a check: the host's rule when it
 * sends a (re)HELLO (§5, §9). The board never calls it: like the emulator, it checks a
 * re-HELLO against the previous host frame, and the HELLO's SEQ becomes the baseline. */
void proto_rx_reset_sequence(struct proto_rx *rx);
/* Feed one byte; true when it completed a good frame of a type the board receives, whose
 * message is then in *msg. */
bool proto_rx_byte(struct proto_rx *rx, uint8_t b, struct proto_msg *msg);

#endif
