#include "sensing.h"

#include <math.h>

/* No fused multiply-adds: -std=c99 turns GCC's contraction off, so each product and sum
 * rounds as numpy's separate operations do. */
int closest_sensed_point(const double *const *chunks, const int32_t *lengths, int n_chunks,
                         double robot_x, double robot_y, double cos_theta, double sin_theta,
                         double range_sq, double half_angle,
                         int32_t *chunk_out, int32_t *index_out, double *distance_out, double *bearing_out) {
    int found = 0;
    double best = 0.0;
    for (int k = 0; k < n_chunks; k++) {
        const double *points = chunks[k];
        for (int32_t i = 0; i < lengths[k]; i++) {
            double dx = points[2 * i] - robot_x, dy = points[2 * i + 1] - robot_y;
            double distance_sq = dx * dx + dy * dy;
            if (!(distance_sq <= range_sq)) continue;
            double bearing = atan2(dy * cos_theta - dx * sin_theta, dx * cos_theta + dy * sin_theta);
            if (!(fabs(bearing) <= half_angle)) continue;
            double distance = sqrt(distance_sq);
            if (!found || distance < best) {   /* the first of the least, as numpy's argmin */
                found = 1;
                best = distance;
                *chunk_out = k;
                *index_out = i;
                *distance_out = distance;
                *bearing_out = bearing;
            }
        }
    }
    return found;
}
