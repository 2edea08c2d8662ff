/* The emulated robot's drive in C, for the lockstep runner's 10 ms loop: each tick the
 * firmware's own tick (fw_host_tick), then the DC motor and wheel model of
 * services/robot_emu/motor.py for each wheel and the arc kinematics of kinematics.py.
 * The same double operations in the same order and the same libm as the Python model,
 * so a tick comes out to the bit as EmulatedRobot's in Python (tests/test_robot_emu.py).
 * Host only, like fw_host.h. */
#ifndef FIELDNAV_PLANT_H
#define FIELDNAV_PLANT_H

#include <stdint.h>
#include "firmware.h"

/* One motor-driven wheel (motor.py WheelDrive): state and the constants of its model. */
typedef struct {
    double angle_rad;          /* wheel side */
    double speed_rad_s;
    double volts_per_pct;      /* supply V / 100 */
    double gain;               /* a = G K_t / R, N m per V */
    double damping;            /* B = b + G^2 K_t K_e / R, N m s per rad */
    double time_constant_s;    /* T = J / B */
    double coulomb_nm;         /* kinetic friction torque */
    double static_nm;          /* breakaway torque */
    double dt_s;               /* the tick */
    double decay;              /* e^(-dt/T) */
    double settle_s;           /* T (1 - e^(-dt/T)) */
} plant_wheel_t;

/* One robot: its wheels, its true pose and what the last tick set and measured. */
typedef struct {
    plant_wheel_t left, right;
    double x_mm, y_mm, theta_rad;
    double wheel_radius_mm, wheel_base_mm;
    double counts_per_rad;     /* encoder counts per wheel radian */
    uint64_t ticks;            /* ticks run so far; the clock is ticks * FW_TICK_MS */
    int duty_left_pct, duty_right_pct;
    double measured_left_mm_s, measured_right_mm_s;   /* the firmware's, from its encoders */
} plant_t;

/* One firmware tick of one robot: encoders and clock to the firmware, its duties to the
 * wheels for FW_TICK_MS, the body along the arc the wheels traced. */
void plant_tick(plant_t *plant, fw_state_t *fw);

#endif
