/* The levels the bridge test's early answer needs (stages/highlights.py): one pass
 * over the window, where numpy took a dozen (channel maxima, masks, a sort for the
 * median). */
#include "level_stats.h"

#include <string.h>

int level_stats(const uint8_t *bgr, ptrdiff_t bgr_row_bytes, const uint8_t *bits, ptrdiff_t bits_row_bytes,
                int width, int height, uint8_t class_bit, int32_t *histogram_out) {
    int classless_top = -1;
    memset(histogram_out, 0, 256 * sizeof *histogram_out);
    for (int v = 0; v < height; v++) {
        const uint8_t *pixel = bgr + v * bgr_row_bytes;
        const uint8_t *bit = bits + v * bits_row_bytes;
        for (int u = 0; u < width; u++, pixel += 3) {
            int value = pixel[0] > pixel[1] ? pixel[0] : pixel[1];
            if (pixel[2] > value)
                value = pixel[2];
            if (bit[u] == 0) {
                if (value > classless_top)
                    classless_top = value;
            } else if (bit[u] & class_bit) {
                histogram_out[value]++;
            }
        }
    }
    return classless_top;
}
