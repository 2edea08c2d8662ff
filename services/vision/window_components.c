/* Connected components of each colour class in windows of a frame (thesis 3.3.1:
 * "8-connected components", with area and centroid from the moments).
 *
 * Two-pass labelling of runs (horizontal stretches of a class's pixels: a run takes
 * the label of the runs above it that it touches, joined in a union-find where it
 * touches several; Rosenfeld & Pfaltz, 1966, on runs as in He et al., 2008), per
 * class present in a window, straight on the frame:
 * each pixel's classes come from the colour table (colour_lookup.c), so the windows
 * need no copying, packing or per-class masks, and a frame's windows cost one call.
 * A window's classes may also come in already looked up: recall_classes takes the
 * rows a window shares byte for byte with windows seen before from those windows.
 */
#include <stdlib.h>
#include <string.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "colour_index.h"
#include "window_components.h"
#include "union_find.h"

typedef struct accumulator {
    int64_t area, sum_u, sum_v;
    int32_t u0, v0, u1, v1;
} accumulator_t;

/* Scratch for the largest window: class bits, the runs of one class (per row, in
 * order: first and one-past-last column, provisional label), the row each run
 * starts, the union-find of provisional labels and, per set, its final label and
 * running sums. */
typedef struct scratch {
    uint8_t *bits;
    int32_t *run_start, *run_end, *run_label, *row_first, *parent, *final, *mask_at;
    accumulator_t *sums;
    /* Per row of the window: the classes present in it, and the first and one-past-
     * last column holding any class (a robot's window is mostly floor and body: the
     * run search visits only the rows and columns where its class can be). */
    uint8_t *row_classes;
    int32_t *row_lo, *row_hi;
} scratch_t;

static void release(scratch_t *s)
{
    free(s->bits); free(s->run_start); free(s->run_end); free(s->run_label);
    free(s->row_first); free(s->parent); free(s->final); free(s->mask_at); free(s->sums);
    free(s->row_classes); free(s->row_lo); free(s->row_hi);
}

static int reserve(scratch_t *s, ptrdiff_t area, ptrdiff_t rows)
{
    /* A row of W pixels holds at most ceil(W / 2) runs. */
    const size_t runs = (size_t)area / 2 + (size_t)rows + 2;
    s->bits = malloc((size_t)area + 1);
    s->run_start = malloc(sizeof(int32_t) * runs);
    s->run_end = malloc(sizeof(int32_t) * runs);
    s->run_label = malloc(sizeof(int32_t) * runs);
    s->row_first = malloc(sizeof(int32_t) * ((size_t)rows + 2));
    s->parent = malloc(sizeof(int32_t) * runs);
    s->final = malloc(sizeof(int32_t) * runs);
    s->mask_at = malloc(sizeof(int32_t) * runs);
    s->sums = malloc(sizeof(accumulator_t) * runs);
    s->row_classes = malloc((size_t)rows + 1);
    s->row_lo = malloc(sizeof(int32_t) * ((size_t)rows + 1));
    s->row_hi = malloc(sizeof(int32_t) * ((size_t)rows + 1));
    return s->bits && s->run_start && s->run_end && s->run_label && s->row_first && s->parent && s->final && s->mask_at && s->sums
        && s->row_classes && s->row_lo && s->row_hi;
}

/* The first pixel from u on (before end, else end) of class bits q that has class
 * bit `bit` (having 0) or lacks it (having 1; with having 0, bit may hold several
 * classes: the first pixel of any); eight pixels a step while all eight are alike
 * (most of a row is floor, most of a run inside an obstacle). */
static inline int skip_pixels(const uint8_t *q, int u, int end, uint8_t bit, int having)
{
    const uint64_t all = 0x0101010101010101ull * bit, wanted = having ? all : 0;
    for (uint64_t eight; u + 8 <= end; u += 8) {
        memcpy(&eight, q + u, 8);
        if ((eight & all) != wanted)
            break;
    }
    while (u < end && !(q[u] & bit) == !having)
        u++;
    return u;
}

/* Labels the runs of class bit `bit` in a width x height image of class bits (8-connected:
 * a run joins every run of the row above that overlaps it or touches it
 * diagonally). Returns the number of provisional labels + 1. */
static int32_t label_runs(scratch_t *s, const uint8_t *bits, int width, int height, uint8_t bit)
{
    int32_t n_runs = 0, next = 1;
    for (int v = 0; v < height; v++) {
        const uint8_t *q = bits + (ptrdiff_t)v * width;
        s->row_first[v] = n_runs;
        int32_t above = v > 0 ? s->row_first[v - 1] : 0;
        const int32_t above_end = n_runs;
        if (!(s->row_classes[v] & bit))
            continue;   /* no run of this class in the row */
        const int row_end = s->row_hi[v];
        for (int u = s->row_lo[v];;) {
            u = skip_pixels(q, u, row_end, bit, 0);
            if (u == row_end)
                break;
            const int32_t start = u;
            u = skip_pixels(q, u, row_end, bit, 1);
            const int32_t end = u;
            /* Runs above that end before this one's diagonal reach cannot touch it, nor any later run. */
            while (above < above_end && s->run_end[above] < start)
                above++;
            int32_t label = 0;
            for (int32_t a = above; a < above_end && s->run_start[a] <= end; a++)
                label = label ? (s->run_label[a] == label ? label : join(s->parent, label, s->run_label[a]))
                              : s->run_label[a];
            if (!label) {
                label = next++;
                s->parent[label] = label;
            }
            s->run_start[n_runs] = start;
            s->run_end[n_runs] = end;
            s->run_label[n_runs] = label;
            n_runs++;
        }
    }
    s->row_first[height] = n_runs;
    return next;
}

/* Asks for one row of a window's pixels ahead of its classification. A new frame is
 * not in the cache and a window's rows are short stretches far apart, which the
 * hardware's own prefetcher does not foresee; asked for PREFETCH_ROWS_AHEAD rows
 * before they are read, they arrive while the rows between are classified (asked
 * for all at once at the start of the call, most were not there in time: more
 * rows than the memory system keeps in flight). */
enum { PREFETCH_ROWS_AHEAD = 3 };

static inline void prefetch_row(const uint8_t *row, int width)
{
#if defined(__GNUC__)
    enum { CACHE_LINE_BYTES = 64 };
    for (ptrdiff_t at = 0; at < 3 * (ptrdiff_t)width; at += CACHE_LINE_BYTES)
        __builtin_prefetch(row + at);
    __builtin_prefetch(row + 3 * (ptrdiff_t)width - 1);
#else
    (void)row; (void)width;
#endif
}

