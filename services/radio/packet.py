"""Radio frame encoder, PC side of firmware/PROTOCOL.md (thesis 3.4).

A frame carries wheel-velocity commands for up to 11 robots on one 9600-baud,
half-duplex BiM link. The robot-side parser is firmware/src/protocol.c; both follow
PROTOCOL.md byte for byte.
"""
from __future__ import annotations

import functools
import math
from typing import Iterable, Sequence

from fieldnav._firmware import lib as _firmware

PREAMBLE = b"\x55\x55\x55\x55"   # 4 bytes = 4.2 ms at 9600 baud: > 3 ms for the data slicer
SYNC = b"\xff\xff"               # lets the receiving UART lock onto byte boundaries
START_BYTE = 0x01
HEADER_BYTES = 1                 # SEQ; the entry count follows from LEN
ENTRY_BYTES = 4                  # ADDR, CTRL, VL, VR
CHECK_BYTES = 3                  # CRC-24, high byte first
MAX_ROBOTS_PER_FRAME = 11
BITS_PER_SERIAL_BYTE = 10        # 8N1: start bit, 8 data bits, stop bit
DEFAULT_BAUD = 9600

# CTRL bits 1..0, whose codes the robot's header defines (enum proto_mode in
# firmware/include/protocol.h); PROTO_RESERVED is never sent.
CTRL_MODES = {"drive": _firmware.PROTO_DRIVE, "stop": _firmware.PROTO_STOP, "exit": _firmware.PROTO_EXIT}
CTRL_CM_PER_S = _firmware.PROTO_CTRL_CM_PER_S   # CTRL bit 7: VL and VR are in cm/s, else mm/s
VELOCITY_BYTE_LIMIT = 127        # ±127 in either unit; -128 is never sent

# The frame check, CRC-24/6.2 of Koopman's CRC tables (0xbd80de in his notation,
# 0x17b01bd in full): HD 6 up to 2026 data bits, so for every frame of 1..11 robots
# (PROTOCOL.md, "Frame check"). MSB first, no reflection, no final xor.
CRC24_POLY = 0x7B01BD
CRC24_INIT = 0xFFFFFF
CRC24_WIDTH = 24


def crc_table(width: int, poly: int) -> tuple[int, ...]:
    """The CRC of each byte value shifted into the top of a zero register (MSB-first CRC
    of this width and polynomial): the bitwise loop done once per byte value, so that a
    frame costs one lookup per byte."""
    top, mask = 1 << (width - 1), (1 << width) - 1
    table = []
    for byte in range(256):
        crc = byte << (width - 8)
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & mask if crc & top else (crc << 1) & mask
        table.append(crc)
    return tuple(table)


_CRC24_TABLE = crc_table(CRC24_WIDTH, CRC24_POLY)


def crc24(data: bytes) -> int:
    """The frame check of PROTOCOL.md over data (LEN and the body)."""
    crc, table = CRC24_INIT, _CRC24_TABLE
    for byte in data:
        crc = ((crc << 8) & 0xFFFFFF) ^ table[(crc >> 16) ^ byte]
    return crc


def _round_half_away(value: float) -> int:
    return int(math.copysign(math.floor(abs(value) + 0.5), value))


# The largest speed a frame carries: VELOCITY_BYTE_LIMIT in cm/s. messages.py bounds
# WheelCommand by the same figure (tests/test_bad_values.py pins the two together).
SPEED_LIMIT_MM_S = VELOCITY_BYTE_LIMIT * 10.0


def check_velocities(vl_mm_s: float, vr_mm_s: float) -> None:
    """ValueError unless both speeds are finite and within ±SPEED_LIMIT_MM_S: a command
    the link cannot carry is refused, never saturated into full speed."""
    for name, value in (("vl_mm_s", vl_mm_s), ("vr_mm_s", vr_mm_s)):
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"radio command: {name} must be a finite number, got {value!r}")
        if abs(value) > SPEED_LIMIT_MM_S:
            raise ValueError(f"radio command: {name} = {value:g} mm/s is beyond the link's "
                             f"±{SPEED_LIMIT_MM_S:g} mm/s")


