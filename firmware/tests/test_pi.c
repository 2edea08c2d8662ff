/* PI controller tests: P action, I action, saturation and anti-windup. */
#include "check.h"
#include "pi.h"
#include "tests.h"

#define DT_S 0.01f

void test_pi_proportional(void)
{
    pi_controller_t pi;
    pi_init(&pi, 0.5f, 0.0f, 100.0f);
    CHECK_NEAR(pi_step(&pi, 20.0f, DT_S), 10.0, 1e-5);
    CHECK_NEAR(pi_step(&pi, -4.0f, DT_S), -2.0, 1e-5);
}

void test_pi_integral_accumulates(void)
{
    pi_controller_t pi;
    int k;
    float u = 0.0f;
    pi_init(&pi, 0.0f, 2.0f, 100.0f);
    for (k = 0; k < 100; k++)
        u = pi_step(&pi, 5.0f, DT_S);
    /* Ki·e·t = 2 · 5 · 1 s */
    CHECK_NEAR(u, 10.0, 1e-3);
}

void test_pi_output_saturates(void)
{
    pi_controller_t pi;
    pi_init(&pi, 10.0f, 0.0f, 100.0f);
    CHECK_NEAR(pi_step(&pi, 50.0f, DT_S), 100.0, 1e-6);
    CHECK_NEAR(pi_step(&pi, -50.0f, DT_S), -100.0, 1e-6);
}

void test_pi_anti_windup_leaves_saturation_at_once(void)
{
    /* A stalled wheel: large error for 5 s keeps the output at its limit. When the error
     * reverses the output must drop at once, not after unwinding 5 s of integral. */
    pi_controller_t pi;
    int k;
    float u;
    pi_init(&pi, 1.0f, 2.0f, 100.0f);
    for (k = 0; k < 500; k++)
        u = pi_step(&pi, 200.0f, DT_S);
    CHECK_NEAR(u, 100.0, 1e-6);
    CHECK(pi.integral <= 100.0f);
    u = pi_step(&pi, -10.0f, DT_S);
    /* Without anti-windup the integral would be 2000 and the output still 100. */
    CHECK(u < 100.0f);
    CHECK(pi.integral < 1.0f);
}