/* Before a window's rows are read top to bottom: its first PREFETCH_ROWS_AHEAD rows asked for. */
static inline void prefetch_first_rows(const uint8_t *first_row, ptrdiff_t row_bytes, int width, int height)
{
    for (int v = 0; v < PREFETCH_ROWS_AHEAD && v < height; v++)
        prefetch_row(first_row + v * row_bytes, width);
}

/* While row v (at row) is read: the row PREFETCH_ROWS_AHEAD further down asked for, if any. */
static inline void prefetch_ahead(const uint8_t *row, ptrdiff_t row_bytes, int v, int width, int height)
{
    if (v + PREFETCH_ROWS_AHEAD < height)
        prefetch_row(row + PREFETCH_ROWS_AHEAD * row_bytes, width);
}

/* Reads one byte of every cache line of the windows' rows (those whose classes are
 * not given; up to TOUCH_BUDGET_BYTES of pixels, which stay in a core's cache), before
 * any window is classified. A new frame is not in the cache and a window's rows are
 * short stretches far apart: classified row by row, each row waits for memory in
 * turn, and prefetch instructions a few rows ahead did not hide that wait (a robot's
 * window took ~10 µs, ~7 µs with its pixels in the cache); these loads, independent
 * of each other, are in flight many at once. */
enum { TOUCH_BUDGET_BYTES = 256 * 1024 };

static void touch_rows(const uint8_t *image, ptrdiff_t row_bytes, const int32_t *windows, int n_windows,
                       const uint8_t *const *window_classes)
{
    enum { CACHE_LINE_BYTES = 64 };
    uint8_t sink = 0;
    ptrdiff_t budget = TOUCH_BUDGET_BYTES;
    for (int k = 0; k < n_windows; k++) {
        const int32_t *w = windows + 4 * k;
        if ((window_classes && window_classes[k]) || w[2] <= w[0])
            continue;
        budget -= 3 * (ptrdiff_t)(w[2] - w[0]) * (w[3] - w[1]);
        if (budget < 0)
            break;
        const ptrdiff_t first = 3 * (ptrdiff_t)w[0], last = 3 * (ptrdiff_t)w[2] - 1;
        for (int v = w[1]; v < w[3]; v++) {
            const uint8_t *row = image + v * row_bytes;
            for (ptrdiff_t at = first; at < last; at += CACHE_LINE_BYTES)
                sink ^= row[at];
            sink ^= row[last];
        }
    }
    volatile uint8_t read = sink;   /* so that the loads are made */
    (void)read;
}

static inline uint32_t cell_index(const uint8_t *bgr)
{
    const unsigned k = 8 - WC_CELL_SHIFT;
    return ((uint32_t)bgr[0] >> WC_CELL_SHIFT) | ((uint32_t)(bgr[1] >> WC_CELL_SHIFT) << k)
           | ((uint32_t)(bgr[2] >> WC_CELL_SHIFT) << (2 * k));
}

/* A pixel's colour index (colour_index.h) in one 4-byte load: its three bytes and the
 * next pixel's first, masked off; so never for the last pixel of an image. */
static inline uint32_t colour_index_of_word(const uint8_t *bgr)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    uint32_t word;
    memcpy(&word, bgr, sizeof word);
    return word & 0xFFFFFFu;
#else
    return colour_index(bgr);
#endif
}

/* cell_index from the colour index: the top 8 - WC_CELL_SHIFT bits of each byte, packed. */
static inline uint32_t cell_of_colour(uint32_t colour)
{
    const unsigned k = 8 - WC_CELL_SHIFT;
    const uint32_t top = (1u << k) - 1u;
    return ((colour >> WC_CELL_SHIFT) & top) | ((colour >> (2 * WC_CELL_SHIFT)) & (top << k))
           | ((colour >> (3 * WC_CELL_SHIFT)) & (top << (2 * k)));
}

/* Lowers *least_chroma and *least_value to colour (B, G, R)'s chroma and value where they are less. */
static void lower_to(const uint8_t bgr[3], int *least_chroma, int *least_value)
{
    int high = bgr[0], low = bgr[0];
    for (int c = 1; c < 3; c++) {
        if (bgr[c] > high) high = bgr[c];
        if (bgr[c] < low) low = bgr[c];
    }
    if (high - low < *least_chroma) *least_chroma = high - low;
    if (high < *least_value) *least_value = high;
}

/* Lowers *least_chroma and *least_value to those of the classed colours of the cube
 * of colours from corner (B, G, R) up by WC_CELL_LEVELS - 1 each, whose summary is
 * shared (nonzero). */
static void lower_to_cube(const uint8_t *table, const uint8_t corner[3], uint8_t shared, int *least_chroma,
                          int *least_value)
{
    if (shared == 0)
        return;
    if (shared != WC_MIXED) {
        /* Every colour of the cube has a class: its least chroma and value are the
         * cube's, at the corner nearest the grey axis and at its darkest corner. */
        int highest_floor = corner[0], lowest_ceiling = corner[0] + WC_CELL_LEVELS - 1;
        for (int c = 1; c < 3; c++) {
            if (corner[c] > highest_floor) highest_floor = corner[c];
            if (corner[c] + WC_CELL_LEVELS - 1 < lowest_ceiling) lowest_ceiling = corner[c] + WC_CELL_LEVELS - 1;
        }
        const int chroma = highest_floor > lowest_ceiling ? highest_floor - lowest_ceiling : 0;
        if (chroma < *least_chroma) *least_chroma = chroma;
        if (highest_floor < *least_value) *least_value = highest_floor;
        return;
    }
    for (uint32_t r = 0; r < WC_CELL_LEVELS; r++)
        for (uint32_t g = 0; g < WC_CELL_LEVELS; g++)
            for (uint32_t b = 0; b < WC_CELL_LEVELS; b++) {
                const uint8_t bgr[3] = {(uint8_t)(corner[0] + b), (uint8_t)(corner[1] + g), (uint8_t)(corner[2] + r)};
                if (table[colour_index(bgr)])
                    lower_to(bgr, least_chroma, least_value);
            }
}

/* A pixel's class bits through the summary, its colour read in one 4-byte load (so
 * never for the last pixel of an image). */
static inline uint8_t classes_of_word(const uint8_t *table, const uint8_t *summary, const uint8_t *bgr)
{
    const uint32_t colour = colour_index_of_word(bgr);
    const uint8_t shared = summary[cell_of_colour(colour)];
    return shared != WC_MIXED ? shared : table[colour];
}

