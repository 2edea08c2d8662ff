#ifndef SENSING_H
#define SENSING_H

#include <stdint.h>

/* The closest outline point in the sensor range (thesis 2.3.2, 3.3.3): of the points of
 * n_outlines outlines, one after the other in points (outline k: lengths[k] points as x, y
 * pairs), then of n_edges more (edges[k]: edge_lengths[k] points), those within range
 * (dx^2 + dy^2 <= range_sq from the robot at (robot_x, robot_y)) and within +-half_angle of
 * the heading (cos_theta, sin_theta), the first of least centre distance. An outline with
 * densify[k] set is first given points at most spacing apart along each edge, closing edge
 * included, as perception.densify_closed_outline gives them.
 *
 * The arithmetic is that numpy's and Perception.sense_points's, operation for operation
 * (atan2, hypot and sqrt are libm's, as numpy's are), so the point is the one
 * closest_point took from them. Writes its outline (the edges numbered after the outlines)
 * and x, y, centre distance and bearing (CCW from the heading) into found[0..4]; returns
 * 1, or 0 when no point is in the range, or -1 when an outline to densify has an edge of
 * no finite length (as numpy fails on it). */
int closest_sensed_point(const double *points, const int32_t *lengths, const uint8_t *densify, int n_outlines,
                         const double *const *edges, const int32_t *edge_lengths, int n_edges,
                         double spacing, double robot_x, double robot_y, double cos_theta, double sin_theta,
                         double range_sq, double half_angle, double *found);

#endif
