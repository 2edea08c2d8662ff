#ifndef PATH_GEOMETRY_H
#define PATH_GEOMETRY_H

/* A path of n >= 1 points as x, y pairs. hypot is libm's, as numpy's is, so the answers
 * are hybrid.py's numpy ones bit for bit. */

/* The index of the path point nearest (x, y) (the first of the nearest) and, in
 * distance_out, its distance. */
int path_nearest(const double *path, int n, double x, double y, double *distance_out);

/* From point `from` on: the first index j >= from whose distance along the path (the sum
 * of the steps from `from`, added in order) is at least lookahead, or n when none is,
 * and in length_out the length of the rest of the path from `from`. */
int path_ahead(const double *path, int n, int from, double lookahead, double *length_out);

#endif