void colour_summary(const uint8_t *table, uint8_t *summary)
{
    const uint32_t cubes = 256 / WC_CELL_LEVELS;
    int least_chroma = 255, least_value = 255;
    for (uint32_t r0 = 0; r0 < cubes; r0++)
        for (uint32_t g0 = 0; g0 < cubes; g0++)
            for (uint32_t b0 = 0; b0 < cubes; b0++) {
                const uint8_t corner[3] = {(uint8_t)(b0 * WC_CELL_LEVELS), (uint8_t)(g0 * WC_CELL_LEVELS),
                                           (uint8_t)(r0 * WC_CELL_LEVELS)};
                const uint8_t first = table[colour_index(corner)];
                uint8_t shared = first;
                for (uint32_t r = 0; r < WC_CELL_LEVELS && shared != WC_MIXED; r++)
                    for (uint32_t g = 0; g < WC_CELL_LEVELS && shared != WC_MIXED; g++) {
                        const uint8_t *run = table + colour_index(corner) + (r << 16) + (g << 8);
                        for (uint32_t b = 0; b < WC_CELL_LEVELS; b++)
                            if (run[b] != first) {
                                shared = WC_MIXED;
                                break;
                            }
                    }
                summary[cell_index(corner)] = shared;
                lower_to_cube(table, corner, shared, &least_chroma, &least_value);
            }
    summary[WC_SUMMARY_LEAST_CHROMA] = (uint8_t)least_chroma;
    summary[WC_SUMMARY_LEAST_VALUE] = (uint8_t)least_value;
}

/* A pixel's class bits through the summary (colour read byte by byte). */
static inline uint8_t classes_of(const uint8_t *table, const uint8_t *summary, const uint8_t *bgr)
{
    const uint8_t shared = summary[cell_index(bgr)];
    return shared != WC_MIXED ? shared : table[colour_index(bgr)];
}

#if defined(__SSE2__)
enum { FIVE_PIXELS = 0x1249 };   /* bytes 0, 3, 6, 9 and 12 of 16: five pixels' first channels */

/* A pixel whose chroma is at most below_chroma, or value at most below_value, is
 * greyer or darker than every class's colours (WC_SUMMARY_LEAST_CHROMA and _VALUE):
 * classless. A least of 0 excludes nothing, and then that test is not made. */
typedef struct {
    int chroma_counts, value_counts;
    __m128i below_chroma, below_value;
} classless_test_t;

static inline classless_test_t classless_test(const uint8_t *summary)
{
    const int least_chroma = summary[WC_SUMMARY_LEAST_CHROMA], least_value = summary[WC_SUMMARY_LEAST_VALUE];
    classless_test_t t;
    t.chroma_counts = least_chroma > 0;
    t.value_counts = least_value > 0;
    t.below_chroma = _mm_set1_epi8((char)(t.chroma_counts ? least_chroma - 1 : 0));
    t.below_value = _mm_set1_epi8((char)(t.value_counts ? least_value - 1 : 0));
    return t;
}

/* Pixels whose three channels start at the same byte lane of x, x1 and x2: a bit per
 * lane, set where that lane's pixel is classless, and each pixel's value (its brightest
 * channel) in that lane. */
static inline int classless_lanes(const classless_test_t *t, __m128i x, __m128i x1, __m128i x2, __m128i *value)
{
    const __m128i zero = _mm_setzero_si128();
    *value = _mm_max_epu8(_mm_max_epu8(x, x1), x2);
    const __m128i chroma = _mm_subs_epu8(*value, _mm_min_epu8(_mm_min_epu8(x, x1), x2));
    const int greyer = t->chroma_counts
                       ? _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_subs_epu8(chroma, t->below_chroma), zero)) : 0;
    const int darker = t->value_counts
                       ? _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_subs_epu8(*value, t->below_value), zero)) : 0;
    return greyer | darker;
}

/* classless_lanes of the five pixels at p (16 bytes read; FIVE_PIXELS: all five). */
static inline int classless_five(const classless_test_t *t, const uint8_t *p, __m128i *value)
{
    const __m128i x = _mm_loadu_si128((const __m128i *)p);
    return classless_lanes(t, x, _mm_srli_si128(x, 1), _mm_srli_si128(x, 2), value);
}
#endif

void summary_lookup(const uint8_t *table, const uint8_t *summary, const uint8_t *src, ptrdiff_t src_row_bytes,
                    ptrdiff_t src_pixel_bytes, int width, int height, uint8_t *dst, ptrdiff_t dst_row_bytes)
{
#if defined(__SSE2__)
    /* Four pixels at a time (each read in one 4-byte load, so never a row's last) are
     * classless at once when each is greyer or darker than every class's colours
     * (WC_SUMMARY_LEAST_CHROMA and _VALUE): most of a frame is floor. */
    enum { FOUR_PIXELS = 0x1111 };   /* bytes 0, 4, 8 and 12: the four pixels' brightest and dullest channels */
    const classless_test_t test = classless_test(summary);
    const int four_at_once = (test.chroma_counts || test.value_counts) && src_pixel_bytes >= 3;
#endif
    for (int v = 0; v < height; v++) {
        const uint8_t *p = src + v * src_row_bytes;
        uint8_t *q = dst + v * dst_row_bytes;
        int u = 0;
#if defined(__SSE2__)
        for (; four_at_once && u + 4 < width; u += 4, p += 4 * src_pixel_bytes) {
            uint32_t w[4];
            for (int i = 0; i < 4; i++)
                memcpy(&w[i], p + i * src_pixel_bytes, sizeof w[i]);
            const __m128i x = _mm_setr_epi32((int)w[0], (int)w[1], (int)w[2], (int)w[3]);
            __m128i value;
            const int classless = classless_lanes(&test, x, _mm_srli_epi32(x, 8), _mm_srli_epi32(x, 16), &value);
            if ((classless & FOUR_PIXELS) == FOUR_PIXELS) {
                q[u] = q[u + 1] = q[u + 2] = q[u + 3] = 0;
                continue;
            }
            for (int i = 0; i < 4; i++)
                q[u + i] = (classless >> (4 * i)) & 1 ? 0 : classes_of(table, summary, p + i * src_pixel_bytes);
        }
#endif
        for (; u < width; u++, p += src_pixel_bytes)
            q[u] = classes_of(table, summary, p);
    }
}

/* classify_row_noting's notes: a stretch of columns from..to whose pixels' classes,
 * together, are bits. */
static inline void note_stretch(uint8_t bits, int from, int to, int *first, int *last, uint8_t *present)
{
    if (bits) {
        if (*first < 0)
            *first = from;
        *last = to;
        *present |= bits;
    }
}

