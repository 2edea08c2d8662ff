/* Host HAL: the emulated robot's hardware as plain fields.
 *
 * The emulator writes encoder counts and the clock, reads the motor duties, and
 * pushes received radio bytes; the firmware sees them through hal.h only.
 */
#ifndef FIELDNAV_HAL_HOST_H
#define FIELDNAV_HAL_HOST_H

#include <stdint.h>
#include "hal.h"

/* Receive buffer of the emulated UART; the RoBIOS driver buffers similarly. */
#define HAL_HOST_RX_BUFFER_BYTES 256

struct hal {
    int32_t encoder_count[HAL_WHEELS];
    uint32_t clock_ms;
    int duty_pct[HAL_WHEELS];
    int released;                 /* 1 after hal_motor_release, until the next drive */
    uint8_t rx[HAL_HOST_RX_BUFFER_BYTES];
    unsigned rx_head, rx_count;
    uint32_t rx_overflows;        /* bytes lost because the buffer was full */
    void (*tick)(void *context);
    void *tick_context;
};

void hal_host_init(hal_t *hal);
void hal_host_set_encoders(hal_t *hal, int32_t left_count, int32_t right_count);
void hal_host_set_clock_ms(hal_t *hal, uint32_t ms);
int hal_host_duty(const hal_t *hal, int wheel);
/* Queue received bytes; returns how many fitted in the buffer. */
unsigned hal_host_serial_push(hal_t *hal, const uint8_t *data, unsigned n);

#endif
