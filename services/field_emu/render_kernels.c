/* The emulated camera's per-pixel steps for the windows redrawn every frame
 * (render.py): blending anti-aliased discs and lighting plus sensor noise.
 *
 * Each computes exactly what the numpy / OpenCV expression it replaces computes
 * (the same float operations in the same order; OpenCV's multiply rounds to nearest,
 * ties to even), in one pass instead of several over temporaries.
 */
#include <stddef.h>
#include <stdint.h>

#include "render_kernels.h"

static inline int clamp_u8(int value)
{
    return value < 0 ? 0 : value > 255 ? 255 : value;
}

/* x rounded to the nearest integer, ties to even (the default rounding mode, as
 * OpenCV's cvRound), for |x| < 2^22: adding 1.5 * 2^23 leaves no fraction bits. Unlike
 * lrintf it lets the compiler vectorise the loop. */
static inline float round_to_even(float x)
{
    const float shift = 12582912.0f;
    return (x + shift) - shift;
}

void blend_coverage(uint8_t *region, ptrdiff_t region_row_bytes, int width, int height,
                    const float *coverage, ptrdiff_t coverage_row_floats,
                    float blue, float green, float red)
{
    const float colour[3] = {blue, green, red};
    for (int v = 0; v < height; v++) {
        uint8_t *p = region + v * region_row_bytes;
        const float *a = coverage + v * coverage_row_floats;
        for (int u = 0; u < width; u++, p += 3) {
            if (a[u] == 0.0f)
                continue;  /* p + 0 * (c - p) + 0.5 truncates back to p */
            for (int c = 0; c < 3; c++) {
                float value = (float)p[c];
                value += a[u] * (colour[c] - value);
                p[c] = (uint8_t)(value + 0.5f);
            }
        }
    }
}

void expose(const uint8_t *low, ptrdiff_t low_row, const float *gain, ptrdiff_t gain_row,
            const int16_t *noise, ptrdiff_t noise_row, uint8_t *out, ptrdiff_t out_row,
            int width, int height)
{
    for (int v = 0; v < height; v++) {
        const uint8_t *restrict l = low + v * low_row;
        const float *restrict g = gain + v * gain_row;
        uint8_t *restrict o = out + v * out_row;
        const int n_values = 3 * width;
        if (noise) {
            const int16_t *restrict n = noise + v * noise_row;
            for (int k = 0; k < n_values; k++)
                o[k] = (uint8_t)clamp_u8(clamp_u8((int)round_to_even((float)l[k] * g[k])) + n[k]);
        } else {
            for (int k = 0; k < n_values; k++)
                o[k] = (uint8_t)clamp_u8((int)round_to_even((float)l[k] * g[k]));
        }
    }
}
