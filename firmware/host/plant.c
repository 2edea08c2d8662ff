/* The emulated robot's drive (plant.h): motor.py and kinematics.py, operation for operation. */
#include <math.h>

#include "fw_host.h"
#include "hal.h"
#include "plant.h"

static const double PI = 3.141592653589793;   /* Python's math.pi */
static const int DUTY_OFFSET = 128;           /* fw_host_tick packs each duty as duty + 128 */
static const double SMALL_HALF_TURN_RAD = 1e-6;   /* kinematics.py: below it, sin(h)/h by its series */

/* motor.py WheelDrive._from_rest: breaking away from rest, or staying there. */
static double from_rest(plant_wheel_t *w, double drive, double dt_s, double decay, double settle_s)
{
    if (fabs(drive) <= w->static_nm)
        return 0.0;
    const double w_inf = (drive - copysign(w->coulomb_nm, drive)) / w->damping;
    w->speed_rad_s = w_inf * (1.0 - decay);
    const double turn = w_inf * (dt_s - settle_s);
    w->angle_rad += turn;
    return turn;
}

/* motor.py WheelDrive.advance: one tick at constant duty; the wheel's turn in rad. */
static double advance(plant_wheel_t *w, int duty_pct)
{
    const double drive = w->gain * (double)duty_pct * w->volts_per_pct;
    const double w0 = w->speed_rad_s;
    if (w0 == 0.0)
        return from_rest(w, drive, w->dt_s, w->decay, w->settle_s);
    const double friction = w0 > 0.0 ? w->coulomb_nm : -w->coulomb_nm;
    const double w_inf = (drive - friction) / w->damping;
    /* Driven on the way it turns: no zero crossing possible. Else decelerating towards
     * (and maybe through) zero, at t_zero. */
    const int same_way = (w_inf > 0.0) == (w0 > 0.0) && w_inf != 0.0;
    const double t_zero = same_way || w_inf == 0.0 ? INFINITY : w->time_constant_s * log((w0 - w_inf) / -w_inf);
    if (t_zero >= w->dt_s) {   /* the whole tick is one exponential */
        w->speed_rad_s = w_inf + (w0 - w_inf) * w->decay;
        const double turn = w_inf * w->dt_s + (w0 - w_inf) * w->settle_s;
        w->angle_rad += turn;
        return turn;
    }
    const double decay = exp(-t_zero / w->time_constant_s);
    const double turn = w_inf * t_zero + (w0 - w_inf) * w->time_constant_s * (1.0 - decay);
    w->angle_rad += turn;
    w->speed_rad_s = 0.0;
    const double rest_s = w->dt_s - t_zero;
    const double rest_decay = exp(-rest_s / w->time_constant_s);
    return turn + from_rest(w, drive, rest_s, rest_decay, w->time_constant_s * (1.0 - rest_decay));
}

/* Python's float a % b for b > 0: the result takes b's sign. */
static double python_mod(double a, double b)
{
    double mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0.0) != (mod < 0.0))
            mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* geometry.py wrap_angle: into (-pi, pi]. */
static double wrap_angle(double angle_rad)
{
    return PI - python_mod(PI - angle_rad, 2.0 * PI);
}

/* kinematics.py integrate_arc. */
static void integrate_arc(plant_t *p, double left_mm, double right_mm)
{
    const double distance = 0.5 * (right_mm + left_mm);
    const double turn = (right_mm - left_mm) / p->wheel_base_mm;
    const double half = 0.5 * turn;
    const double chord = distance * (fabs(half) > SMALL_HALF_TURN_RAD ? sin(half) / half : 1.0 - half * half / 6.0);
    const double heading = p->theta_rad + half;
    const double theta = wrap_angle(p->theta_rad + turn);
    p->x_mm = p->x_mm + chord * cos(heading);
    p->y_mm = p->y_mm + chord * sin(heading);
    p->theta_rad = theta;
}

void plant_tick(plant_t *p, fw_state_t *fw)
{
    const uint32_t clock_ms = (uint32_t)(p->ticks * FW_TICK_MS);
    const int packed = fw_host_tick(fw, clock_ms, (int32_t)floor(p->left.angle_rad * p->counts_per_rad),
                                    (int32_t)floor(p->right.angle_rad * p->counts_per_rad));
    const int duty_left = (packed >> 8) - DUTY_OFFSET, duty_right = (packed & 0xFF) - DUTY_OFFSET;
    const double left_mm = advance(&p->left, duty_left) * p->wheel_radius_mm;
    const double right_mm = advance(&p->right, duty_right) * p->wheel_radius_mm;
    if (left_mm != 0.0 || right_mm != 0.0)
        integrate_arc(p, left_mm, right_mm);
    p->duty_left_pct = duty_left;
    p->duty_right_pct = duty_right;
    p->ticks++;
    p->measured_left_mm_s = fw_measured_mm_s(fw, HAL_LEFT);
    p->measured_right_mm_s = fw_measured_mm_s(fw, HAL_RIGHT);
}