/* One row (or stretch of a row) of width adjacent pixels' class bits, as
 * summary_lookup gives them. Five pixels at a time while a sixth follows (16 bytes
 * are read) are classless at once when each is greyer or darker than every class's
 * colours (WC_SUMMARY_LEAST_CHROMA and _VALUE); the others are read in one 4-byte
 * load each, but the last, whose fourth byte may lie past the image. Returns the
 * classes present, and in *lo and *hi the first and one-past-last column holding
 * any (0 and width where none does): what row_extent finds in the bits, noted as
 * they are made (only the groups and pixels looked up can hold a class; the ends
 * are then found inside the first and last such group). With note 0 (a constant:
 * classify_row), nothing is noted and 0 is returned. */
static inline uint8_t classify_row_noting(const uint8_t *table, const uint8_t *summary, const uint8_t *p, int width,
                                          uint8_t *q, const int note, int *lo, int *hi)
{
    int u = 0, first = -1, last = -1;   /* the first and last column of the looked-up stretches holding a class */
    uint8_t present = 0;
#if defined(__SSE2__)
    const classless_test_t test = classless_test(summary);
    for (; (test.chroma_counts || test.value_counts) && u + 5 < width; u += 5, p += 15) {
        __m128i value;
        const int classless = classless_five(&test, p, &value);
        if ((classless & FIVE_PIXELS) == FIVE_PIXELS) {
            memset(q + u, 0, 5);
            continue;
        }
        uint8_t group = 0;
        for (int i = 0; i < 5; i++) {
            const uint8_t bits = (classless >> (3 * i)) & 1 ? 0 : classes_of_word(table, summary, p + 3 * i);
            q[u + i] = bits;
            group |= bits;
        }
        if (note)
            note_stretch(group, u, u + 4, &first, &last, &present);
    }
#endif
    for (; u < width - 1; u++, p += 3) {
        q[u] = classes_of_word(table, summary, p);
        if (note)
            note_stretch(q[u], u, u, &first, &last, &present);
    }
    if (u < width) {
        const uint8_t shared = summary[cell_index(p)];
        q[u] = shared != WC_MIXED ? shared : table[colour_index(p)];
        if (note)
            note_stretch(q[u], u, u, &first, &last, &present);
    }
    if (!note)
        return 0;
    if (first < 0) {
        *lo = 0;
        *hi = width;
        return 0;
    }
    while (!q[first])
        first++;
    while (!q[last])
        last--;
    *lo = first;
    *hi = last + 1;
    return present;
}

/* classify_row_noting's bits alone. */
static inline void classify_row(const uint8_t *table, const uint8_t *summary, const uint8_t *p, int width, uint8_t *q)
{
    (void)classify_row_noting(table, summary, p, width, q, 0, NULL, NULL);
}

/* Notes row v's classes (bits: that row's class bits) and the columns they span in
 * the scratch; returns the classes. */
static uint8_t row_extent(scratch_t *s, int v, const uint8_t *bits, int width)
{
    int lo = skip_pixels(bits, 0, width, 0xFF, 0), hi = width;
    uint8_t row = 0;
    if (lo < width) {
        /* Eight bytes a step while they are all zero (the floor after the row's last class), then one. */
        for (uint64_t eight; hi - 8 > lo; hi -= 8) {
            memcpy(&eight, bits + hi - 8, 8);
            if (eight)
                break;
        }
        while (!bits[hi - 1])
            hi--;
        uint64_t any = 0;   /* the classes of the stretch, eight bytes at a time */
        int u = lo;
        for (uint64_t eight; u + 8 <= hi; u += 8) {
            memcpy(&eight, bits + u, 8);
            any |= eight;
        }
        any |= any >> 32;
        any |= any >> 16;
        any |= any >> 8;
        row = (uint8_t)any;
        for (; u < hi; u++)
            row |= bits[u];
    } else {
        lo = 0;
    }
    s->row_classes[v] = row;
    s->row_lo[v] = lo;
    s->row_hi[v] = hi;
    return row;
}

/* An earlier window as the window at (u0, v0) sees it: window row v is its row
 * v - dv while dv <= v < v_end, window column u its column u + shift for u in
 * [lo, hi); its pixels and class bits, row after row, rows of width pixels. */
typedef struct earlier_view {
    const uint8_t *pixels, *bits;
    int dv, v_end, lo, hi, shift, width;
} earlier_view_t;

static earlier_view_t earlier_view(const int32_t *place, const uint8_t *pixels, const uint8_t *bits, int32_t u0,
                                   int32_t v0, int width, int height)
{
    const int32_t eu0 = place[0], ev0 = place[1], eu1 = place[2], ev1 = place[3];
    earlier_view_t e = {pixels, bits, ev0 - v0, ev1 - v0, eu0 > u0 ? eu0 - u0 : 0, eu1 < u0 + width ? eu1 - u0 : width,
                        u0 - eu0, eu1 - eu0};
    if (e.dv < 0) e.dv = 0;
    if (e.v_end > height) e.v_end = height;
    if (e.lo >= e.hi) e.v_end = e.dv;   /* no column in common: holds no row */
    return e;
}

/* Where window row v lies in an earlier window: its row's pixels and class bits from
 * its own first column, and the window's columns [lo, hi) it holds, window column u
 * being its column u + shift. */
typedef struct earlier_row {
    const uint8_t *pixels, *bits;
    int lo, hi, shift;
} earlier_row_t;

static inline earlier_row_t row_of(const earlier_view_t *e, int v, int32_t v0_minus_ev0)
{
    const ptrdiff_t first = (ptrdiff_t)(v + v0_minus_ev0) * e->width;
    earlier_row_t row = {e->pixels + 3 * first, e->bits + first, e->lo, e->hi, e->shift};
    return row;
}

/* Whether window columns [u, u + n) of row p are byte for byte those of the earlier row. */
static inline int same_stretch(const uint8_t *p, const earlier_row_t *row, int u, int n)
{
    return !memcmp(p + 3 * (ptrdiff_t)u, row->pixels + 3 * (ptrdiff_t)(u + row->shift), 3 * (size_t)n);
}

/* A row of width pixels p that is not the same as a row seen before: its class bits
 * into q, those of each stretch of RECALL_TILE_PIXELS that the earlier row holds
 * (NULL: none) and that is byte for byte the same there taken from it, the others
 * looked up (a robot covers a few of a large window's columns; a window grown
 * sideways shares only some of them with one seen before). */
enum { RECALL_TILE_PIXELS = 32, RECALL_MAX_EARLIER = 64 };

