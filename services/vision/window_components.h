#ifndef WINDOW_COMPONENTS_H
#define WINDOW_COMPONENTS_H

#include <stddef.h>
#include <stdint.h>

#define WC_MAX_CLASSES 8

/* The colour table's summary: one entry per cube of WC_CELL_LEVELS^3 colours (the
 * top 8 - WC_CELL_SHIFT bits of B, G and R), holding the class bits that every colour
 * of the cube shares, or WC_MIXED where they differ (or all are WC_MIXED: then
 * the table itself answers). Most of a window is floor and robot body, whose noisy
 * colours sit in cubes of no class: the summary (32 KiB) stays in the cache where
 * the 16 MiB table would not, and gives those pixels' bits without touching it. */
#define WC_CELL_SHIFT 3
#define WC_CELL_LEVELS (1 << WC_CELL_SHIFT)
#define WC_SUMMARY_CELLS (1 << (3 * (8 - WC_CELL_SHIFT)))
#define WC_MIXED 0xFF
/* After the cells, two bytes: the least chroma (the largest of B, G, R less the
 * smallest) and the least value (the largest of B, G, R) of any colour with a class.
 * Floor and robot bodies are greyer or darker: a window's pixels are tested against
 * them several at a time, and only those that reach both are looked up. */
#define WC_SUMMARY_LEAST_CHROMA WC_SUMMARY_CELLS
#define WC_SUMMARY_LEAST_VALUE (WC_SUMMARY_CELLS + 1)
#define WC_SUMMARY_BYTES (WC_SUMMARY_CELLS + 2)

/* A window's sides, as bits. */
#define WC_LEFT 1
#define WC_TOP 2
#define WC_RIGHT 4
#define WC_BOTTOM 8

/* One connected component of one colour class inside one window. */
typedef struct wc_component {
    int32_t window;                 /* index of its window */
    int32_t colour_class;           /* its class: bit number in the class bits */
    int32_t area;                   /* pixels */
    int32_t u0, v0, u1, v1;         /* bounding box, image pixels, u1 and v1 exclusive */
    int32_t label;                  /* its number among its window's components of its class, from 1 */
    int32_t mask;                   /* where its mask starts in masks (mask class only), or -1 */
    double u, v;                    /* centroid, image pixels */
} wc_component_t;

/* Fills summary (WC_SUMMARY_BYTES) from table (see WC_CELL_SHIFT and WC_SUMMARY_LEAST_CHROMA). */
void colour_summary(const uint8_t *table, uint8_t *summary);

/* Class bits of each pixel of a width x height BGR image (which may be strided: any
 * row and pixel steps), as colour_lookup (colour_lookup.h) gives them, read through
 * the summary. */
void summary_lookup(const uint8_t *table, const uint8_t *summary, const uint8_t *src, ptrdiff_t src_row_bytes,
                    ptrdiff_t src_pixel_bytes, int width, int height, uint8_t *dst, ptrdiff_t dst_row_bytes);

/* The 8-connected components of every colour class in each window of an image.
 *
 * Window k is windows[4k .. 4k+3] = u0, v0, u1, v1 (image pixels, exclusive ends).
 * A pixel's classes are table[B | G << 8 | R << 16] (read through summary, made by
 * colour_summary from the same table); a pixel belongs to class c's
 * components when its bit c is set. Components of class c smaller than
 * floor_by_class[c] pixels are left out. Components are listed window by window,
 * class by class, each class's in the raster order of their first pixel.
 *
 * Components carry their number (label) among their window's components of their
 * class, the small ones counted too, in the order listed. For class mask_class
 * (-1: none), each component listed of at least mask_min_area pixels gets a mask of
 * its bounding box in masks (row by row, u1 - u0 wide: 0xFF on its pixels, 0
 * elsewhere, other components' pixels too), starting at its `mask`; masks hold
 * mask_room bytes, and *mask_bytes (NULL: not wanted) receives the bytes all the
 * masks needed: those that do not fit have mask -1 (call again with more room).
 *
 * sides (NULL: not wanted) receives per window the sides (WC_LEFT | WC_TOP |
 * WC_RIGHT | WC_BOTTOM) that any component listed reaches, other than the image's own
 * edges: where its window cuts something off.
 *
 * window_classes (NULL: none) may give window k's class bits already looked up
 * (window_classes[k], rows of u1 - u0 bytes, as recall_classes gives them; NULL:
 * look them up here).
 *
 * Returns the number of components found (only the first max_components are
 * written: call again with more room if it is larger), -(k + 1) if window k does not
 * fit the image, or -1000000 if scratch memory could not be allocated. */
int window_components(const uint8_t *table, const uint8_t *summary, const uint8_t *image,
                      int image_width, int image_height,
                      ptrdiff_t image_row_bytes, const int32_t *windows, int n_windows,
                      const int32_t *floor_by_class, int mask_class, int32_t mask_min_area,
                      uint8_t *masks, ptrdiff_t mask_room, ptrdiff_t *mask_bytes,
                      wc_component_t *components, int max_components, int32_t *sides,
                      const uint8_t *const *window_classes);

/* The class bits of a width x height window at column u0, row v0 of the image
 * (pixels: its first pixel, rows row_bytes apart, adjacent pixels) into classes (rows
 * of width bytes), as summary_lookup gives them. A row whose pixels are byte for byte
 * the same in one of n_earlier windows seen before that holds the whole row
 * (earlier_places[4e..4e+3]: its u0, v0, u1, v1 in the image; earlier_pixels[e]: its
 * rows of 3 * (u1 - u0) bytes, one after the other; earlier_classes[e]: their class
 * bits, as classes) takes that window's bits instead of being looked up; source[v]
 * receives the e row v was taken from, or -1. A row not taken whole takes the bits of
 * its stretches of 32 pixels that are the same in the first earlier window found to
 * hold its first such stretch the same (else in the one the last row taken came
 * from). At most 64 earlier windows are read. Returns how many rows were taken whole. */
