/* The shapes of the generated test vectors (build/host/vectors.h, from protocol_vectors.json). */
#ifndef VECTORS_TYPES_H
#define VECTORS_TYPES_H

#include <stddef.h>
#include <stdint.h>

#include "proto.h"

struct vec_ack {
    uint16_t ref_seq;
    uint8_t ref_type, result;
    uint16_t status;
};

struct vec_fault {
    uint32_t board_time_us;
    uint16_t faults, code;
    const char *text;
};

struct vec_frame {
    const char *name;
    uint8_t type;
    uint16_t seq;
    struct proto_identify identify;
    struct proto_sensor sensor;
    struct proto_command command;
    struct vec_ack ack;
    struct vec_fault fault;
    uint8_t hello_version;
    uint8_t payload[PROTO_MAX_PAYLOAD];
    size_t payload_len;
    uint8_t wire[PROTO_MAX_WIRE];
    size_t wire_len;
};

struct vec_msg {
    uint8_t type;
    uint16_t seq;
};

struct vec_stream {
    const char *name;
    uint8_t data[256];
    size_t len;
    struct vec_msg msgs[8];
    size_t n_msgs;
    struct proto_stats stats; /* in the order of struct proto_stats */
};

#endif
