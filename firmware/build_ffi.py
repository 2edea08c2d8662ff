"""cffi build script: the robot firmware's C sources plus the host HAL as fieldnav._firmware.

Run by `pip install` through setup.py (cffi_modules). Out-of-line API mode, so the
compiler checks every declaration below against the real headers. Sources are given
relative to the current directory (setuptools rejects absolute source paths), which
works whether the build runs from the project root or from elsewhere.
"""
import os
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
SOURCES = ["src/crc16.c", "src/protocol.c", "src/pi.c", "src/firmware.c", "host/hal_host.c"]
COMPILE_ARGS = ["-std=c99", "-O2", "-Wall", "-Wextra"]

CDEF = """
typedef struct hal { ...; } hal_t;
enum hal_wheel { HAL_LEFT = 0, HAL_RIGHT = 1, HAL_WHEELS = 2 };
#define HAL_DUTY_MAX_PCT ...
#define FW_TICK_MS ...
#define FW_CMD_TIMEOUT_MS ...
#define FW_RX_IDLE_TICKS ...
#define PROTO_MAX_ENTRIES ...

typedef struct fw_config {
    uint8_t addr;
    uint32_t cmd_timeout_ms;
    float kp_pct_per_mm_s;
    float ki_pct_per_mm;
    float duty_limit_pct;
    float mm_per_count;
} fw_config_t;

typedef struct fw_command {
    uint8_t id;
    uint8_t seq;
    uint8_t mode;
    int16_t vl_mm_s;
    int16_t vr_mm_s;
} fw_command_t;

typedef struct fw_counters {
    uint32_t frames_ok;
    uint32_t bad_crc;
    uint32_t bad_length;
    uint32_t bad_count;
    uint32_t truncated;
    uint32_t bytes_skipped;
    uint32_t no_entry_for_me;
    uint32_t bad_ctrl;
    uint32_t commands_ok;
    uint32_t feed_overflow;
} fw_counters_t;

typedef struct fw_state { ...; } fw_state_t;

void hal_host_init(hal_t *hal);
void hal_host_set_encoders(hal_t *hal, int32_t left_count, int32_t right_count);
void hal_host_set_clock_ms(hal_t *hal, uint32_t ms);
int hal_host_duty(const hal_t *hal, int wheel);
unsigned hal_host_serial_push(hal_t *hal, const uint8_t *data, unsigned n);

uint16_t crc16(const uint8_t *data, size_t n);

void fw_default_config(fw_config_t *config);
void fw_init(fw_state_t *fw, hal_t *hal, uint8_t addr, uint32_t cmd_timeout_ms);
void fw_init_config(fw_state_t *fw, hal_t *hal, const fw_config_t *config);
void fw_rx_byte(fw_state_t *fw, uint8_t byte);
void fw_poll_serial(fw_state_t *fw);
size_t fw_feed(fw_state_t *fw, const uint8_t *data, size_t n, fw_command_t *out, size_t max_out);
size_t fw_rx_idle(fw_state_t *fw, fw_command_t *out, size_t max_out);
void fw_check_rx_idle(fw_state_t *fw);
void fw_tick_10ms(fw_state_t *fw);
float fw_ref_mm_s(const fw_state_t *fw, int wheel);
float fw_measured_mm_s(const fw_state_t *fw, int wheel);
int fw_duty_pct(const fw_state_t *fw, int wheel);
int fw_running(const fw_state_t *fw);
int fw_failsafe(const fw_state_t *fw);
void fw_get_counters(const fw_state_t *fw, fw_counters_t *out);

int fw_host_tick(fw_state_t *fw, uint32_t clock_ms, int32_t left_count, int32_t right_count);
"""

# One call per emulated tick instead of four: the emulator's hot path (< 20 µs per
# robot per 10 ms tick in total). Returns both duties packed, left in the high byte.
HOST_GLUE = """
#include "crc16.h"
#include "firmware.h"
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
"""


def _relative(path: Path) -> str:
    return os.path.relpath(path, Path.cwd())


ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "fieldnav._firmware",
    HOST_GLUE,
    sources=[_relative(HERE / source) for source in SOURCES],
    include_dirs=[_relative(HERE / "include")],
    extra_compile_args=COMPILE_ARGS,
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
