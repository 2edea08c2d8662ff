/* The emulated camera's per-pixel steps for the windows redrawn every frame
 * (render.py): blending anti-aliased discs and lighting plus sensor noise.
 *
 * Each computes exactly what the numpy / OpenCV expression it replaces computes
 * (the same float operations in the same order; OpenCV's multiply rounds to nearest,
 * ties to even; its 2x area resize of uint8 rounds (a + b + c + d + 2) >> 2), in one
 * pass instead of several over temporaries.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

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

void blend_coverage(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                    const float *coverage, int size, int u0, int v0,
                    float blue, float green, float red)
{
    const float colour[3] = {blue, green, red};
    const int a0 = u0 < 0 ? 0 : u0, a1 = u0 + size > width ? width : u0 + size;
    const int b0 = v0 < 0 ? 0 : v0, b1 = v0 + size > height ? height : v0 + size;
    for (int v = b0; v < b1; v++) {
        uint8_t *p = canvas + v * canvas_row_bytes + 3 * (ptrdiff_t)a0;
        const float *a = coverage + (ptrdiff_t)(v - v0) * size + (a0 - u0);
        for (int u = a0; u < a1; u++, p += 3, a++) {
            if (*a == 0.0f)
                continue;  /* p + 0 * (c - p) + 0.5 truncates back to p */
            for (int c = 0; c < 3; c++) {
                float value = (float)p[c];
                value += *a * (colour[c] - value);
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

/* The covered subpixels among the 2x2 at (row, col) of a mask. */
static inline int covered_2x2(const uint8_t *mask, ptrdiff_t row_bytes, int col)
{
    return (mask[col] != 0) + (mask[col + 1] != 0) + (mask[row_bytes + col] != 0) + (mask[row_bytes + col + 1] != 0);
}

int paint_supersampled(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                       const uint8_t *mask, ptrdiff_t mask_row_bytes, int supersample,
                       int blue, int green, int red)
{
    const int colour[3] = {blue, green, red};
    if (supersample != 4)
        return -1;
    for (int v = 0; v < height; v++) {
        const uint8_t *top = mask + 4 * (ptrdiff_t)v * mask_row_bytes;      /* subpixel rows 0-1 */
        const uint8_t *bottom = top + 2 * mask_row_bytes;                   /* subpixel rows 2-3 */
        uint8_t *p = canvas + v * canvas_row_bytes;
        for (int u = 0; u < width; u++, p += 3) {
            uint32_t rows[4];
            for (int i = 0; i < 4; i++)
                memcpy(&rows[i], top + i * mask_row_bytes + 4 * u, sizeof rows[i]);
            if ((rows[0] | rows[1] | rows[2] | rows[3]) == 0)
                continue;  /* every subpixel keeps the pixel's value, and so do its averages */
            if ((rows[0] & rows[1] & rows[2] & rows[3]) == 0xFFFFFFFFu) {
                for (int c = 0; c < 3; c++)
                    p[c] = (uint8_t)colour[c];
                continue;
            }
            /* First halving: each 2x2 quad holds n subpixels of the colour and 4 - n of the pixel. */
            const int n[4] = {covered_2x2(top, mask_row_bytes, 4 * u), covered_2x2(top, mask_row_bytes, 4 * u + 2),
                              covered_2x2(bottom, mask_row_bytes, 4 * u), covered_2x2(bottom, mask_row_bytes, 4 * u + 2)};
            for (int c = 0; c < 3; c++) {
                int sum = 2;
                for (int k = 0; k < 4; k++)
                    sum += (n[k] * colour[c] + (4 - n[k]) * p[c] + 2) >> 2;
                p[c] = (uint8_t)(sum >> 2);   /* the second halving */
            }
        }
    }
    return 0;
}