def encode_velocities(vl_mm_s: float, vr_mm_s: float) -> tuple[int, int, int]:
    """(unit flag, VL, VR) as sent: mm/s when both fit in ±127 mm/s, else cm/s.
    Speeds beyond ±SPEED_LIMIT_MM_S or not finite raise ValueError (check_velocities)."""
    check_velocities(vl_mm_s, vr_mm_s)
    vl, vr = _round_half_away(vl_mm_s), _round_half_away(vr_mm_s)
    if abs(vl) <= VELOCITY_BYTE_LIMIT and abs(vr) <= VELOCITY_BYTE_LIMIT:
        return 0, vl, vr
    return CTRL_CM_PER_S, _round_half_away(vl_mm_s / 10.0), _round_half_away(vr_mm_s / 10.0)


@functools.lru_cache(maxsize=64)
def _entry(robot_id: int, vl_mm_s: float, vr_mm_s: float, ctrl: str) -> bytes:
    """One robot's 4 bytes; kept for the few latest commands, which the radio repeats."""
    if not isinstance(robot_id, int) or not 0 <= robot_id <= 255:
        raise ValueError(f"radio command: robot_id must be an integer 0..255, got {robot_id!r}")
    if ctrl not in CTRL_MODES:
        raise ValueError(f"radio command for robot {robot_id}: ctrl must be one of "
                         f"{sorted(CTRL_MODES)}, got {ctrl!r}")
    unit, vl, vr = encode_velocities(vl_mm_s, vr_mm_s)
    return bytes((robot_id, CTRL_MODES[ctrl] | unit, vl & 0xFF, vr & 0xFF))


_FRAME_START = PREAMBLE + SYNC + bytes((START_BYTE,))   # what every frame starts with, before LEN


def encode_frame(commands: Sequence[tuple[int, float, float, str]], seq: int) -> bytes:
    """One frame on the air for (robot_id, vl_mm_s, vr_mm_s, ctrl) commands.

    seq is the link's frame counter; only its low 8 bits are sent, so a caller may
    simply count up.
    """
    commands = list(commands)
    if not 1 <= len(commands) <= MAX_ROBOTS_PER_FRAME:
        raise ValueError(f"radio frame: needs 1..{MAX_ROBOTS_PER_FRAME} commands, got {len(commands)}")
    if len(commands) > 1:
        ids = [command[0] for command in commands]
        if len(set(ids)) != len(ids):
            raise ValueError(f"radio frame: robot ids must be unique in a frame, got {ids}")
    if not isinstance(seq, int) or seq < 0:
        raise ValueError(f"radio frame: seq must be a non-negative integer, got {seq!r}")
    entries = b"".join([_entry(*command) for command in commands])
    checked = bytes((1 + len(entries), seq & 0xFF)) + entries     # LEN counts SEQ and the entries
    return _FRAME_START + checked + crc24(checked).to_bytes(CHECK_BYTES, "big")


# Where the first robot entry starts in a frame: preamble, sync, start byte, LEN, SEQ.
FIRST_ENTRY_AT = len(PREAMBLE) + len(SYNC) + 1 + 1 + 1


def frame_bytes(n_robots: int) -> int:
    """Bytes on the air for one frame addressing n_robots (PROTOCOL.md, link budget)."""
    if not 1 <= n_robots <= MAX_ROBOTS_PER_FRAME:
        raise ValueError(f"radio frame: n_robots must be 1..{MAX_ROBOTS_PER_FRAME}, got {n_robots}")
    length_byte = 1
    return (len(PREAMBLE) + len(SYNC) + 1 + length_byte
            + HEADER_BYTES + ENTRY_BYTES * n_robots + CHECK_BYTES)


def max_update_hz(n_robots: int, baud: int = DEFAULT_BAUD) -> float:
    """Highest frame rate the link carries back to back (8N1 framing, no gaps)."""
    return baud / BITS_PER_SERIAL_BYTE / frame_bytes(n_robots)


def link_budget_rows(robot_counts: Iterable[int] = (1, 3, 5, 11), baud: int = DEFAULT_BAUD):
    """(robots, bytes per frame, ms on air, highest update Hz) rows of PROTOCOL.md's table."""
    rows = []
    for n in robot_counts:
        size = frame_bytes(n)
        rows.append((n, size, 1000.0 * size * BITS_PER_SERIAL_BYTE / baud, max_update_hz(n, baud)))
    return rows


def to_hex(data: bytes) -> str:
    return " ".join(f"{byte:02X}" for byte in data)
