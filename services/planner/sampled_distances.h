#ifndef SAMPLED_DISTANCES_H
#define SAMPLED_DISTANCES_H

#include <stdint.h>

/* The exact Euclidean distance (pixels) from sampled pixels of a rows x cols image
 * (occupied[r * cols + c] != 0: an occupied pixel) to the nearest occupied pixel: at rows
 * first, first + step, ... below rows and the same columns, written row by row into out
 * (sampled rows x sampled columns). A pixel of an image with nothing occupied gets INFINITY.
 *
 * The squared distance is found in integers (Felzenszwalb & Huttenlocher, "Distance
 * Transforms of Sampled Functions", Theory of Computing 8, 2012: the nearest occupied pixel
 * of each column, then the lower envelope of the parabolas along each sampled row, its
 * breakpoints compared as fractions), so it is exact; its square root is rounded to the
 * nearest float. Returns 0, or -1 when out of memory. */
int sampled_distances(const uint8_t *occupied, int rows, int cols, int first, int step, float *out);

#endif
