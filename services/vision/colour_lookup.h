#ifndef COLOUR_LOOKUP_H
#define COLOUR_LOOKUP_H

#include <stddef.h>
#include <stdint.h>

/* dst[v][u] = table[B | G << 8 | R << 16] of src pixel (u, v), for a width x height
 * region; strides in bytes, so src may be a window or a sparse grid of an image. */
void colour_lookup(const uint8_t *table, const uint8_t *src, ptrdiff_t src_row_bytes,
                   ptrdiff_t src_pixel_bytes, int width, int height,
                   uint8_t *dst, ptrdiff_t dst_row_bytes);

#endif
