/* Hardware abstraction: the only RoBIOS calls the firmware makes (thesis 3.5, 3.6.2).
 *
 * The same firmware sources build for the EyeBot (robios/hal_robios.c, RoBIOS calls)
 * and for the host (host/hal_host.c, plain fields that the emulator sets and reads),
 * so the code that runs in the emulator is the code that would run on the robot.
 * Every call takes the HAL instance, so several emulated robots share one process.
 */
#ifndef FIELDNAV_HAL_H
#define FIELDNAV_HAL_H

#include <stdint.h>

/* Each HAL implementation defines struct hal (RoBIOS handles, or host fields). */
typedef struct hal hal_t;

enum hal_wheel { HAL_LEFT = 0, HAL_RIGHT = 1, HAL_WHEELS = 2 };

/* RoBIOS MOTORDrive takes a signed duty in percent. */
#define HAL_DUTY_MAX_PCT 100

/* Drive one wheel's motor with duty_pct in -HAL_DUTY_MAX_PCT..HAL_DUTY_MAX_PCT. */
void hal_motor_drive(hal_t *hal, int wheel, int duty_pct);

/* Release both motors (no drive at all), for program exit. */
void hal_motor_release(hal_t *hal);

/* Quadrature encoder count of one wheel; increases when the wheel drives forward. */
int32_t hal_encoder_read(hal_t *hal, int wheel);

/* Take one received serial byte if there is one: returns 1 and sets *byte, else 0. */
int hal_serial_read(hal_t *hal, uint8_t *byte);

/* Milliseconds since start, wrapping; only differences are used. */
uint32_t hal_clock_ms(hal_t *hal);

/* Call tick every 10 ms from the timer interrupt (thesis 3.5). Returns 0 on success. */
int hal_timer_attach_10ms(hal_t *hal, void (*tick)(void *context), void *context);
void hal_timer_detach(hal_t *hal);

#endif
