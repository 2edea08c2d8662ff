/* Colour classes of BGR pixels by one table lookup each (see colour_classes.py).
 *
 * The table holds, for every 24-bit BGR colour, the bits of the colour classes that
 * accept it; Python fills it once from OpenCV's own HSV conversion and thresholds,
 * so a lookup gives exactly the bits that the HSV path gives, in one pass over the
 * pixels instead of six (convert, split, three lookups, two ANDs).
 */
#include <stddef.h>
#include <stdint.h>

#include "colour_lookup.h"

void colour_lookup(const uint8_t *table, const uint8_t *src, ptrdiff_t src_row_bytes,
                   ptrdiff_t src_pixel_bytes, int width, int height,
                   uint8_t *dst, ptrdiff_t dst_row_bytes)
{
    for (int v = 0; v < height; v++) {
        const uint8_t *p = src + v * src_row_bytes;
        uint8_t *q = dst + v * dst_row_bytes;
        for (int u = 0; u < width; u++, p += src_pixel_bytes)
            q[u] = table[(uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16)];
    }
}

int colour_lookup_windows(const uint8_t *table, const uint8_t *image, int image_width, int image_height,
                          ptrdiff_t image_row_bytes, const int32_t *windows, int n_windows,
                          uint8_t *bits, uint8_t *owner, int mosaic_width, int mosaic_height,
                          uint8_t *present)
{
    if (n_windows > 255)
        return -1;
    for (int k = 0; k < n_windows; k++) {
        const int32_t *w = windows + 6 * k;
        if (w[0] < 0 || w[1] < 0 || w[2] > image_width || w[3] > image_height || w[2] < w[0] || w[3] < w[1]
            || w[4] < 0 || w[5] < 0 || w[4] + (w[2] - w[0]) > mosaic_width || w[5] + (w[3] - w[1]) > mosaic_height)
            return k + 1;
    }
    for (int k = 0; k < n_windows; k++) {
        const int32_t *w = windows + 6 * k;  /* u0, v0, u1, v1 in the image; x, y in the mosaic */
        const int width = w[2] - w[0], height = w[3] - w[1];
        uint8_t seen = 0;
        for (int v = 0; v < height; v++) {
            const uint8_t *p = image + (w[1] + v) * image_row_bytes + 3 * (ptrdiff_t)w[0];
            uint8_t *q = bits + (ptrdiff_t)(w[5] + v) * mosaic_width + w[4];
            uint8_t *o = owner + (ptrdiff_t)(w[5] + v) * mosaic_width + w[4];
            for (int u = 0; u < width; u++, p += 3) {
                const uint8_t b = table[(uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16)];
                q[u] = b;
                o[u] = (uint8_t)(k + 1);
                seen |= b;
            }
        }
        present[k] = seen;
    }
    return 0;
}