int recall_classes(const uint8_t *table, const uint8_t *summary, const uint8_t *pixels, ptrdiff_t row_bytes,
                   int32_t u0, int32_t v0, int width, int height, int n_earlier, const int32_t *earlier_places,
                   const uint8_t *const *earlier_pixels, const uint8_t *const *earlier_classes,
                   uint8_t *classes, int32_t *source);

/* Whether a width x height window's pixels (its first pixel, rows row_bytes apart,
 * adjacent pixels) are byte for byte those of kept (rows of 3 * width bytes, one after
 * the other); the rows are compared top to bottom up to the first that differs. */
int same_pixels(const uint8_t *pixels, ptrdiff_t row_bytes, const uint8_t *kept, int width, int height);

/* A kept window's copy (kept: rows of 3 * width bytes, one after the other) made that of
 * the window pixels (its first pixel, rows row_bytes apart, adjacent pixels) whose rows
 * v with source[v] == from (recall_classes's source) are already the same: every other
 * row copied in. */
void refresh_rows(uint8_t *kept, const uint8_t *pixels, ptrdiff_t row_bytes, int width, int height,
                  const int32_t *source, int32_t from);

/* Over a width x height BGR window (its first pixel, rows row_bytes apart, adjacent
 * pixels), each pixel classed as summary_lookup does and valued by its brightest
 * channel (HSV's V): returns the highest value of a pixel of no class, or -1 when
 * every pixel has a class; middle[0] and middle[1] receive the values at sorted
 * positions (n - 1) / 2 and n / 2 of the n pixels whose classes include class_bit
 * (their median is the mean of the two), or -1 when there are none. The bridge test's
 * early answer (stages/highlights.py), in one pass. */
int level_stats(const uint8_t *table, const uint8_t *summary, const uint8_t *bgr, ptrdiff_t row_bytes,
                int width, int height, uint8_t class_bit, int32_t *middle);

/* A window's levels for the bridge test's early answer: its pixels of one class
 * counted by value (the brightest channel), and per row the value of its brightest
 * classless pixel (-1: none). */
#define WC_LEVELS 256
typedef struct wc_levels {
    int32_t histogram[256];   /* WC_LEVELS: cffi's cdef takes no macro as a size */
    int32_t count;
    int16_t *row_tops;        /* room for the window's rows */
} wc_levels_t;

/* The pairs (i, j), i < j, of n rectangles (rects[4k .. 4k+3] = u0, v0, u1, v1, exclusive
 * ends, inside the width x height image) that the bridge test (stages/highlights.py)
 * must still ask about: both outlined (outlined[k] nonzero), no more than gap_px apart
 * (the largest of the gaps between them along u and v), and not answered "no" early
 * by their window (both rectangles, pad_px around, inside the image; row_bytes
 * apart, adjacent pixels): its levels (level_stats) find a classless pixel, and either
 * no pixel of class_bit or a classless pixel at least as bright as
 * min(the class's median + core_above, most_level). Written to pairs[2m], pairs[2m + 1]
 * (room for n (n - 1) / 2 pairs) in the order i, then j; returns how many.
 *
 * Windows answered "no" before may be kept: n_kept of them, kept_rects[4e .. 4e+3]
 * their places, kept_pixels[e] their pixels (rows of 3 (u1 - u0) bytes, one after the
 * other), kept_levels[e] their levels. A window that is, byte for byte, a kept one is
 * "no" without its levels, and that kept window's kept_used[e] becomes tick
 * (*n_found_again counts them); a window that shares its first, middle or last row
 * with one kept at its place gets its levels from that one's, its rows that differ
 * looked at again. The windows found "no" from their levels are written to
 * fresh[4f .. 4f+3] (room for n (n - 1) / 2), *n_fresh of them, their levels to
 * fresh_levels[f] (each with room for its rows), and to fresh_like[f] the kept window
 * their levels came from (-1: none). */
int bridge_pairs(const uint8_t *table, const uint8_t *summary, const uint8_t *image, int image_width,
                 int image_height, ptrdiff_t row_bytes, const int32_t *rects, const uint8_t *outlined, int n,
                 int32_t gap_px, int32_t pad_px, int32_t core_above, int32_t most_level, uint8_t class_bit,
                 int n_kept, const int32_t *kept_rects, const uint8_t *const *kept_pixels,
                 const wc_levels_t *kept_levels, int64_t *kept_used, int64_t tick, int32_t *pairs, int32_t *fresh,
                 wc_levels_t *fresh_levels, int32_t *fresh_like, int32_t *n_fresh, int32_t *n_found_again);

/* Joins overlapping rectangles (rects[4k .. 4k+3] = u0, v0, u1, v1, exclusive ends)
 * until none overlap, in place, as stages/windows.merge_rects does: each round joins
 * every set of rectangles linked by overlaps into their union, listed in the order
 * of each set's first rectangle. Returns how many are left, or -1 if scratch memory
 * could not be allocated. */
int merge_windows(int32_t *rects, int n);

/* The rectangles clipped to a width x height image, those left empty dropped (the
 * rest keep their order), then merge_windows; in place, returns how many are left. */
int clip_and_merge_windows(int32_t *rects, int n, int width, int height);

#endif
