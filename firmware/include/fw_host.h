/* The emulator's hot path: one call per emulated tick instead of four (< 20 µs per
 * robot per 10 ms tick in total). Host only, like hal_host.h. */
#ifndef FIELDNAV_FW_HOST_H
#define FIELDNAV_FW_HOST_H

#include <stdint.h>
#include "firmware.h"

/* Set the HAL's clock and encoder counts, run the 10 ms tick and the serial side's
 * idle check; returns both duties packed, (left + 128) * 256 + (right + 128). */
int fw_host_tick(fw_state_t *fw, uint32_t clock_ms, int32_t left_count, int32_t right_count);

#endif
