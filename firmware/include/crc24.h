/* The frame check (PROTOCOL.md): CRC-24/6.2 of Koopman's CRC tables, 0xbd80de in his
 * notation (x^24 + ... + 1 = 0x17b01bd), MSB first, init 0xFFFFFF, no reflection, no
 * final xor. HD 6 up to 2026 data bits, HD 8 up to 59 bits (users.ece.cmu.edu/~koopman/crc,
 * "Good HD=6 Polynomials"): every frame of 1..11 robots has HD >= 6. */
#ifndef FIELDNAV_CRC24_H
#define FIELDNAV_CRC24_H

#include <stddef.h>
#include <stdint.h>

#define CRC24_POLY 0x7B01BDu      /* 0x17b01bd without its x^24 term */
#define CRC24_INIT 0xFFFFFFu
#define CRC24_MASK 0xFFFFFFu

uint32_t crc24_update(uint32_t crc, uint8_t byte);
uint32_t crc24(const uint8_t *data, size_t n);

#endif
