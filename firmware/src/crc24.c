/* CRC-24 (crc24.h), bitwise: 8 shifts a byte is cheap enough at 960 bytes/s and keeps
 * a 1 KiB table out of the robot's RAM. */
#include "crc24.h"

uint32_t crc24_update(uint32_t crc, uint8_t byte)
{
    int bit;
    crc ^= (uint32_t)byte << 16;
    for (bit = 0; bit < 8; bit++)
        crc = (crc & 0x800000u) ? ((crc << 1) ^ CRC24_POLY) & CRC24_MASK : (crc << 1) & CRC24_MASK;
    return crc;
}

uint32_t crc24(const uint8_t *data, size_t n)
{
    uint32_t crc = CRC24_INIT;
    size_t i;
    for (i = 0; i < n; i++)
        crc = crc24_update(crc, data[i]);
    return crc;
}
