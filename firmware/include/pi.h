/* PI wheel-speed controller with anti-windup (thesis 2.4.5, figure 2.9). */
#ifndef FIELDNAV_PI_H
#define FIELDNAV_PI_H

typedef struct pi_controller {
    float kp;            /* duty % per (mm/s) of speed error */
    float ki;            /* duty % per (mm/s) of error per second */
    float output_max;    /* |output| limit, duty % */
    float integral;      /* integral term, duty % */
} pi_controller_t;

void pi_init(pi_controller_t *pi, float kp, float ki, float output_max);
void pi_reset(pi_controller_t *pi);

/* One control step: output in -output_max..output_max. */
float pi_step(pi_controller_t *pi, float error, float dt_s);

#endif
