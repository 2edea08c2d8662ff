/* CRC-16/CCITT-FALSE, bitwise: 8 shifts a byte is cheap enough at 960 bytes/s and
 * keeps a 512-byte table out of the robot's RAM. */
#include "crc16.h"

#define CRC16_POLY 0x1021u

uint16_t crc16_update(uint16_t crc, uint8_t byte)
{
    int bit;
    crc ^= (uint16_t)((uint16_t)byte << 8);
    for (bit = 0; bit < 8; bit++)
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ CRC16_POLY) : (uint16_t)(crc << 1);
    return crc;
}

uint16_t crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = CRC16_INIT;
    size_t i;
    for (i = 0; i < n; i++)
        crc = crc16_update(crc, data[i]);
    return crc;
}
