/* Parser tests: decoding, every rejection kind, and resynchronisation by rescan. */
#include <string.h>
#include "check.h"
#include "crc24.h"
#include "frames.h"
#include "protocol.h"
#include "tests.h"

typedef struct collected {
    proto_frame_t frames[16];
    unsigned n;
} collected_t;

static void collect(const proto_frame_t *frame, void *context)
{
    collected_t *c = context;
    if (c->n < 16)
        c->frames[c->n] = *frame;
    c->n++;
}

static void push_all(proto_parser_t *p, const uint8_t *data, size_t n, collected_t *c)
{
    size_t i;
    for (i = 0; i < n; i++)
        proto_push(p, data[i], collect, c);
}

void test_crc_check_value(void)
{
    /* The check value of "123456789", also worked out by polynomial division in
     * tests/test_packet.py. */
    CHECK(crc24((const uint8_t *)"123456789", 9) == 0x74A079u);
    CHECK(crc24((const uint8_t *)"", 0) == CRC24_INIT);
}

void test_valid_frame_accepted(void)
{
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = make_drive_frame(buf, 7, 3, 100, -50);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 1);
    CHECK(c.frames[0].seq == 7);
    CHECK(c.frames[0].count == 1);
    CHECK(c.frames[0].entries[0].addr == 3);
    CHECK(c.frames[0].entries[0].vl == 100);
    CHECK(c.frames[0].entries[0].vr == -50);
    CHECK(p.counters.frames_ok == 1);
    CHECK(p.counters.bytes_skipped == 0);
    CHECK(p.counters.bad_crc + p.counters.bad_length == 0);
}

void test_cm_per_s_unit(void)
{
    CHECK(proto_velocity_mm_s(PROTO_CTRL_CM_PER_S, 127) == 1270);
    CHECK(proto_velocity_mm_s(PROTO_CTRL_CM_PER_S, -13) == -130);
    CHECK(proto_velocity_mm_s(0, -127) == -127);
}

void test_bad_crc_rejected_then_next_accepted(void)
{
    uint8_t buf[2 * TEST_FRAME_MAX_BYTES];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = make_drive_frame(buf, 1, 1, 10, 10);
    size_t m = make_drive_frame(buf + n, 2, 1, 20, 20);
    buf[n - 4] ^= 0x04;       /* VR of the first frame */
    proto_init(&p);
    push_all(&p, buf, n + m, &c);
    CHECK(c.n == 1);
    CHECK(c.frames[0].seq == 2);
    CHECK(p.counters.bad_crc == 1);
}

void test_bad_lengths_rejected(void)
{
    static const uint8_t lengths[] = {0, 1, 4, 6, 7, 8, 46, 49, 255};
    unsigned i;
    for (i = 0; i < sizeof lengths; i++) {
        uint8_t buf[TEST_FRAME_MAX_BYTES];
        proto_parser_t p;
        collected_t c = {0};
        /* SEQ 0x22: a LEN of 0xFF followed by SEQ 0x01 would be a new start. */
        size_t n = make_drive_frame(buf, 0x22, 1, 10, 10);
        buf[7] = lengths[i];
        proto_init(&p);
        push_all(&p, buf, n, &c);
        CHECK(c.n == 0);
        CHECK(p.counters.bad_length == 1);
    }
}

void test_len_gives_entry_count(void)
{
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    proto_entry_t entries[3] = {{1, 0, 1, 1}, {2, 0, 2, 2}, {3, 0, 3, 3}};
    proto_parser_t p;
    collected_t c = {0};
    size_t n = make_frame(buf, 4, entries, 3);
    CHECK(buf[7] == 13);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 1);
    CHECK(c.n == 1 && c.frames[0].count == 3 && c.frames[0].entries[2].vr == 3);
}

void test_every_single_bit_flip_rejected(void)
{
    /* HD >= 6 for this length: no flip of 1 bit in LEN..check passes (a LEN flip to
     * another valid length reads other bytes, rejected here by the check as well). */
    uint8_t frame[TEST_FRAME_MAX_BYTES], buf[2 * TEST_FRAME_MAX_BYTES];
    proto_entry_t entries[5] = {{1, 0, 10, -10}, {2, 1, 0, 0}, {3, 0x80, 20, 20}, {4, 2, 0, 0}, {5, 0, 7, 7}};
    size_t n = make_frame(frame, 9, entries, 5);
    size_t m, bit, accepted = 0, next;
    for (bit = 8 * 7; bit < 8 * n; bit++) {
        proto_parser_t p;
        collected_t c = {0};
        memcpy(buf, frame, n);
        buf[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        next = make_drive_frame(buf + n, 10, 1, 1, 1);
        m = n + next;
        proto_init(&p);
        push_all(&p, buf, m, &c);
        proto_flush(&p, collect, &c);
        accepted += c.n;
        CHECK(c.n == 1 && c.frames[0].seq == 10);
    }
    CHECK(accepted == 8 * (n - 7));
}

void test_corrupted_len_costs_one_frame(void)
{
    /* LEN of the first frame says 45: skipping the claimed length would swallow the
     * next two frames; rescanning loses only the corrupted one. */
    uint8_t buf[4 * TEST_FRAME_MAX_BYTES];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = 0;
    unsigned k;
    for (k = 0; k < 4; k++)
        n += make_drive_frame(buf + n, (uint8_t)k, 1, 10, 10);
    buf[7] = 45;      /* a valid length, so only the check can tell */
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 3);
    CHECK(c.n >= 3 && c.frames[0].seq == 1 && c.frames[1].seq == 2 && c.frames[2].seq == 3);
    CHECK(p.counters.bad_crc == 1);
}

