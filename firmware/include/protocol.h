/* Radio frame parser, one byte at a time (PROTOCOL.md).
 *
 * After any rejected frame the parser re-scans from the byte after that frame's start
 * byte instead of skipping the claimed length, so one corrupted byte costs one frame.
 */
#ifndef FIELDNAV_PROTOCOL_H
#define FIELDNAV_PROTOCOL_H

#include <stdint.h>

#define PROTO_PREAMBLE_BYTE 0x55u
#define PROTO_PREAMBLE_ALT_BYTE 0xAAu   /* thesis 3.4 allows either preamble value */
#define PROTO_SYNC_BYTE 0xFFu
#define PROTO_START_BYTE 0x01u
#define PROTO_MAX_ENTRIES 11
#define PROTO_HEADER_BYTES 1            /* SEQ; the entry count follows from LEN */
#define PROTO_ENTRY_BYTES 4             /* ADDR, CTRL, VL, VR */
#define PROTO_MAX_BODY_BYTES (PROTO_HEADER_BYTES + PROTO_MAX_ENTRIES * PROTO_ENTRY_BYTES)
#define PROTO_CHECK_BYTES 3             /* CRC-24 (crc24.h), high byte first */
/* What follows the start byte: LEN, body, check. */
#define PROTO_MAX_CANDIDATE_BYTES (1 + PROTO_MAX_BODY_BYTES + PROTO_CHECK_BYTES)

#define PROTO_CTRL_MODE_MASK 0x03u
#define PROTO_CTRL_CM_PER_S 0x80u
enum proto_mode { PROTO_DRIVE = 0, PROTO_STOP = 1, PROTO_EXIT = 2, PROTO_RESERVED = 3 };

typedef struct proto_entry {
    uint8_t addr;
    uint8_t ctrl;
    int8_t vl;          /* in mm/s, or cm/s when ctrl has PROTO_CTRL_CM_PER_S */
    int8_t vr;
} proto_entry_t;

typedef struct proto_frame {
    uint8_t seq;
    uint8_t count;
    proto_entry_t entries[PROTO_MAX_ENTRIES];
} proto_frame_t;

typedef struct proto_counters {
    uint32_t frames_ok;
    uint32_t bad_crc;
    uint32_t bad_length;
    uint32_t truncated;
    uint32_t bytes_skipped;
} proto_counters_t;

typedef void (*proto_frame_sink)(const proto_frame_t *frame, void *context);

/* Bytes waiting to be (re)scanned: the failed candidate plus the byte that failed it. */
#define PROTO_PENDING_BYTES (PROTO_MAX_CANDIDATE_BYTES + 2)

typedef struct proto_parser {
    enum { PROTO_HUNT, PROTO_LEN, PROTO_BODY, PROTO_CHECK } state;
    int previous_was_sync;
    uint8_t candidate[PROTO_MAX_CANDIDATE_BYTES];
    unsigned candidate_len;
    uint8_t body_len;
    uint8_t pending[PROTO_PENDING_BYTES];
    unsigned pending_head, pending_count;
    proto_counters_t counters;
} proto_parser_t;

void proto_init(proto_parser_t *parser);

/* Feed one received byte; sink is called for every valid frame it completes
 * (a rescan after a rejected frame can complete several). */
void proto_push(proto_parser_t *parser, uint8_t byte, proto_frame_sink sink, void *context);

/* The line went idle: a frame still open was cut short. Reject it (counted as
 * truncated) and rescan its bytes, which may hold a complete frame. */
void proto_flush(proto_parser_t *parser, proto_frame_sink sink, void *context);

/* 1 while a frame is open (its start byte was seen, its check not yet). */
int proto_in_frame(const proto_parser_t *parser);

/* Wheel velocity of an entry in mm/s, whatever unit it was sent in. */
int16_t proto_velocity_mm_s(uint8_t ctrl, int8_t value);

#endif
