#include "sensing.h"

#include <math.h>
#include <stddef.h>

/* No fused multiply-adds: -std=c99 turns GCC's contraction off, so each product and sum
 * rounds as numpy's separate operations do. */

typedef struct {
    double robot_x, robot_y, cos_theta, sin_theta, range_sq, half_angle;
    int found;
    double best_sq;
    double *out;   /* outline, x, y, centre distance, bearing */
} search;

static void consider(search *s, int32_t chunk, double x, double y) {
    double dx = x - s->robot_x, dy = y - s->robot_y;
    double distance_sq = dx * dx + dy * dy;
    if (!(distance_sq <= s->range_sq)) return;
    /* Not nearer than the best so far: its square root is not less either, so it cannot
     * become the first of the least, whatever its bearing. */
    if (s->found && distance_sq >= s->best_sq) return;
    double bearing = atan2(dy * s->cos_theta - dx * s->sin_theta, dx * s->cos_theta + dy * s->sin_theta);
    if (!(fabs(bearing) <= s->half_angle)) return;
    double distance = sqrt(distance_sq);
    if (!s->found || distance < s->out[3]) {   /* the first of the least, as numpy's argmin */
        s->found = 1;
        s->best_sq = distance_sq;
        s->out[0] = chunk;
        s->out[1] = x;
        s->out[2] = y;
        s->out[3] = distance;
        s->out[4] = bearing;
    }
}

/* The number of points on the edge from point i to the next (densify_closed_outline's counts);
 * -1 for an edge of no finite length. */
static double edge_points(const double *points, int32_t n, int32_t i, double spacing, double *ex, double *ey) {
    int32_t j = i + 1 < n ? i + 1 : 0;
    *ex = points[2 * j] - points[2 * i];
    *ey = points[2 * j + 1] - points[2 * i + 1];
    double count = ceil(hypot(*ex, *ey) / spacing);
    if (!isfinite(count)) return -1.0;
    return count > 1.0 ? count : 1.0;
}

/* One outline's points (densified on the way when asked): 0, or -1 for an edge of no finite length. */
static int search_outline(search *s, int32_t chunk, const double *points, int32_t n, int densify, double spacing) {
    double ex, ey;
    int dense = 1;   /* an outline already dense comes back as it is */
    if (densify && n >= 2) {
        for (int32_t i = 0; i < n; i++) {
            double count = edge_points(points, n, i, spacing, &ex, &ey);
            if (count < 0.0) return -1;
            if (count > 1.0) dense = 0;
        }
    }
    if (dense) {
        for (int32_t i = 0; i < n; i++) consider(s, chunk, points[2 * i], points[2 * i + 1]);
        return 0;
    }
    for (int32_t i = 0; i < n; i++) {
        double count = edge_points(points, n, i, spacing, &ex, &ey);
        for (double step = 0.0; step < count; step += 1.0) {
            double fraction = step / count;
            consider(s, chunk, points[2 * i] + fraction * ex, points[2 * i + 1] + fraction * ey);
        }
    }
    return 0;
}

int closest_sensed_point(const double *points, const int32_t *lengths, const uint8_t *densify, int n_outlines,
                         const double *const *edges, const int32_t *edge_lengths, int n_edges,
                         double spacing, double robot_x, double robot_y, double cos_theta, double sin_theta,
                         double range_sq, double half_angle, double *found) {
    search s = {robot_x, robot_y, cos_theta, sin_theta, range_sq, half_angle, 0, 0.0, found};
    for (int k = 0; k < n_outlines; k++) {
        if (search_outline(&s, k, points, lengths[k], densify[k], spacing)) return -1;
        points += 2 * (size_t)lengths[k];
    }
    for (int k = 0; k < n_edges; k++) search_outline(&s, n_outlines + k, edges[k], edge_lengths[k], 0, spacing);
    return s.found;
}
