/* The colour table's index of a BGR pixel: B | G << 8 | R << 16 (colour_classes.py
 * builds the table in this order: entry n is the colour of n's little-endian bytes).
 * Included by the kernels' C files only, not by the headers cffi reads. */
#ifndef COLOUR_INDEX_H
#define COLOUR_INDEX_H

#include <stdint.h>

static inline uint32_t colour_index(const uint8_t *bgr)
{
    return (uint32_t)bgr[0] | ((uint32_t)bgr[1] << 8) | ((uint32_t)bgr[2] << 16);
}

#endif