static void recall_tiles(const uint8_t *table, const uint8_t *summary, const uint8_t *p, const earlier_row_t *row,
                         int width, uint8_t *q)
{
    for (int u = 0; u < width; u += RECALL_TILE_PIXELS) {
        const int tile = width - u < RECALL_TILE_PIXELS ? width - u : RECALL_TILE_PIXELS;
        if (row && u >= row->lo && u + tile <= row->hi && same_stretch(p, row, u, tile))
            memcpy(q + u, row->bits + u + row->shift, (size_t)tile);
        else
            classify_row(table, summary, p + 3 * (ptrdiff_t)u, tile, q + u);
    }
}

/* Whether the row's first whole tile the earlier row holds is the same there: the
 * earlier window then has this frame's noise, and the rest of the row is worth
 * comparing tile by tile. */
static int first_tile_same(const uint8_t *p, const earlier_row_t *row)
{
    const int u = (row->lo + RECALL_TILE_PIXELS - 1) / RECALL_TILE_PIXELS * RECALL_TILE_PIXELS;
    const int tile = row->hi - u < RECALL_TILE_PIXELS ? row->hi - u : RECALL_TILE_PIXELS;
    return tile > 0 && same_stretch(p, row, u, tile);
}

int recall_classes(const uint8_t *table, const uint8_t *summary, const uint8_t *pixels, ptrdiff_t row_bytes,
                   int32_t u0, int32_t v0, int width, int height, int n_earlier, const int32_t *earlier_places,
                   const uint8_t *const *earlier_pixels, const uint8_t *const *earlier_classes,
                   uint8_t *classes, int32_t *source)
{
    earlier_view_t views[RECALL_MAX_EARLIER];
    int32_t row_offset[RECALL_MAX_EARLIER];   /* v0 - the earlier window's v0 */
    if (n_earlier > RECALL_MAX_EARLIER)
        n_earlier = RECALL_MAX_EARLIER;
    for (int e = 0; e < n_earlier; e++) {
        views[e] = earlier_view(earlier_places + 4 * e, earlier_pixels[e], earlier_classes[e], u0, v0, width, height);
        row_offset[e] = v0 - earlier_places[4 * e + 1];
    }
    int recalled = 0, last = 0;   /* the earlier window the last row came from: the likeliest for the next */
    prefetch_first_rows(pixels, row_bytes, width, height);
    for (int v = 0; v < height; v++) {
        const uint8_t *p = pixels + v * row_bytes;
        prefetch_ahead(p, row_bytes, v, width, height);
        uint8_t *q = classes + (ptrdiff_t)v * width;
        int from = -1, tiles_from = -1;
        earlier_row_t row, tiles_row;
        for (int tried = 0; tried < n_earlier && from < 0; tried++) {
            const int e = last + tried < n_earlier ? last + tried : last + tried - n_earlier;
            const earlier_view_t *view = views + e;
            if (v < view->dv || v >= view->v_end)
                continue;
            row = row_of(view, v, row_offset[e]);
            if (row.lo == 0 && row.hi == width && same_stretch(p, &row, 0, width))
                from = e;
            else if (tiles_from < 0 && first_tile_same(p, &row))
                tiles_from = e, tiles_row = row;
        }
        source[v] = from;
        if (from >= 0) {
            memcpy(q, row.bits + row.shift, (size_t)width);
            last = from;
            recalled++;
            continue;
        }
        /* No earlier tile like the first: the one the last row came from, as any other. */
        if (tiles_from < 0 && n_earlier && v >= views[last].dv && v < views[last].v_end) {
            tiles_row = row_of(views + last, v, row_offset[last]);
            tiles_from = last;
        }
        recall_tiles(table, summary, p, tiles_from >= 0 ? &tiles_row : NULL, width, q);
    }
    return recalled;
}

void refresh_rows(uint8_t *kept, const uint8_t *pixels, ptrdiff_t row_bytes, int width, int height,
                  const int32_t *source, int32_t from)
{
    const size_t pixel_row_bytes = 3 * (size_t)width;
    for (int v = 0; v < height; v++)
        if (source[v] != from)
            memcpy(kept + v * pixel_row_bytes, pixels + v * row_bytes, pixel_row_bytes);
}

/* One pixel into a window's levels: classless, its value raises *classless_top; of
 * class_bit, its value is counted in histogram and *count (sign +1) or taken out of
 * them (sign -1). */
static inline void tally_pixel(const uint8_t *table, const uint8_t *summary, const uint8_t *pixel, int last,
                               uint8_t class_bit, int *classless_top, int32_t *histogram, int32_t *count, int sign)
{
    int value = pixel[0] > pixel[1] ? pixel[0] : pixel[1];
    if (pixel[2] > value)
        value = pixel[2];
    uint8_t classes;
    if (last) {   /* its fourth byte may lie past the image */
        const uint8_t shared = summary[cell_index(pixel)];
        classes = shared != WC_MIXED ? shared : table[colour_index(pixel)];
    } else {
        classes = classes_of_word(table, summary, pixel);
    }
    if (classes == 0) {
        if (value > *classless_top)
            *classless_top = value;
    } else if (classes & class_bit) {
        histogram[value] += sign;
        *count += sign;
    }
}

/* One row of width pixels p into a window's levels: its pixels of class_bit counted
 * in histogram and *count (sign +1), or taken out of them (sign -1); returns the value
 * of its brightest classless pixel, -1 if none. */
static int row_levels(const uint8_t *table, const uint8_t *summary, const uint8_t *p, int width, uint8_t class_bit,
                      int32_t *histogram, int32_t *count, int sign)
{
    int top = -1, u = 0;
#if defined(__SSE2__)
    /* As classify_row: five pixels at a time while a sixth follows are classless at
     * once when each is greyer or darker than every class's colours; their values
     * (bytes 0, 3, 6, 9 and 12 of the brightest-channel vector) raise top_five. */
    const classless_test_t test = classless_test(summary);
    const __m128i five_values = _mm_setr_epi8(-1, 0, 0, -1, 0, 0, -1, 0, 0, -1, 0, 0, -1, 0, 0, 0);
    __m128i top_five = _mm_setzero_si128();
    int any_five = 0;   /* whether five classless pixels were taken at once */
    for (; (test.chroma_counts || test.value_counts) && u + 5 < width; u += 5, p += 15) {
        __m128i value;
        const int classless = classless_five(&test, p, &value);
        if ((classless & FIVE_PIXELS) == FIVE_PIXELS) {
            top_five = _mm_max_epu8(top_five, _mm_and_si128(value, five_values));
            any_five = 1;
            continue;
        }
        for (int i = 0; i < 5; i++) {
            const uint8_t *pixel = p + 3 * i;
            if ((classless >> (3 * i)) & 1) {
                const int level = pixel[0] > pixel[1] ? (pixel[0] > pixel[2] ? pixel[0] : pixel[2])
                                                      : (pixel[1] > pixel[2] ? pixel[1] : pixel[2]);
                if (level > top)
                    top = level;
            } else {
                tally_pixel(table, summary, pixel, 0, class_bit, &top, histogram, count, sign);
            }
        }
    }
    if (any_five) {
        uint8_t lanes[16];
        _mm_storeu_si128((__m128i *)lanes, top_five);
        for (int i = 0; i < 16; i++)
            if (lanes[i] > top)
                top = lanes[i];
    }
#endif
    for (; u < width; u++, p += 3)
        tally_pixel(table, summary, p, u == width - 1, class_bit, &top, histogram, count, sign);
    return top;
}

