/* A union-find over labels 0..n-1 (parent[k] == k at a root), as the kernels label
 * runs: path halving, and the smaller root wins a join, so a set's root is its first
 * label. Included by the kernels' C files only, not by the headers cffi reads. */
#ifndef UNION_FIND_H
#define UNION_FIND_H

#include <stdint.h>

static inline int32_t root_of(int32_t *parent, int32_t label)
{
    while (parent[label] != label) {
        parent[label] = parent[parent[label]];   /* path halving */
        label = parent[label];
    }
    return label;
}

/* Joins the sets of labels a and b; returns the joined set's root. */
static inline int32_t join(int32_t *parent, int32_t a, int32_t b)
{
    a = root_of(parent, a);
    b = root_of(parent, b);
    if (a < b) {
        parent[b] = a;
        return a;
    }
    parent[a] = b;
    return b;
}

#endif
