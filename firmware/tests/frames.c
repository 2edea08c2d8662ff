#include "crc24.h"
#include "frames.h"

size_t make_frame(uint8_t *out, uint8_t seq, const proto_entry_t *entries, unsigned count)
{
    size_t n = 0;
    unsigned i;
    uint32_t crc;
    size_t len_at;
    out[n++] = 0x55; out[n++] = 0x55; out[n++] = 0x55; out[n++] = 0x55;
    out[n++] = 0xFF; out[n++] = 0xFF; out[n++] = 0x01;
    len_at = n;
    out[n++] = (uint8_t)(1 + 4 * count);
    out[n++] = seq;
    for (i = 0; i < count; i++) {
        out[n++] = entries[i].addr;
        out[n++] = entries[i].ctrl;
        out[n++] = (uint8_t)entries[i].vl;
        out[n++] = (uint8_t)entries[i].vr;
    }
    crc = crc24(&out[len_at], n - len_at);
    out[n++] = (uint8_t)(crc >> 16);
    out[n++] = (uint8_t)((crc >> 8) & 0xFF);
    out[n++] = (uint8_t)(crc & 0xFF);
    return n;
}

size_t make_drive_frame(uint8_t *out, uint8_t seq, uint8_t addr, int8_t vl, int8_t vr)
{
    proto_entry_t entry;
    entry.addr = addr;
    entry.ctrl = PROTO_DRIVE;
    entry.vl = vl;
    entry.vr = vr;
    return make_frame(out, seq, &entry, 1);
}