/* The values at positions (count - 1) / 2 and count / 2 of the pixels a histogram
 * counts, into middle (-1, -1 for none). */
static void middle_levels(const int32_t *histogram, int32_t count, int32_t *middle)
{
    middle[0] = middle[1] = -1;
    const int32_t wanted[2] = {(count - 1) / 2, count / 2};
    int32_t through = 0;   /* pixels of the class with a value up to the current one */
    for (int value = 0, k = 0; count > 0 && value < WC_LEVELS && k < 2; value++) {
        through += histogram[value];
        while (k < 2 && wanted[k] < through)
            middle[k++] = value;
    }
}

/* The window's levels row by row (levels->row_tops: room for height values, or NULL:
 * not wanted); returns its brightest classless pixel's value, -1 if none. */
static int window_levels(const uint8_t *table, const uint8_t *summary, const uint8_t *bgr, ptrdiff_t row_bytes,
                         int width, int height, uint8_t class_bit, wc_levels_t *levels)
{
    int top = -1;
    memset(levels->histogram, 0, sizeof levels->histogram);
    levels->count = 0;
    prefetch_first_rows(bgr, row_bytes, width, height);
    for (int v = 0; v < height; v++) {
        const uint8_t *p = bgr + v * row_bytes;
        prefetch_ahead(p, row_bytes, v, width, height);
        const int row_top = row_levels(table, summary, p, width, class_bit, levels->histogram, &levels->count, 1);
        if (levels->row_tops)
            levels->row_tops[v] = (int16_t)row_top;
        if (row_top > top)
            top = row_top;
    }
    return top;
}

/* The levels of a window that shares rows with a kept one (its pixels, rows of
 * 3 * width bytes one after the other, and their levels): the kept levels with the
 * rows that differ taken out and the window's own rows put in. */
static int window_levels_from(const uint8_t *table, const uint8_t *summary, const uint8_t *bgr, ptrdiff_t row_bytes,
                              int width, int height, uint8_t class_bit, const uint8_t *kept,
                              const wc_levels_t *kept_levels, wc_levels_t *levels)
{
    const size_t pixel_row_bytes = 3 * (size_t)width;
    int top = -1;
    memcpy(levels->histogram, kept_levels->histogram, sizeof levels->histogram);
    levels->count = kept_levels->count;
    for (int v = 0; v < height; v++) {
        const uint8_t *p = bgr + v * row_bytes, *k = kept + v * pixel_row_bytes;
        int row_top = kept_levels->row_tops[v];
        if (memcmp(p, k, pixel_row_bytes)) {
            row_levels(table, summary, k, width, class_bit, levels->histogram, &levels->count, -1);
            row_top = row_levels(table, summary, p, width, class_bit, levels->histogram, &levels->count, 1);
        }
        levels->row_tops[v] = (int16_t)row_top;
        if (row_top > top)
            top = row_top;
    }
    return top;
}

int level_stats(const uint8_t *table, const uint8_t *summary, const uint8_t *bgr, ptrdiff_t row_bytes,
                int width, int height, uint8_t class_bit, int32_t *middle)
{
    wc_levels_t levels;
    levels.row_tops = NULL;
    const int top = window_levels(table, summary, bgr, row_bytes, width, height, class_bit, &levels);
    middle_levels(levels.histogram, levels.count, middle);
    return top;
}

int same_pixels(const uint8_t *pixels, ptrdiff_t row_bytes, const uint8_t *kept, int width, int height)
{
    const size_t pixel_row_bytes = 3 * (size_t)width;
    for (int v = 0; v < height; v++)
        if (memcmp(pixels + v * row_bytes, kept + v * pixel_row_bytes, pixel_row_bytes))
            return 0;
    return 1;
}

/* Whether window (u0, v0) .. (u1, v1) of the image is kept: a kept window of the same
 * place whose pixels are, row by row, the same; its `used` becomes tick. */
/* Among the kept windows at the place (u0, v0, u1, v1), the one whose pixels are the
 * window's (its index, marked used at tick), else -1; *like: one that shares its
 * first, middle or last row with the window (the same noise, something moved inside),
 * else -1. */
static int kept_window(const uint8_t *image, ptrdiff_t row_bytes, int32_t u0, int32_t v0, int32_t u1, int32_t v1,
                       int n_kept, const int32_t *kept_rects, const uint8_t *const *kept_pixels, int64_t *kept_used,
                       int64_t tick, int *like)
{
    const int width = u1 - u0, height = v1 - v0;
    const size_t pixel_row_bytes = 3 * (size_t)width;
    const uint8_t *window = image + v0 * row_bytes + 3 * (ptrdiff_t)u0;
    *like = -1;
    for (int e = 0; e < n_kept; e++) {
        const int32_t *r = kept_rects + 4 * e;
        if (r[0] != u0 || r[1] != v0 || r[2] != u1 || r[3] != v1)
            continue;
        const uint8_t *kept = kept_pixels[e];
        int v = 0;
        while (v < height && !memcmp(window + v * row_bytes, kept + v * pixel_row_bytes, pixel_row_bytes))
            v++;
        if (v == height) {
            kept_used[e] = tick;
            return e;
        }
        if (*like < 0 && (v > 0 || !memcmp(window + (height / 2) * row_bytes, kept + (height / 2) * pixel_row_bytes,
                                            pixel_row_bytes)
                          || !memcmp(window + (height - 1) * row_bytes, kept + (height - 1) * pixel_row_bytes,
                                     pixel_row_bytes)))
            *like = e;
    }
    return -1;
}

