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

/* Paints one colour onto a width x height BGR uint8 canvas (rows canvas_row_bytes apart)
 * through a supersampled mask of (supersample * height) x (supersample * width) bytes
 * (rows mask_row_bytes apart; non-zero: the shape covers that subpixel): each pixel
 * becomes what nearest upsampling by `supersample` (4: -1 returned otherwise), painting
 * the colour on the covered subpixels and halving back down twice gives, each halving
 * OpenCV's 2x INTER_AREA of uint8 values: (a + b + c + d + 2) >> 2. Returns 0. */
int paint_supersampled(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                       const uint8_t *mask, ptrdiff_t mask_row_bytes, int supersample,
                       int blue, int green, int red);

#endif
