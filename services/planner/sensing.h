#ifndef SENSING_H
#define SENSING_H

#include <stdint.h>

/* The closest outline point in the sensor range (thesis 2.3.2, 3.3.3): of the points of
 * n_chunks outlines (chunks[k]: lengths[k] points as x, y pairs, in order), those within
 * range (dx^2 + dy^2 <= range_sq from the robot at (robot_x, robot_y)) and within
 * +-half_angle of the heading (cos_theta, sin_theta), the first of least centre distance.
 * The arithmetic is Perception.sense_points's numpy, operation for operation (atan2 and
 * sqrt are libm's, as numpy's are), so the point is the one closest_point took from it.
 * Writes its chunk, its index in the chunk, its centre distance and its bearing (CCW
 * from the heading); returns 1, or 0 when no point is in the range. */
int closest_sensed_point(const double *const *chunks, const int32_t *lengths, int n_chunks,
                         double robot_x, double robot_y, double cos_theta, double sin_theta,
                         double range_sq, double half_angle,
                         int32_t *chunk_out, int32_t *index_out, double *distance_out, double *bearing_out);

#endif
