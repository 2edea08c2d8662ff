/* Radio frame parser (PROTOCOL.md): hunt for 0xFF 0x01, then LEN, body, CRC-24.
 *
 * Bytes go through a small pending queue. A rejected candidate's bytes (everything
 * after its start byte) are put back at the front of that queue and scanned again,
 * so a frame hidden inside a bogus one - for example behind a corrupted LEN - is
 * still found (DESIGN.md §3: advance one byte and rescan, never skip the claimed
 * length). The queue never holds more than one candidate plus one byte.
 */
#include <string.h>
#include "crc24.h"
#include "protocol.h"

void proto_init(proto_parser_t *parser)
{
    memset(parser, 0, sizeof *parser);
    parser->state = PROTO_HUNT;
}

int16_t proto_velocity_mm_s(uint8_t ctrl, int8_t value)
{
    return (ctrl & PROTO_CTRL_CM_PER_S) ? (int16_t)(value * 10) : (int16_t)value;
}

static int is_filler(uint8_t byte)
{
    return byte == PROTO_PREAMBLE_BYTE || byte == PROTO_PREAMBLE_ALT_BYTE
        || byte == PROTO_SYNC_BYTE;
}

static int is_valid_length(uint8_t len)
{
    return len >= PROTO_HEADER_BYTES + PROTO_ENTRY_BYTES && len <= PROTO_MAX_BODY_BYTES
        && (len - PROTO_HEADER_BYTES) % PROTO_ENTRY_BYTES == 0;
}

static void pending_push_back(proto_parser_t *p, uint8_t byte)
{
    p->pending[(p->pending_head + p->pending_count) % PROTO_PENDING_BYTES] = byte;
    p->pending_count++;
}

static uint8_t pending_pop_front(proto_parser_t *p)
{
    uint8_t byte = p->pending[p->pending_head];
    p->pending_head = (p->pending_head + 1) % PROTO_PENDING_BYTES;
    p->pending_count--;
    return byte;
}

/* Put the rejected candidate back in front of the bytes still waiting, in order. */
static void reject(proto_parser_t *p, uint32_t *counter)
{
    unsigned i;
    (*counter)++;
    for (i = p->candidate_len; i > 0; i--) {
        p->pending_head = (p->pending_head + PROTO_PENDING_BYTES - 1) % PROTO_PENDING_BYTES;
        p->pending[p->pending_head] = p->candidate[i - 1];
        p->pending_count++;
    }
    p->candidate_len = 0;
    p->state = PROTO_HUNT;
    /* The byte before the rescanned ones was the start byte, not a sync byte. */
    p->previous_was_sync = 0;
}

static void accept(proto_parser_t *p, proto_frame_sink sink, void *context)
{
    proto_frame_t frame;
    const uint8_t *body = &p->candidate[1];
    unsigned i;
    frame.seq = body[0];
    frame.count = (uint8_t)((p->body_len - PROTO_HEADER_BYTES) / PROTO_ENTRY_BYTES);
    for (i = 0; i < frame.count; i++) {
        const uint8_t *entry = &body[PROTO_HEADER_BYTES + i * PROTO_ENTRY_BYTES];
        frame.entries[i].addr = entry[0];
        frame.entries[i].ctrl = entry[1];
        frame.entries[i].vl = (int8_t)entry[2];
        frame.entries[i].vr = (int8_t)entry[3];
    }
    p->counters.frames_ok++;
    p->candidate_len = 0;
    p->state = PROTO_HUNT;
    p->previous_was_sync = 0;
    if (sink)
        sink(&frame, context);
}

static void hunt(proto_parser_t *p, uint8_t byte)
{
    if (byte == PROTO_START_BYTE && p->previous_was_sync) {
        p->state = PROTO_LEN;
        p->candidate_len = 0;
        p->previous_was_sync = 0;
        return;
    }
    p->previous_was_sync = byte == PROTO_SYNC_BYTE;
    if (!is_filler(byte))
        p->counters.bytes_skipped++;
}

static uint32_t received_check(const proto_parser_t *p)
{
    const uint8_t *check = &p->candidate[1 + p->body_len];
    return ((uint32_t)check[0] << 16) | ((uint32_t)check[1] << 8) | check[2];
}

static void step(proto_parser_t *p, uint8_t byte, proto_frame_sink sink, void *context)
{
    if (p->state == PROTO_HUNT) {
        hunt(p, byte);
        return;
    }
    p->candidate[p->candidate_len++] = byte;
    switch (p->state) {
    case PROTO_LEN:
        if (!is_valid_length(byte)) {
            reject(p, &p->counters.bad_length);
            return;
        }
        p->body_len = byte;
        p->state = PROTO_BODY;
        return;
    case PROTO_BODY:
        if (p->candidate_len == 1u + p->body_len)
            p->state = PROTO_CHECK;
        return;
    case PROTO_CHECK:
        if (p->candidate_len < 1u + p->body_len + PROTO_CHECK_BYTES)
            return;
        /* The check covers LEN and the body. */
        if (crc24(p->candidate, 1u + p->body_len) != received_check(p)) {
            reject(p, &p->counters.bad_crc);
            return;
        }
        accept(p, sink, context);
        return;
    case PROTO_HUNT:
        return;
    }
}

static void drain(proto_parser_t *parser, proto_frame_sink sink, void *context)
{
    while (parser->pending_count > 0)
        step(parser, pending_pop_front(parser), sink, context);
}

void proto_push(proto_parser_t *parser, uint8_t byte, proto_frame_sink sink, void *context)
{
    pending_push_back(parser, byte);
    drain(parser, sink, context);
}

/* Without this, a truncated frame whose claimed length swallowed the next, complete
 * frame would hold that frame until more bytes arrive. Radio frames have no gaps
 * between bytes (thesis 3.4), so an idle line means the open frame is over. */
void proto_flush(proto_parser_t *parser, proto_frame_sink sink, void *context)
{
    while (parser->state != PROTO_HUNT) {
        reject(parser, &parser->counters.truncated);
        drain(parser, sink, context);
    }
}

int proto_in_frame(const proto_parser_t *parser)
{
    return parser->state != PROTO_HUNT;
}
