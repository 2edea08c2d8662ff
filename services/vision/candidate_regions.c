/* The candidate pass's regions on the sparse grid (candidate_regions.h).
 *
 * The grown grid is two passes of OR (along rows, then across them); its regions
 * are labelled run by run (as window_components.c labels a class: a run joins the
 * runs of the row above that overlap or touch it diagonally, in a union-find).
 *
 * Regions are 8-connected, so holes are 4-connected (the duality findContours keeps,
 * after Suzuki & Abe, 1985), and a hole is ringed by one region: a region can lie in
 * a hole only when its box lies strictly inside another region's box. Only then are
 * the background's runs labelled (4-connected), and such a region kept when it
 * touches the grid's border or a background set that does. */
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "candidate_regions.h"
#include "union_find.h"

typedef struct box {
    int32_t j0, i0, j1, i1;   /* inclusive grid cells */
} box_t;

/* Whether n bytes from p are all zero, eight at a time (most of the grid is floor). */
static int all_zero(const uint8_t *p, int n)
{
    int j = 0;
    for (; j + 8 <= n; j += 8) {
        uint64_t word;
        memcpy(&word, p + j, sizeof word);
        if (word)
            return 0;
    }
    for (; j < n; j++)
        if (p[j])
            return 0;
    return 1;
}

/* grown = bits dilated by a 3 x 3 square (nothing from outside the grid): nonzero
 * where any of the nine cells is. along: room for the grid grown along its rows
 * only. Rows with nothing near them are only zeroed. */
static void grow(const uint8_t *restrict bits, int cols, int rows, uint8_t *restrict grown, uint8_t *restrict along,
                 uint8_t *restrict row_any)
{
    for (int i = 0; i < rows; i++) {
        const uint8_t *restrict b = bits + (ptrdiff_t)i * cols;
        uint8_t *restrict a = along + (ptrdiff_t)i * cols;
        row_any[i] = !all_zero(b, cols);
        if (!row_any[i]) {
            memset(a, 0, (size_t)cols);
            continue;
        }
        a[0] = b[0] | (cols > 1 ? b[1] : 0);
        for (int j = 1; j + 1 < cols; j++)
            a[j] = b[j - 1] | b[j] | b[j + 1];
        if (cols > 1)
            a[cols - 1] = b[cols - 2] | b[cols - 1];
    }
    for (int i = 0; i < rows; i++) {
        uint8_t *restrict g = grown + (ptrdiff_t)i * cols;
        const int above = i > 0 && row_any[i - 1], here = row_any[i], below = i + 1 < rows && row_any[i + 1];
        if (!above && !here && !below) {
            memset(g, 0, (size_t)cols);
            continue;
        }
        const uint8_t *restrict a = along + (ptrdiff_t)i * cols;
        const uint8_t *restrict up = above ? a - cols : a, *restrict down = below ? a + cols : a;
        for (int j = 0; j < cols; j++)
            g[j] = up[j] | a[j] | down[j];
    }
}

/* The background's runs (the gaps between a row's runs of the grown grid, labelled
 * 4-connected: runs of adjacent rows join where their columns overlap), and per run
 * whether its set reaches the grid's border: the background outside every hole. */
typedef struct background {
    int32_t *start, *end, *parent, *row_first;
    uint8_t *outside;   /* per root */
} background_t;

