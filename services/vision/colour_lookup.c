/* Colour classes of BGR pixels by one table lookup each (see colour_classes.py).
 *
 * The table holds, for every 24-bit BGR colour, the bits of the colour classes that
 * accept it; Python fills it once from OpenCV's own HSV conversion and thresholds,
 * so a lookup gives exactly the bits that the HSV path gives, in one pass over the
 * pixels instead of six (convert, split, three lookups, two ANDs).
 */
#include <stddef.h>
#include <stdint.h>

#include "colour_index.h"
#include "colour_lookup.h"

void colour_lookup(const uint8_t *table, const uint8_t *src, ptrdiff_t src_row_bytes,
                   ptrdiff_t src_pixel_bytes, int width, int height,
                   uint8_t *dst, ptrdiff_t dst_row_bytes)
{
    for (int v = 0; v < height; v++) {
        const uint8_t *p = src + v * src_row_bytes;
        uint8_t *q = dst + v * dst_row_bytes;
        for (int u = 0; u < width; u++, p += src_pixel_bytes)
            q[u] = table[colour_index(p)];
    }
}

