#ifndef COLOUR_LOOKUP_H
#define COLOUR_LOOKUP_H

#include <stddef.h>
#include <stdint.h>

/* dst[v][u] = table[B | G << 8 | R << 16] of src pixel (u, v), for a width x height
 * region; strides in bytes, so src may be a window or a sparse grid of an image. */
void colour_lookup(const uint8_t *table, const uint8_t *src, ptrdiff_t src_row_bytes,
                   ptrdiff_t src_pixel_bytes, int width, int height,
                   uint8_t *dst, ptrdiff_t dst_row_bytes);

/* Windows of one image (pixels 3 bytes apart) into a mosaic_width-wide contiguous
 * mosaic: window k, given as u0, v0, u1, v1 (image) and x, y (mosaic) in
 * windows[6k .. 6k+5], gets its class bits at (x, y) in bits, k + 1 at the same place
 * in owner, and the OR of its bits in present[k]. Returns 0, or without writing
 * anything 1 + the index of the first window that does not fit the image or the
 * mosaic, or -1 for more than 255 windows. */
int colour_lookup_windows(const uint8_t *table, const uint8_t *image, int image_width, int image_height,
                          ptrdiff_t image_row_bytes, const int32_t *windows, int n_windows,
                          uint8_t *bits, uint8_t *owner, int mosaic_width, int mosaic_height,
                          uint8_t *present);

#endif
