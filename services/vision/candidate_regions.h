#ifndef CANDIDATE_REGIONS_H
#define CANDIDATE_REGIONS_H

#include <stdint.h>

/* The candidate pass's regions (stages/candidates.py): on a rows x cols grid of class
 * bits (any nonzero cell is of some class), the grid grown by one cell in all eight
 * directions (a 3 x 3 dilation: cells less than two steps apart join), its
 * 8-connected regions that lie in no hole of another region, each one's bounding
 * box taken back in by the cell it grew (except where the grid's border stopped
 * it), as full-image rectangles: grid cell j is image pixel offset + j * step, and
 * each side moves out by pad pixels (u0, v0, u1, v1, exclusive ends).
 *
 * The regions and their order are those of OpenCV's findContours(RETR_EXTERNAL) on
 * the dilated grid with one boundingRect each (the reference the tests compare):
 * the reverse raster order of each region's first cell.
 *
 * Writes up to max_rects rectangles to rects (4 int32 each) and returns how many
 * regions there are (call again with more room if that is more than max_rects), or
 * -1 if scratch memory could not be allocated. */
int candidate_regions(const uint8_t *bits, int cols, int rows, int step, int offset, int pad,
                      int32_t *rects, int max_rects);

#endif
