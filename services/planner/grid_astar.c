#include "grid_astar.h"

#include <math.h>
#include <stdlib.h>

typedef struct {
    double f, g;
    int32_t index;
} open_entry;

/* (f, g, index) ordered as Python orders the tuples. */
static int before(const open_entry *a, const open_entry *b) {
    if (a->f != b->f) return a->f < b->f;
    if (a->g != b->g) return a->g < b->g;
    return a->index < b->index;
}

typedef struct {
    open_entry *items;
    size_t size, capacity;
} open_heap;

static int heap_push(open_heap *h, open_entry e) {
    if (h->size == h->capacity) {
        size_t grown = h->capacity ? 2 * h->capacity : 1024;
        open_entry *items = realloc(h->items, grown * sizeof *items);
        if (!items) return -1;
        h->items = items;
        h->capacity = grown;
    }
    size_t i = h->size++;
    while (i > 0) {
        size_t up = (i - 1) / 2;
        if (!before(&e, &h->items[up])) break;
        h->items[i] = h->items[up];
        i = up;
    }
    h->items[i] = e;
    return 0;
}

static open_entry heap_pop(open_heap *h) {
    open_entry top = h->items[0], last = h->items[--h->size];
    size_t i = 0;
    for (;;) {
        size_t child = 2 * i + 1;
        if (child >= h->size) break;
        if (child + 1 < h->size && before(&h->items[child + 1], &h->items[child])) child++;
        if (!before(&h->items[child], &last)) break;
        h->items[i] = h->items[child];
        i = child;
    }
    if (h->size) h->items[i] = last;
    return top;
}

int grid_astar(const uint8_t *free_cells, const double *penalty, int rows, int cols,
               int start, int goal, int32_t *path_out, int capacity) {
    static const int steps[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
    const double diagonal_length = sqrt(2.0);
    const double diagonal = diagonal_length - 1.0;   /* octile distance: admissible (penalty >= 0) */
    size_t cells = (size_t)rows * (size_t)cols;
    double *g_cost = malloc(cells * sizeof *g_cost);
    int32_t *parent = malloc(cells * sizeof *parent);
    uint8_t *closed = calloc(cells, 1);
    open_heap heap = {NULL, 0, 0};
    int result = -1;
    if (!g_cost || !parent || !closed) goto done;
    for (size_t i = 0; i < cells; i++) {
        g_cost[i] = INFINITY;
        parent[i] = -1;
    }
    int goal_row = goal / cols, goal_col = goal % cols;
    g_cost[start] = 0.0;
    if (heap_push(&heap, (open_entry){0.0, 0.0, start})) goto done;
    result = 0;
    while (heap.size) {
        open_entry e = heap_pop(&heap);
        int index = e.index;
        if (closed[index]) continue;
        if (index == goal) {
            int n = 0;
            for (int at = index; at >= 0; at = parent[at]) n++;
            if (n > capacity) {
                result = -2;
                goto done;
            }
            int k = n;
            for (int at = index; at >= 0; at = parent[at]) path_out[--k] = at;
            result = n;
            goto done;
        }
        closed[index] = 1;
        int r = index / cols, c = index % cols;
        for (int s = 0; s < 8; s++) {
            int dr = steps[s][0], dc = steps[s][1];
            int nr = r + dr, nc = c + dc;
            if (nr < 0 || nr >= rows || nc < 0 || nc >= cols) continue;
            int n = nr * cols + nc;
            if (!free_cells[n] || closed[n]) continue;
            if (dr && dc && !(free_cells[r * cols + nc] && free_cells[nr * cols + c])) continue;
            double length = (dr && dc) ? diagonal_length : 1.0;
            double cost = e.g + (penalty ? length * (1.0 + penalty[n]) : length);
            if (cost < g_cost[n]) {
                g_cost[n] = cost;
                parent[n] = index;
                int ar = abs(nr - goal_row), ac = abs(nc - goal_col);
                double h = ar > ac ? (double)ar + diagonal * (double)ac : (double)ac + diagonal * (double)ar;
                if (heap_push(&heap, (open_entry){cost + h, cost, n})) {
                    result = -1;
                    goto done;
                }
            }
        }
    }
done:
    free(g_cost);
    free(parent);
    free(closed);
    free(heap.items);
    return result;
}

int grid_line_is_free(const uint8_t *free_cells, int cols, int r0, int c0, int r1, int c1) {
    int dr = r1 - r0, dc = c1 - c0;
    int span = abs(dr) > abs(dc) ? abs(dr) : abs(dc);
    int n = 2 * span + 1;
    /* Each sample as numpy's a + (k / n) * (b - a) in doubles, then rint (half to even in
     * the default rounding mode): the same cells as the Python version, bit for bit. */
    for (int k = 0; k <= n; k++) {
        double t = (double)k / (double)n;
        int r = (int)rint((double)r0 + t * (double)dr);
        int c = (int)rint((double)c0 + t * (double)dc);
        if (!free_cells[(size_t)r * (size_t)cols + (size_t)c]) return 0;
    }
    return 1;
}

int grid_shortcut(const uint8_t *free_cells, int cols, const int32_t *path, int n, int32_t *out) {
    if (n < 3) {
        for (int k = 0; k < n; k++) out[k] = path[k];
        return n;
    }
    int kept = 0, i = 0;
    out[kept++] = path[0];
    for (int j = 2; j < n; j++) {
        if (!grid_line_is_free(free_cells, cols, path[i] / cols, path[i] % cols, path[j] / cols, path[j] % cols)) {
            i = j - 1;
            out[kept++] = path[i];
        }
    }
    out[kept++] = path[n - 1];
    return kept;
}
