#include "path_geometry.h"

#include <math.h>

int path_nearest(const double *path, int n, double x, double y, double *distance_out) {
    int nearest = 0;
    double best = hypot(path[0] - x, path[1] - y);
    for (int k = 1; k < n; k++) {
        double d = hypot(path[2 * k] - x, path[2 * k + 1] - y);
        if (d < best) {
            best = d;
            nearest = k;
        }
    }
    *distance_out = best;
    return nearest;
}

int path_ahead(const double *path, int n, int from, double lookahead, double *length_out) {
    /* numpy's searchsorted (side left) on the running sums 0, s1, s1 + s2, ... */
    double along = 0.0;
    int ahead = 0.0 >= lookahead ? from : n;
    for (int k = from + 1; k < n; k++) {
        along += hypot(path[2 * k] - path[2 * k - 2], path[2 * k + 1] - path[2 * k - 1]);
        if (ahead == n && along >= lookahead) ahead = k;
    }
    *length_out = along;
    return ahead;
}
