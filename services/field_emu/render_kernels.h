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

/* Disc centres are placed to 1/DISC_SUBPIXEL_STEPS px (render.py's constant of that name). */
#define DISC_SUBPIXEL_STEPS 16
/* A disc to blend is DISC_FIELDS doubles: x_mm, y_mm, radius_mm (field frame), blue, green, red. */
#define DISC_FIELDS 6

/* Blends n_discs discs (DISC_FIELDS doubles each, in order) onto a width x height BGR uint8
 * canvas (rows canvas_row_bytes apart) whose pixel (0, 0) is output pixel (origin_u, origin_v),
 * each exactly as render.py's Renderer._blend_disc: anti-aliased by disc_coverage, centred
 * to 1/DISC_SUBPIXEL_STEPS px. (field_u, field_v): the output pixel under the field origin;
 * mm_per_px the camera's scale. */
void blend_discs(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes, int origin_u, int origin_v,
                 double field_u, double field_v, double mm_per_px, const double *discs, int n_discs);

/* A window of a frame in one pass: a copy of the unlit width x height region low (output pixel
 * (origin_u, origin_v) at its top-left corner) with the discs blended on (blend_discs), then
 * lit and exposed as expose does, into out. gain and noise point at the window's first pixel
 * of their full-frame arrays (noise may be NULL); row strides in elements. */
void discs_exposed(const uint8_t *low, ptrdiff_t low_row, int width, int height, int origin_u, int origin_v,
                   double field_u, double field_v, double mm_per_px, const double *discs, int n_discs,
                   const float *gain, ptrdiff_t gain_row, const int16_t *noise, ptrdiff_t noise_row,
                   uint8_t *out, ptrdiff_t out_row);

#endif