static void label_background(background_t *bg, const int32_t *run_start, const int32_t *run_end,
                             const int32_t *row_first, int cols, int rows)
{
    int32_t n = 0;
    for (int i = 0; i < rows; i++) {
        bg->row_first[i] = n;
        int32_t u = 0;
        for (int32_t r = row_first[i]; r <= row_first[i + 1]; r++) {
            const int32_t next = r < row_first[i + 1] ? run_start[r] : cols;
            if (next > u) {
                bg->start[n] = u;
                bg->end[n] = next;
                bg->parent[n] = n;
                n++;
            }
            if (r < row_first[i + 1])
                u = run_end[r];
        }
    }
    bg->row_first[rows] = n;
    for (int i = 1; i < rows; i++) {
        int32_t a = bg->row_first[i - 1];
        for (int32_t b = bg->row_first[i]; b < bg->row_first[i + 1]; b++)
            for (int32_t c = a; c < bg->row_first[i] && bg->start[c] < bg->end[b]; c++) {
                if (bg->end[c] <= bg->start[b]) {
                    a = c + 1;   /* ends before this run: before every later one too */
                    continue;
                }
                join(bg->parent, b, c);
            }
    }
    for (int32_t k = 0; k < n; k++)
        bg->outside[k] = 0;
    for (int i = 0; i < rows; i++)
        for (int32_t k = bg->row_first[i]; k < bg->row_first[i + 1]; k++)
            if (i == 0 || i == rows - 1 || bg->start[k] == 0 || bg->end[k] == cols)
                bg->outside[root_of(bg->parent, k)] = 1;
}

/* Whether the run [start, end) of row i touches the grid's border or the background
 * outside every hole (its cells left and right, and those above and below it). */
static int run_meets_outside(background_t *bg, int cols, int rows, int i, int32_t start, int32_t end)
{
    if (i == 0 || i == rows - 1 || start == 0 || end == cols)
        return 1;
    for (int32_t k = bg->row_first[i]; k < bg->row_first[i + 1]; k++)
        if ((bg->end[k] == start || bg->start[k] == end) && bg->outside[root_of(bg->parent, k)])
            return 1;
    for (int di = -1; di <= 1; di += 2)
        for (int32_t k = bg->row_first[i + di]; k < bg->row_first[i + di + 1]; k++)
            if (bg->start[k] < end && start < bg->end[k] && bg->outside[root_of(bg->parent, k)])
                return 1;
    return 0;
}

