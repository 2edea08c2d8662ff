#include "sampled_distances.h"

#include <math.h>
#include <stdlib.h>

#define NO_PIXEL (-1)   /* a column with nothing occupied */

static int samples(int length, int first, int step) {
    return length > first ? (length - first + step - 1) / step : 0;
}

int sampled_distances(const uint8_t *occupied, int rows, int cols, int first, int step, float *out) {
    int out_rows = samples(rows, first, step), out_cols = samples(cols, first, step);
    if (out_rows == 0 || out_cols == 0) return 0;
    /* vertical[i * cols + c]: rows from sampled row i to the nearest occupied pixel of column c */
    int32_t *vertical = malloc((size_t)out_rows * (size_t)cols * sizeof *vertical);
    int32_t *above = malloc((size_t)rows * sizeof *above);
    int32_t *sites = malloc((size_t)cols * sizeof *sites);           /* the envelope's parabolas ...  */
    int64_t *start_num = malloc((size_t)cols * sizeof *start_num);   /* ... and where each begins,    */
    int64_t *start_den = malloc((size_t)cols * sizeof *start_den);   /* as a fraction (den > 0)       */
    int result = -1;
    if (!vertical || !above || !sites || !start_num || !start_den) goto done;

    for (int c = 0; c < cols; c++) {
        int last = NO_PIXEL;
        for (int r = 0; r < rows; r++) {
            if (occupied[(size_t)r * cols + c]) last = r;
            above[r] = last == NO_PIXEL ? NO_PIXEL : r - last;
        }
        int next = NO_PIXEL;
        int i = out_rows - 1;
        for (int r = rows - 1; r >= 0 && i >= 0; r--) {
            if (occupied[(size_t)r * cols + c]) next = r;
            if (r != first + i * step) continue;
            int best = above[r];
            if (next != NO_PIXEL && (best == NO_PIXEL || next - r < best)) best = next - r;
            vertical[(size_t)i * cols + c] = best;
            i--;
        }
    }

    for (int i = 0; i < out_rows; i++) {
        const int32_t *g = vertical + (size_t)i * cols;
        float *row_out = out + (size_t)i * out_cols;
        /* The lower envelope of f_q(x) = g[q]^2 + (x - q)^2 over the columns q with a pixel;
         * parabola k is the lowest from start[k] (start[0]: minus infinity) to start[k + 1]. */
        int k = -1;
        for (int q = 0; q < cols; q++) {
            if (g[q] == NO_PIXEL) continue;
            int64_t fq = (int64_t)g[q] * g[q] + (int64_t)q * q;
            int64_t num = 0, den = 1;
            while (k >= 0) {
                int v = sites[k];
                /* f_v and f_q meet at x = num / den */
                num = fq - ((int64_t)g[v] * g[v] + (int64_t)v * v);
                den = 2 * (int64_t)(q - v);
                if (k > 0 && num * start_den[k] <= start_num[k] * den) k--;   /* f_q is below f_v wherever f_v was lowest */
                else break;
            }
            k++;
            sites[k] = q;
            start_num[k] = num;
            start_den[k] = den;   /* unused for k == 0 */
        }
        if (k < 0) {
            for (int j = 0; j < out_cols; j++) row_out[j] = INFINITY;
            continue;
        }
        int top = k;
        k = 0;
        for (int j = 0; j < out_cols; j++) {
            int64_t x = first + (int64_t)j * step;
            while (k < top && start_num[k + 1] <= x * start_den[k + 1]) k++;   /* the next parabola begins at or before x */
            int v = sites[k];
            int64_t squared = (int64_t)g[v] * g[v] + (x - v) * (x - v);
            row_out[j] = (float)sqrt((double)squared);
        }
    }
    result = 0;
done:
    free(vertical);
    free(above);
    free(sites);
    free(start_num);
    free(start_den);
    return result;
}