void test_frame_hidden_in_false_start_found(void)
{
    /* Garbage that looks like a start and a long LEN, then a real frame inside it. */
    uint8_t buf[TEST_FRAME_MAX_BYTES + 8];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = 0;
    buf[n++] = 0xFF;
    buf[n++] = 0x01;
    buf[n++] = 45;    /* a valid LEN */
    buf[n++] = 9;     /* SEQ */
    n += make_drive_frame(buf + n, 5, 1, -30, 30);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    /* The bogus candidate is still waiting for its bytes; finish it with garbage. */
    {
        uint8_t tail[40];
        memset(tail, 0x00, sizeof tail);
        push_all(&p, tail, sizeof tail, &c);
    }
    CHECK(c.n == 1);
    CHECK(c.n == 1 && c.frames[0].seq == 5 && c.frames[0].entries[0].vl == -30);
    CHECK(p.counters.bad_crc == 1);
}

void test_garbage_counted_as_skipped(void)
{
    uint8_t buf[TEST_FRAME_MAX_BYTES + 8];
    proto_parser_t p;
    collected_t c = {0};
    static const uint8_t garbage[] = {0x12, 0x34, 0x56, 0x55, 0xAA, 0xFF, 0x99};
    size_t n = sizeof garbage;
    memcpy(buf, garbage, n);
    n += make_drive_frame(buf + n, 1, 1, 1, 1);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 1);
    CHECK(p.counters.bytes_skipped == 4);
}

void test_start_byte_needs_sync(void)
{
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = make_drive_frame(buf, 1, 1, 1, 1);
    buf[4] = 0x00;
    buf[5] = 0x00;   /* both sync bytes lost */
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 0);
}

void test_concatenated_frames_all_accepted(void)
{
    uint8_t buf[11 * TEST_FRAME_MAX_BYTES];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = 0;
    unsigned k;
    proto_entry_t entries[PROTO_MAX_ENTRIES];
    for (k = 0; k < PROTO_MAX_ENTRIES; k++) {
        entries[k].addr = (uint8_t)k;
        entries[k].ctrl = 0;
        entries[k].vl = (int8_t)k;
        entries[k].vr = (int8_t)-k;
    }
    for (k = 1; k <= PROTO_MAX_ENTRIES; k++)
        n += make_frame(buf + n, (uint8_t)k, entries, k);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == PROTO_MAX_ENTRIES);
    CHECK(c.frames[10].count == 11 && c.frames[10].entries[10].vr == -10);
    CHECK(p.counters.bytes_skipped == 0);
}

void test_truncated_frame_then_valid_frame(void)
{
    uint8_t buf[2 * TEST_FRAME_MAX_BYTES];
    proto_parser_t p;
    collected_t c = {0};
    size_t n = make_drive_frame(buf, 1, 1, 10, 10) - 5;   /* lost its tail */
    n += make_drive_frame(buf + n, 2, 1, 20, 20);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 1);
    CHECK(c.n == 1 && c.frames[0].seq == 2);
}

void test_flush_releases_swallowed_frame(void)
{
    /* A 4-entry frame cut after its SEQ byte: its claimed 17 body bytes swallow the
     * whole next frame, which only an idle line (flush) can give back. */
    uint8_t buf[3 * TEST_FRAME_MAX_BYTES];
    proto_entry_t entries[4] = {{1, 0, 1, 1}, {2, 0, 2, 2}, {3, 0, 3, 3}, {4, 0, 4, 4}};
    proto_parser_t p;
    collected_t c = {0};
    size_t n = make_frame(buf, 1, entries, 4);
    n = 9;                                    /* keep preamble, sync, start, LEN, SEQ */
    n += make_drive_frame(buf + n, 2, 1, 5, 5);
    proto_init(&p);
    push_all(&p, buf, n, &c);
    CHECK(c.n == 0);
    CHECK(proto_in_frame(&p));
    proto_flush(&p, collect, &c);
    CHECK(c.n == 1);
    CHECK(c.n == 1 && c.frames[0].seq == 2);
    CHECK(p.counters.truncated == 1);
    CHECK(!proto_in_frame(&p));
}
