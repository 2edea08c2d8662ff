/* The emulator's one-call tick (fw_host.h). */
#include "fw_host.h"
#include "hal_host.h"

int fw_host_tick(fw_state_t *fw, uint32_t clock_ms, int32_t left_count, int32_t right_count)
{
    hal_host_set_clock_ms(fw->hal, clock_ms);
    hal_host_set_encoders(fw->hal, left_count, right_count);
    fw_tick_10ms(fw);
    /* The host has one thread: the serial side's idle check can run right here. */
    fw_check_rx_idle(fw);
    return (hal_host_duty(fw->hal, HAL_LEFT) + 128) * 256 + (hal_host_duty(fw->hal, HAL_RIGHT) + 128);
}
