#ifndef RENDER_KERNELS_H
#define RENDER_KERNELS_H

#include <stddef.h>
#include <stdint.h>

/* Blends one colour onto a width x height BGR uint8 canvas (adjacent pixels, rows
 * canvas_row_bytes apart) in proportion to a size x size float coverage map whose
 * top-left corner lies at canvas pixel (u0, v0), clipped to the canvas:
 * p = (uint8)(p + a * (colour - p) + 0.5), in float arithmetic. */
void blend_coverage(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                    const float *coverage, int size, int u0, int v0,
                    float blue, float green, float red);

/* Lights and exposes a width x height BGR region: out = sat(sat(rint(low * gain)) + noise),
 * noise may be NULL. Rows strides in elements of each array's type. */
void expose(const uint8_t *low, ptrdiff_t low_row, const float *gain, ptrdiff_t gain_row,
            const int16_t *noise, ptrdiff_t noise_row, uint8_t *out, ptrdiff_t out_row,
            int width, int height);

#endif