int bridge_pairs(const uint8_t *table, const uint8_t *summary, const uint8_t *image, int image_width,
                 int image_height, ptrdiff_t row_bytes, const int32_t *rects, const uint8_t *outlined, int n,
                 int32_t gap_px, int32_t pad_px, int32_t core_above, int32_t most_level, uint8_t class_bit,
                 int n_kept, const int32_t *kept_rects, const uint8_t *const *kept_pixels,
                 const wc_levels_t *kept_levels, int64_t *kept_used, int64_t tick, int32_t *pairs, int32_t *fresh,
                 wc_levels_t *fresh_levels, int32_t *fresh_like, int32_t *n_fresh, int32_t *n_found_again)
{
    int kept = 0;
    *n_fresh = *n_found_again = 0;
    for (int i = 0; i < n; i++) {
        const int32_t *a = rects + 4 * i;
        for (int j = i + 1; j < n; j++) {
            const int32_t *b = rects + 4 * j;
            int32_t near = a[0] - b[2];
            if (b[0] - a[2] > near) near = b[0] - a[2];
            if (a[1] - b[3] > near) near = a[1] - b[3];
            if (b[1] - a[3] > near) near = b[1] - a[3];
            if (near > gap_px || !outlined[i] || !outlined[j])
                continue;
            /* The window: both pieces, pad_px around, inside the image. */
            int32_t u0 = (a[0] < b[0] ? a[0] : b[0]) - pad_px, v0 = (a[1] < b[1] ? a[1] : b[1]) - pad_px;
            int32_t u1 = (a[2] > b[2] ? a[2] : b[2]) + pad_px, v1 = (a[3] > b[3] ? a[3] : b[3]) + pad_px;
            if (u0 < 0) u0 = 0;
            if (v0 < 0) v0 = 0;
            if (u1 > image_width) u1 = image_width;
            if (v1 > image_height) v1 = image_height;
            if (u1 <= u0 || v1 <= v0)
                continue;
            int like;
            if (kept_window(image, row_bytes, u0, v0, u1, v1, n_kept, kept_rects, kept_pixels, kept_used, tick,
                            &like) >= 0) {
                (*n_found_again)++;
                continue;
            }
            const uint8_t *window = image + v0 * row_bytes + 3 * (ptrdiff_t)u0;
            wc_levels_t *levels = fresh_levels + *n_fresh;   /* kept by the caller if the answer is "no" */
            const int top = like >= 0 ? window_levels_from(table, summary, window, row_bytes, u1 - u0, v1 - v0,
                                                           class_bit, kept_pixels[like], kept_levels + like, levels)
                                      : window_levels(table, summary, window, row_bytes, u1 - u0, v1 - v0,
                                                      class_bit, levels);
            int32_t middle[2];
            middle_levels(levels->histogram, levels->count, middle);
            /* No: no classless pixel, or none as bright as min(the class's median + core_above, most_level). */
            if (top < 0 || (middle[0] >= 0 && 2 * top < middle[0] + middle[1] + 2 * core_above && top < most_level)) {
                fresh_like[*n_fresh] = like;
                int32_t *out = fresh + 4 * (*n_fresh)++;
                out[0] = u0; out[1] = v0; out[2] = u1; out[3] = v1;
                continue;
            }
            pairs[2 * kept] = i;
            pairs[2 * kept + 1] = j;
            kept++;
        }
    }
    return kept;
}

int window_components(const uint8_t *table, const uint8_t *summary, const uint8_t *image,
                      int image_width, int image_height,
                      ptrdiff_t image_row_bytes, const int32_t *windows, int n_windows,
                      const int32_t *floor_by_class, int mask_class, int32_t mask_min_area,
                      uint8_t *masks, ptrdiff_t mask_room, ptrdiff_t *mask_bytes,
                      wc_component_t *components, int max_components, int32_t *sides,
                      const uint8_t *const *window_classes)
{
    ptrdiff_t largest = 0, tallest = 0;
    for (int k = 0; k < n_windows; k++) {
        const int32_t *w = windows + 4 * k;
        if (w[0] < 0 || w[1] < 0 || w[2] > image_width || w[3] > image_height || w[2] < w[0] || w[3] < w[1])
            return -(k + 1);
        const ptrdiff_t area = (ptrdiff_t)(w[2] - w[0]) * (w[3] - w[1]);
        if (area > largest)
            largest = area;
        if (w[3] - w[1] > tallest)
            tallest = w[3] - w[1];
    }
    scratch_t s = {0};
    if (!reserve(&s, largest, tallest)) {
        release(&s);
        return -1000000;
    }

    touch_rows(image, image_row_bytes, windows, n_windows, window_classes);
    int found = 0;
    ptrdiff_t mask_used = 0;   /* bytes of masks so far, those that fit masks and those that do not */
    for (int k = 0; k < n_windows; k++) {
        const int32_t wu0 = windows[4 * k], wv0 = windows[4 * k + 1];
        const int width = windows[4 * k + 2] - wu0, height = windows[4 * k + 3] - wv0;
        /* The window's sides a component may run off: those that are not the image's. */
        const int32_t open_sides = (wu0 > 0 ? WC_LEFT : 0) | (wv0 > 0 ? WC_TOP : 0)
                                   | (wu0 + width < image_width ? WC_RIGHT : 0)
                                   | (wv0 + height < image_height ? WC_BOTTOM : 0);
        int32_t reached = 0;
        uint8_t present = 0;
        const uint8_t *const window_pixels = image + wv0 * image_row_bytes + 3 * (ptrdiff_t)wu0;
        const uint8_t *const given = window_classes ? window_classes[k] : NULL;
        const uint8_t *const bits = given ? given : s.bits;
        if (given) {
            for (int v = 0; v < height; v++)
                present |= row_extent(&s, v, given + (ptrdiff_t)v * width, width);
        } else {
            for (int v = 0; v < height; v++) {
                const uint8_t *p = window_pixels + v * image_row_bytes;
                const uint8_t row = classify_row_noting(table, summary, p, width, s.bits + (ptrdiff_t)v * width, 1,
                                                        &s.row_lo[v], &s.row_hi[v]);
                s.row_classes[v] = row;
                present |= row;
            }
        }
        for (int c = 0; c < WC_MAX_CLASSES; c++) {
            const uint8_t bit = (uint8_t)(1u << c);
            if (!(present & bit))
                continue;
            const int32_t next = label_runs(&s, bits, width, height, bit);
            /* Final labels in the raster order of each set's first run (so of its
             * first pixel), and the moments, run by run. */
            memset(s.final, 0, sizeof(int32_t) * (size_t)next);
            int32_t count = 0;
            for (int v = 0; v < height; v++) {
                for (int32_t r = s.row_first[v]; r < s.row_first[v + 1]; r++) {
                    const int32_t root = root_of(s.parent, s.run_label[r]);
                    if (!s.final[root]) {
                        s.final[root] = ++count;
                        s.sums[count] = (accumulator_t){0, 0, 0, s.run_start[r], v, s.run_end[r] - 1, v};
                    }
                    const int32_t f = s.final[root];
                    const int64_t a = s.run_start[r], b = s.run_end[r], length = b - a;
                    accumulator_t *sum = &s.sums[f];
                    sum->area += length;
                    sum->sum_u += (a + b - 1) * length / 2;   /* a + (a+1) + ... + (b-1) */
                    sum->sum_v += (int64_t)v * length;
                    if (a < sum->u0) sum->u0 = (int32_t)a;
                    if (b - 1 > sum->u1) sum->u1 = (int32_t)(b - 1);
                    sum->v1 = v;                                /* rows come in order */
                }
            }
            /* The mask class's large components: each a mask of its bounding box, its runs set. */
            int any_mask = 0;
            if (c == mask_class)
                for (int32_t f = 1; f <= count; f++) {
                    const accumulator_t *sum = &s.sums[f];
                    s.mask_at[f] = -1;
                    if (sum->area < mask_min_area || sum->area < floor_by_class[c])
                        continue;
                    const ptrdiff_t bytes = (ptrdiff_t)(sum->u1 - sum->u0 + 1) * (sum->v1 - sum->v0 + 1);
                    if (mask_used + bytes <= mask_room) {
                        s.mask_at[f] = (int32_t)mask_used;
                        memset(masks + mask_used, 0, (size_t)bytes);
                        any_mask = 1;
                    }
                    mask_used += bytes;
                }
            if (any_mask)
                for (int v = 0; v < height; v++)
                    for (int32_t r = s.row_first[v]; r < s.row_first[v + 1]; r++) {
                        const int32_t f = s.final[root_of(s.parent, s.run_label[r])];
                        if (s.mask_at[f] < 0)
                            continue;
                        const accumulator_t *sum = &s.sums[f];
                        const ptrdiff_t row = (ptrdiff_t)(v - sum->v0) * (sum->u1 - sum->u0 + 1);
                        memset(masks + s.mask_at[f] + row + (s.run_start[r] - sum->u0), 0xFF,
                               (size_t)(s.run_end[r] - s.run_start[r]));
                    }
            for (int32_t f = 1; f <= count; f++) {
                const accumulator_t *sum = &s.sums[f];
                if (sum->area < floor_by_class[c])
                    continue;
                reached |= (sum->u0 == 0 ? WC_LEFT : 0) | (sum->v0 == 0 ? WC_TOP : 0)
                           | (sum->u1 == width - 1 ? WC_RIGHT : 0) | (sum->v1 == height - 1 ? WC_BOTTOM : 0);
                if (found < max_components) {
                    wc_component_t *out = &components[found];
                    out->window = k;
                    out->colour_class = c;
                    out->area = (int32_t)sum->area;
                    out->u0 = wu0 + sum->u0;
                    out->v0 = wv0 + sum->v0;
                    out->u1 = wu0 + sum->u1 + 1;
                    out->v1 = wv0 + sum->v1 + 1;
                    out->label = f;
                    out->mask = c == mask_class ? s.mask_at[f] : -1;
                    out->u = wu0 + (double)sum->sum_u / (double)sum->area;
                    out->v = wv0 + (double)sum->sum_v / (double)sum->area;
                }
                found++;
            }
        }
        if (sides)
            sides[k] = reached & open_sides;
    }
    release(&s);
    if (mask_bytes)
        *mask_bytes = mask_used;
    return found;
}

