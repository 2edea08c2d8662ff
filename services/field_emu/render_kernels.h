#ifndef RENDER_KERNELS_H
#define RENDER_KERNELS_H

#include <stddef.h>
#include <stdint.h>

/* Blends one colour onto a width x height BGR uint8 region in proportion to a float
 * coverage map: p = (uint8)(p + a * (colour - p) + 0.5), in float arithmetic. */
void blend_coverage(uint8_t *region, ptrdiff_t region_row_bytes, int width, int height,
                    const float *coverage, ptrdiff_t coverage_row_floats,
                    float blue, float green, float red);

/* Lights and exposes a width x height BGR region: out = sat(sat(rint(low * gain)) + noise),
 * noise may be NULL. Rows strides in elements of each array's type. */
void expose(const uint8_t *low, ptrdiff_t low_row, const float *gain, ptrdiff_t gain_row,
            const int16_t *noise, ptrdiff_t noise_row, uint8_t *out, ptrdiff_t out_row,
            int width, int height);

#endif
