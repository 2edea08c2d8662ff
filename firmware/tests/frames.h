/* Test-only frame encoder, written from PROTOCOL.md independently of the parser. */
#ifndef FIELDNAV_TEST_FRAMES_H
#define FIELDNAV_TEST_FRAMES_H

#include <stddef.h>
#include <stdint.h>
#include "protocol.h"

#define TEST_FRAME_MAX_BYTES 64

size_t make_frame(uint8_t *out, uint8_t seq, const proto_entry_t *entries, unsigned count);
size_t make_drive_frame(uint8_t *out, uint8_t seq, uint8_t addr, int8_t vl, int8_t vr);

#endif