int candidate_regions(const uint8_t *bits, int cols, int rows, int step, int offset, int pad,
                      int32_t *rects, int max_rects)
{
    if (rows <= 0 || cols <= 0)
        return 0;
    const size_t cells = (size_t)rows * (size_t)cols;
    const size_t max_runs = (size_t)rows * (size_t)((cols + 1) / 2);   /* a row of W cells: at most ceil(W/2) runs */
    uint8_t *grown = malloc(2 * cells + (size_t)rows);
    int32_t *run_start = malloc(sizeof(int32_t) * max_runs), *run_end = malloc(sizeof(int32_t) * max_runs);
    int32_t *run_label = malloc(sizeof(int32_t) * max_runs), *row_first = malloc(sizeof(int32_t) * ((size_t)rows + 1));
    int32_t *parent = malloc(sizeof(int32_t) * (max_runs + 1)), *region_of = malloc(sizeof(int32_t) * (max_runs + 1));
    box_t *boxes = malloc(sizeof(box_t) * max_runs);
    int32_t *keep = malloc(sizeof(int32_t) * max_runs);
    int regions = -1;
    if (!grown || !run_start || !run_end || !run_label || !row_first || !parent || !region_of || !boxes || !keep)
        goto done;
    grow(bits, cols, rows, grown, grown + cells, grown + 2 * cells);

    /* Runs of the grown grid, labelled: a run joins the runs above from the one that
     * ends at or after its start - 1 to the one that starts at or before its end. */
    int32_t n_runs = 0, next = 1;
    for (int i = 0; i < rows; i++) {
        const uint8_t *g = grown + (ptrdiff_t)i * cols;
        row_first[i] = n_runs;
        int32_t above = i > 0 ? row_first[i - 1] : 0;
        const int32_t above_end = n_runs;
        for (int j = 0; j < cols;) {
            uint64_t word = 1;
            if (j + 8 <= cols)
                memcpy(&word, g + j, sizeof word);
            if (!word) {
                j += 8;
                continue;
            }
            if (!g[j]) {
                j++;
                continue;
            }
            const int32_t start = j;
            while (j < cols && g[j])
                j++;
            while (above < above_end && run_end[above] < start)
                above++;
            int32_t label = 0;
            for (int32_t a = above; a < above_end && run_start[a] <= j; a++) {
                if (!label)
                    label = run_label[a];
                else
                    join(parent, label, run_label[a]);
            }
            if (!label) {
                label = next++;
                parent[label] = label;
            }
            run_start[n_runs] = start;
            run_end[n_runs] = j;
            run_label[n_runs] = label;
            n_runs++;
        }
    }
    row_first[rows] = n_runs;

    /* Regions in raster order of their first cell (their first run), with boxes. */
    for (int32_t label = 1; label < next; label++)
        region_of[label] = -1;
    regions = 0;
    for (int i = 0; i < rows; i++)
        for (int32_t r = row_first[i]; r < row_first[i + 1]; r++) {
            const int32_t root = root_of(parent, run_label[r]);
            if (region_of[root] < 0) {
                region_of[root] = regions;
                boxes[regions] = (box_t){run_start[r], i, run_end[r] - 1, i};
                regions++;
            }
            box_t *b = &boxes[region_of[root]];
            if (run_start[r] < b->j0) b->j0 = run_start[r];
            if (run_end[r] - 1 > b->j1) b->j1 = run_end[r] - 1;
            b->i1 = i;
        }

    /* A region in a hole has its box strictly inside another's: only those are tested. */
    int any_inside = 0;
    for (int k = 0; k < regions; k++) {
        keep[k] = 1;
        for (int m = 0; m < regions; m++)
            if (m != k && boxes[k].j0 > boxes[m].j0 && boxes[k].j1 < boxes[m].j1 && boxes[k].i0 > boxes[m].i0
                && boxes[k].i1 < boxes[m].i1) {
                keep[k] = 0;   /* until a run of it meets the background outside the holes */
                any_inside = 1;
                break;
            }
    }
    if (any_inside) {
        const size_t max_background = (size_t)n_runs + (size_t)rows;   /* a row's gaps: its runs + 1 */
        background_t bg = {malloc(sizeof(int32_t) * max_background), malloc(sizeof(int32_t) * max_background),
                           malloc(sizeof(int32_t) * max_background), malloc(sizeof(int32_t) * ((size_t)rows + 1)),
                           malloc(max_background)};
        const int ready = bg.start && bg.end && bg.parent && bg.row_first && bg.outside;
        if (ready) {
            label_background(&bg, run_start, run_end, row_first, cols, rows);
            for (int i = 0; i < rows; i++)
                for (int32_t r = row_first[i]; r < row_first[i + 1]; r++) {
                    const int32_t k = region_of[root_of(parent, run_label[r])];
                    if (!keep[k] && run_meets_outside(&bg, cols, rows, i, run_start[r], run_end[r]))
                        keep[k] = 1;
                }
        }
        free(bg.start); free(bg.end); free(bg.parent); free(bg.row_first); free(bg.outside);
        if (!ready) {
            regions = -1;
            goto done;
        }
    }

    /* Written out in reverse raster order, each box taken back in by the cell the
     * dilation grew (except at the grid's border) and scaled to image pixels. */
    int written = 0;
    for (int k = regions - 1; k >= 0; k--) {
        if (!keep[k])
            continue;
        if (written < max_rects) {
            const box_t *b = &boxes[k];
            const int32_t j0 = b->j0 + (b->j0 > 0), i0 = b->i0 + (b->i0 > 0);
            const int32_t j1 = b->j1 - (b->j1 < cols - 1), i1 = b->i1 - (b->i1 < rows - 1);
            int32_t *out = rects + 4 * written;
            out[0] = offset + j0 * step - pad;
            out[1] = offset + i0 * step - pad;
            out[2] = offset + j1 * step + pad + 1;
            out[3] = offset + i1 * step + pad + 1;
        }
        written++;
    }
    regions = written;
done:
    free(grown); free(run_start); free(run_end); free(run_label); free(row_first);
    free(parent); free(region_of); free(boxes); free(keep);
    return regions;
}
