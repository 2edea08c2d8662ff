/* A tiny test runner: CHECK records a failure and goes on; the runner prints
 * "N passed, N failed" as its last line (counted per test function). */
#ifndef FIELDNAV_CHECK_H
#define FIELDNAV_CHECK_H

#include <stdio.h>

extern int check_failures_in_test;

#define CHECK(condition) do { \
        if (!(condition)) { \
            check_failures_in_test++; \
            printf("  FAIL %s:%d: %s\n", __FILE__, __LINE__, #condition); \
        } \
    } while (0)

#define CHECK_NEAR(a, b, tolerance) do { \
        double check_a_ = (a), check_b_ = (b); \
        if (!(check_a_ - check_b_ <= (tolerance) && check_b_ - check_a_ <= (tolerance))) { \
            check_failures_in_test++; \
            printf("  FAIL %s:%d: %s = %g, %s = %g\n", __FILE__, __LINE__, #a, check_a_, #b, check_b_); \
        } \
    } while (0)

#endif