/* Stable insertion sort of rectangle indices by their u0 (few rectangles: a frame's). */
static void order_by_u0(const int32_t *rects, int32_t *order, int n)
{
    for (int i = 0; i < n; i++) {
        int j = i;
        while (j > 0 && rects[4 * order[j - 1]] > rects[4 * i]) {
            order[j] = order[j - 1];
            j--;
        }
        order[j] = i;
    }
}

int merge_windows(int32_t *rects, int n)
{
    if (n < 2)
        return n;
    int32_t *order = malloc(sizeof(int32_t) * (size_t)n), *parent = malloc(sizeof(int32_t) * (size_t)n);
    int32_t *group = malloc(sizeof(int32_t) * (size_t)n), *merged = malloc(sizeof(int32_t) * 4 * (size_t)n);
    if (!order || !parent || !group || !merged) {
        free(order); free(parent); free(group); free(merged);
        return -1;
    }
    for (int joined = 1; joined;) {
        joined = 0;
        for (int k = 0; k < n; k++)
            parent[k] = k;
        order_by_u0(rects, order, n);
        for (int i = 0; i < n; i++) {
            const int32_t *a = rects + 4 * order[i];
            for (int j = i + 1; j < n; j++) {
                const int32_t *b = rects + 4 * order[j];
                if (b[0] >= a[2])
                    break;   /* sorted by u0: no later rectangle reaches back over a */
                if (b[1] < a[3] && a[1] < b[3]) {
                    join(parent, order[i], order[j]);
                    joined = 1;
                }
            }
        }
        if (!joined)
            break;
        /* One rectangle per set, in the order of each set's first member. */
        int groups = 0;
        for (int k = 0; k < n; k++)
            group[k] = -1;
        for (int k = 0; k < n; k++) {
            const int32_t root = root_of(parent, k);
            const int32_t *r = rects + 4 * k;
            if (group[root] < 0) {
                group[root] = groups++;
                memcpy(merged + 4 * group[root], r, 4 * sizeof(int32_t));
                continue;
            }
            int32_t *m = merged + 4 * group[root];
            if (r[0] < m[0]) m[0] = r[0];
            if (r[1] < m[1]) m[1] = r[1];
            if (r[2] > m[2]) m[2] = r[2];
            if (r[3] > m[3]) m[3] = r[3];
        }
        memcpy(rects, merged, sizeof(int32_t) * 4 * (size_t)groups);
        n = groups;
    }
    free(order); free(parent); free(group); free(merged);
    return n;
}

int clip_and_merge_windows(int32_t *rects, int n, int width, int height)
{
    int kept = 0;
    for (int k = 0; k < n; k++) {
        int32_t *r = rects + 4 * k, *out = rects + 4 * kept;
        const int32_t u0 = r[0] > 0 ? r[0] : 0, v0 = r[1] > 0 ? r[1] : 0;
        const int32_t u1 = r[2] < width ? r[2] : width, v1 = r[3] < height ? r[3] : height;
        if (u0 < u1 && v0 < v1) {
            out[0] = u0; out[1] = v0; out[2] = u1; out[3] = v1;
            kept++;
        }
    }
    return merge_windows(rects, kept);
}
