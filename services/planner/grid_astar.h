#ifndef GRID_ASTAR_H
#define GRID_ASTAR_H

#include <stdint.h>

/* A* (Hart, Nilsson & Raphael 1968) on an 8-connected rows x cols grid of free cells
 * (free_cells[i] != 0), from cell index start to goal (row * cols + col), both free.
 * A step costs 1 or sqrt 2 times (1 + penalty[cell entered]) (penalty may be NULL: 0);
 * a diagonal step may not cut a blocked corner; the heuristic is the octile distance.
 * Nodes leave the open list in the order of (f, g, index), so the path is the one
 * global_plan.astar's Python loop found, step for step. Writes the path's cell indices,
 * start first, into path_out and returns their number; 0: no path; -1: out of memory;
 * -2: path_out holds fewer than the path's cells. */
int grid_astar(const uint8_t *free_cells, const double *penalty, int rows, int cols,
               int start, int goal, int32_t *path_out, int capacity);

/* Whether every cell on the straight segment between cells (r0, c0) and (r1, c1), both
 * inside the grid, is free: sampled at n + 1 points t = k / n, n = 2 max(|dr|, |dc|) + 1,
 * each rounded half to even, as global_plan.line_is_free's numpy did (1: free, 0: not). */
int grid_line_is_free(const uint8_t *free_cells, int cols, int r0, int c0, int r1, int c1);

/* Greedy string pulling (global_plan.shortcut) of a path of n cell indices: writes the
 * vertices kept, first and last included, into out (room for n) and returns their number. */
int grid_shortcut(const uint8_t *free_cells, int cols, const int32_t *path, int n, int32_t *out);

#endif
