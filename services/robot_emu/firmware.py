"""The robot firmware's C code (firmware/) in this process, one instance per robot.

A thin layer over the cffi extension fieldnav._firmware: each Firmware owns its C
state and its host HAL, so any number of robots can run side by side.
"""
from __future__ import annotations

from dataclasses import dataclass

from fieldnav import _firmware

ffi = _firmware.ffi
lib = _firmware.lib

TICK_MS = lib.FW_TICK_MS                      # the firmware's timer period
DEFAULT_CMD_TIMEOUT_MS = lib.FW_CMD_TIMEOUT_MS
MAX_COMMANDS_PER_FRAME = lib.PROTO_MAX_ENTRIES
# CTRL mode code -> name, from enum proto_mode in firmware/include/protocol.h:
# PROTO_DRIVE -> "drive", ..., PROTO_RESERVED -> "reserved".
MODE_NAMES = {code: name.removeprefix("PROTO_").lower()
              for code, name in ffi.typeof("enum proto_mode").elements.items()}
COUNTER_NAMES = ("frames_ok", "bad_crc", "bad_length", "truncated", "bytes_skipped",
                 "no_entry_for_me", "bad_ctrl", "commands_ok", "exit_unconfirmed", "feed_overflow")
LEFT, RIGHT = lib.HAL_LEFT, lib.HAL_RIGHT
_DUTY_OFFSET = 128                            # fw_host_tick packs each duty as duty + 128


def unpack_duties(packed: int) -> tuple[int, int]:
    """(left, right) duty % from fw_host_tick's packed result."""
    return (packed >> 8) - _DUTY_OFFSET, (packed & 0xFF) - _DUTY_OFFSET


@dataclass(frozen=True)
class AcceptedCommand:
    """One entry of a valid frame, as the firmware's parser decoded it."""

    id: int
    seq: int
    vl_mm_s: int
    vr_mm_s: int
    ctrl: str


def default_config() -> dict[str, float]:
    config = ffi.new("fw_config_t *")
    lib.fw_default_config(config)
    return {name: getattr(config, name) for name in
            ("cmd_timeout_ms", "kp_pct_per_mm_s", "ki_pct_per_mm", "duty_limit_pct", "mm_per_count")}


class Firmware:
    """One robot's firmware with its host HAL."""

    def __init__(self, addr: int, cmd_timeout_ms: int = DEFAULT_CMD_TIMEOUT_MS, *,
                 kp_pct_per_mm_s: float | None = None, ki_pct_per_mm: float | None = None,
                 duty_limit_pct: float | None = None, mm_per_count: float | None = None) -> None:
        if not isinstance(addr, int) or not 0 <= addr <= 255:
            raise ValueError(f"firmware: addr must be an integer 0..255, got {addr!r}")
        if cmd_timeout_ms <= 0:
            raise ValueError(f"firmware: cmd_timeout_ms must be positive, got {cmd_timeout_ms!r}")
        self._hal = ffi.new("hal_t *")
        self._state = ffi.new("fw_state_t *")
        config = ffi.new("fw_config_t *")
        lib.fw_default_config(config)
        config.addr = addr
        config.cmd_timeout_ms = int(cmd_timeout_ms)
        for name, value in (("kp_pct_per_mm_s", kp_pct_per_mm_s), ("ki_pct_per_mm", ki_pct_per_mm),
                            ("duty_limit_pct", duty_limit_pct), ("mm_per_count", mm_per_count)):
            if value is not None:
                setattr(config, name, value)
        lib.hal_host_init(self._hal)
        lib.fw_init_config(self._state, self._hal, config)
        self.addr = addr
        self._out = ffi.new("fw_command_t[]", 4 * MAX_COMMANDS_PER_FRAME)
        self._tick = lib.fw_host_tick

    def feed(self, data: bytes) -> list[AcceptedCommand]:
        """Give received bytes to the parser; returns every entry of every valid frame."""
        accepted: list[AcceptedCommand] = []
        out, capacity = self._out, len(self._out)
        # Chunks small enough that their frames always fit the output array.
        chunk = 16
        for start in range(0, len(data), chunk):
            piece = data[start:start + chunk]
            n = lib.fw_feed(self._state, piece, len(piece), out, capacity)
            accepted += [self._accepted(out[i]) for i in range(n)]
        return accepted

    def idle(self) -> list[AcceptedCommand]:
        """The line went quiet: close a frame left open (it was cut short) and rescan it."""
        n = lib.fw_rx_idle(self._state, self._out, len(self._out))
        return [self._accepted(self._out[i]) for i in range(n)]

    @staticmethod
    def _accepted(c) -> AcceptedCommand:
        return AcceptedCommand(c.id, c.seq, c.vl_mm_s, c.vr_mm_s, MODE_NAMES[c.mode])

    def rx(self, data: bytes) -> None:
        """Give received bytes to the parser without collecting the decoded entries."""
        if data:
            lib.fw_feed(self._state, data, len(data), ffi.NULL, 0)

    def tick(self, clock_ms: int, left_count: int, right_count: int) -> tuple[int, int]:
        """Run the 10 ms timer task with these HAL inputs; returns (left, right) duty %."""
        return unpack_duties(self._tick(self._state, clock_ms & 0xFFFFFFFF, left_count, right_count))

    def host_tick(self):
        """(fw_host_tick, this firmware's state): the tick as one C call, for a caller that runs
        it every 10 ms and unpacks the duties itself (unpack_duties)."""
        return self._tick, self._state

    def set_clock_ms(self, clock_ms: int) -> None:
        lib.hal_host_set_clock_ms(self._hal, clock_ms & 0xFFFFFFFF)

    def ref_mm_s(self) -> tuple[float, float]:
        return lib.fw_ref_mm_s(self._state, LEFT), lib.fw_ref_mm_s(self._state, RIGHT)

    def measured_mm_s(self) -> tuple[float, float]:
        return lib.fw_measured_mm_s(self._state, LEFT), lib.fw_measured_mm_s(self._state, RIGHT)

    def duty_pct(self) -> tuple[int, int]:
        return lib.fw_duty_pct(self._state, LEFT), lib.fw_duty_pct(self._state, RIGHT)

    @property
    def running(self) -> bool:
        return bool(lib.fw_running(self._state))

    @property
    def failsafe(self) -> bool:
        return bool(lib.fw_failsafe(self._state))

    def counters(self) -> dict[str, int]:
        counters = ffi.new("fw_counters_t *")
        lib.fw_get_counters(self._state, counters)
        return {name: getattr(counters, name) for name in COUNTER_NAMES}
