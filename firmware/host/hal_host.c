/* Host HAL: see hal_host.h. */
#include <string.h>
#include "hal_host.h"

void hal_host_init(hal_t *hal)
{
    memset(hal, 0, sizeof *hal);
}

void hal_host_set_encoders(hal_t *hal, int32_t left_count, int32_t right_count)
{
    hal->encoder_count[HAL_LEFT] = left_count;
    hal->encoder_count[HAL_RIGHT] = right_count;
}

void hal_host_set_clock_ms(hal_t *hal, uint32_t ms)
{
    hal->clock_ms = ms;
}

int hal_host_duty(const hal_t *hal, int wheel)
{
    return hal->duty_pct[wheel];
}

unsigned hal_host_serial_push(hal_t *hal, const uint8_t *data, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; i++) {
        if (hal->rx_count == HAL_HOST_RX_BUFFER_BYTES) {
            hal->rx_overflows += n - i;
            break;
        }
        hal->rx[(hal->rx_head + hal->rx_count) % HAL_HOST_RX_BUFFER_BYTES] = data[i];
        hal->rx_count++;
    }
    return i;
}

void hal_motor_drive(hal_t *hal, int wheel, int duty_pct)
{
    hal->duty_pct[wheel] = duty_pct;
    hal->released = 0;
}

void hal_motor_release(hal_t *hal)
{
    hal->duty_pct[HAL_LEFT] = 0;
    hal->duty_pct[HAL_RIGHT] = 0;
    hal->released = 1;
}

int32_t hal_encoder_read(hal_t *hal, int wheel)
{
    return hal->encoder_count[wheel];
}

int hal_serial_read(hal_t *hal, uint8_t *byte)
{
    if (hal->rx_count == 0)
        return 0;
    *byte = hal->rx[hal->rx_head];
    hal->rx_head = (hal->rx_head + 1) % HAL_HOST_RX_BUFFER_BYTES;
    hal->rx_count--;
    return 1;
}

uint32_t hal_clock_ms(hal_t *hal)
{
    return hal->clock_ms;
}

/* On the host the emulator is the timer: it calls fw_tick_10ms itself. */
int hal_timer_attach_10ms(hal_t *hal, void (*tick)(void *context), void *context)
{
    hal->tick = tick;
    hal->tick_context = context;
    return 0;
}

void hal_timer_detach(hal_t *hal)
{
    hal->tick = 0;
    hal->tick_context = 0;
}
