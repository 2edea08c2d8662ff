#ifndef LEVEL_STATS_H
#define LEVEL_STATS_H

#include <stddef.h>
#include <stdint.h>

/* Over a width x height BGR window (rows bgr_row_bytes apart, pixels 3 bytes) and its
 * class bits (rows bits_row_bytes apart): each pixel's value, its brightest channel
 * (HSV's V). Writes into histogram_out[256] how many pixels with class_bit set have
 * each value, and returns the highest value of a pixel of no class (bits 0), or -1
 * when every pixel has a class. */
int level_stats(const uint8_t *bgr, ptrdiff_t bgr_row_bytes, const uint8_t *bits, ptrdiff_t bits_row_bytes,
                int width, int height, uint8_t class_bit, int32_t *histogram_out);

#endif
