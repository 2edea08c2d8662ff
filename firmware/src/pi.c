/* PI controller: u = Kp·e + Ki·∫e dt (thesis 2.4.5), output saturated.
 *
 * Anti-windup by conditional integration: while the output is saturated the integral
 * only moves when the error pulls the output back out of saturation, so a long stall
 * (wheel blocked, duty at its limit) leaves no stored overshoot. The integral term is
 * what overcomes static friction at low speeds, so it must not be reset needlessly.
 */
#include "pi.h"

void pi_init(pi_controller_t *pi, float kp, float ki, float output_max)
{
    pi->kp = kp;
    pi->ki = ki;
    pi->output_max = output_max;
    pi->integral = 0.0f;
}

void pi_reset(pi_controller_t *pi)
{
    pi->integral = 0.0f;
}

static float clamp(float value, float limit)
{
    if (value > limit)
        return limit;
    if (value < -limit)
        return -limit;
    return value;
}

float pi_step(pi_controller_t *pi, float error, float dt_s)
{
    float proportional = pi->kp * error;
    float integral = clamp(pi->integral + pi->ki * error * dt_s, pi->output_max);
    float output = proportional + integral;

    if (output > pi->output_max) {
        if (error < 0.0f)
            pi->integral = integral;
        return pi->output_max;
    }
    if (output < -pi->output_max) {
        if (error > 0.0f)
            pi->integral = integral;
        return -pi->output_max;
    }
    pi->integral = integral;
    return output;
}
