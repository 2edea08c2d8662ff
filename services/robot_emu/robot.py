"""An emulated robot: the real firmware C code driving modelled motors and wheels.

Each 10 ms firmware tick (thesis 3.5: a timer interrupt runs the PI loop every 10 ms):
the firmware reads the encoder counts and the clock through its host HAL and sets
the motor duties; then each wheel is advanced in closed form at that duty for 10 ms
(motor.py), and the body moves along the arc the wheels traced (kinematics.py).
Radio bytes given to feed() reach the firmware's parser at the current emulated time.

The tick runs as one C call (firmware/host/plant.c: the firmware's tick, then motor.py's
and kinematics.py's arithmetic operation for operation), since the lockstep runner asks
for it 100 times a simulated second per robot; the robot's state lives in its C struct.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable

from fieldnav.core.body import WHEEL_BASE_MM
from fieldnav.services.robot_emu.firmware import TICK_MS, Firmware, ffi, lib
from fieldnav.services.robot_emu.motor import MotorParams, WheelDrive

TICK_S = TICK_MS / 1000.0
# Fraction of a tick below which step() treats a remainder as rounding, not time.
_TICK_ROUNDING = 1e-9


@dataclass(frozen=True)
class RobotParams:
    """The emulated EyeBot (thesis 3.5): geometry, drive, encoders and firmware settings."""

    wheel_base_mm: float = WHEEL_BASE_MM  # L, distance between the wheels (thesis 2.3.1)
    wheel_radius_mm: float = 25.0
    mass_kg: float = 0.8
    encoder_counts_per_rev: int = 3000    # counts per wheel turn (quadrature, after the gearbox)
    motor: MotorParams = field(default_factory=MotorParams)
    # Firmware settings, passed to its C configuration (firmware/include/firmware.h).
    kp_pct_per_mm_s: float = 0.06         # duty % per mm/s of wheel-speed error
    ki_pct_per_mm: float = 3.0            # duty % per mm/s of error per second
    cmd_timeout_ms: int = 250             # FW_CMD_TIMEOUT_MS: failsafe after this silence

    def __post_init__(self) -> None:
        for name in ("wheel_base_mm", "wheel_radius_mm", "mass_kg", "encoder_counts_per_rev",
                     "cmd_timeout_ms"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RobotParams: {name} must be positive, got {getattr(self, name)!r}")

    @property
    def mm_per_count(self) -> float:
        return 2.0 * math.pi * self.wheel_radius_mm / self.encoder_counts_per_rev


class EmulatedRobot:
    """Ground truth and firmware of one emulated robot, advanced in 10 ms ticks."""

    def __init__(self, robot_id: int, x_mm: float = 0.0, y_mm: float = 0.0, theta_rad: float = 0.0,
                 params: RobotParams | None = None) -> None:
        self.robot_id = robot_id
        self.params = params = params or RobotParams()
        self.firmware = Firmware(robot_id, params.cmd_timeout_ms,
                                 kp_pct_per_mm_s=params.kp_pct_per_mm_s,
                                 ki_pct_per_mm=params.ki_pct_per_mm,
                                 mm_per_count=params.mm_per_count)
        radius_m = params.wheel_radius_mm / 1000.0
        half_mass_inertia = 0.5 * params.mass_kg * radius_m ** 2
        self._plant = plant = ffi.new("plant_t *")
        for wheel in (plant.left, plant.right):
            for name, value in WheelDrive(params.motor, half_mass_inertia, TICK_S).c_fields().items():
                setattr(wheel, name, value)
        plant.x_mm, plant.y_mm, plant.theta_rad = float(x_mm), float(y_mm), float(theta_rad)
        plant.wheel_radius_mm = self._radius_mm = params.wheel_radius_mm
        plant.wheel_base_mm = params.wheel_base_mm
        plant.counts_per_rad = params.encoder_counts_per_rev / (2.0 * math.pi)
        plant.measured_left_mm_s, plant.measured_right_mm_s = self.firmware.measured_mm_s()
        self._remainder_s = 0.0
        # The tick, called straight: it runs 100 times a simulated second.
        self._plant_tick, self._fw_state = lib.plant_tick, self.firmware.host_tick()[1]

    # -- inputs -------------------------------------------------------------------
    def feed(self, data: bytes) -> None:
        """Radio bytes arriving now (at time_s)."""
        self.firmware.set_clock_ms(self._plant.ticks * TICK_MS)
        self.firmware.rx(data)

    def step(self, dt_s: float) -> int:
        """Advance by dt_s in whole firmware ticks, keeping the remainder; returns ticks run."""
        if dt_s < 0:
            raise ValueError(f"EmulatedRobot.step: dt_s must be >= 0, got {dt_s!r}")
        total = self._remainder_s + dt_s
        n = int(total / TICK_S + _TICK_ROUNDING)
        self._remainder_s = max(0.0, total - n * TICK_S)
        for _ in range(n):
            self.tick()
        return n

    def tick(self) -> None:
        """One firmware tick (TICK_S), whatever remainder step() keeps: the encoders count
        whole steps of the wheel angles (quantisation), the firmware sets the duties, the
        wheels turn and the body moves (plant.c)."""
        self._plant_tick(self._plant, self._fw_state)

    def ticker(self) -> Callable[[], None]:
        """tick, as a callable that goes straight to the C call (no Python frame in between):
        for a loop that ticks every robot 100 times a simulated second."""
        return functools.partial(self._plant_tick, self._plant, self._fw_state)

    # -- ground truth and firmware state -------------------------------------------
    @property
    def x_mm(self) -> float:
        return self._plant.x_mm

    @x_mm.setter
    def x_mm(self, value: float) -> None:
        self._plant.x_mm = value

    @property
    def y_mm(self) -> float:
        return self._plant.y_mm

    @y_mm.setter
    def y_mm(self, value: float) -> None:
        self._plant.y_mm = value

    @property
    def theta_rad(self) -> float:
        return self._plant.theta_rad

    @theta_rad.setter
    def theta_rad(self, value: float) -> None:
        self._plant.theta_rad = value

    @property
    def duty_pct(self) -> tuple[int, int]:
        """(left, right) duty % the firmware set in the last tick."""
        return self._plant.duty_left_pct, self._plant.duty_right_pct

    @property
    def time_s(self) -> float:
        """Emulated time of the current state (whole ticks; the remainder is pending)."""
        return self._plant.ticks * TICK_S

    @property
    def vl_mm_s(self) -> float:
        """Left wheel speed as the firmware measured it from the encoder, last tick."""
        return self.firmware.measured_mm_s()[0]

    @property
    def vr_mm_s(self) -> float:
        return self.firmware.measured_mm_s()[1]

    def measured_wheels_mm_s(self) -> tuple[float, float]:
        """(left, right) wheel speeds as the firmware measured them in the last tick."""
        return self._plant.measured_left_mm_s, self._plant.measured_right_mm_s

    @property
    def true_vl_mm_s(self) -> float:
        return self._plant.left.speed_rad_s * self._radius_mm

    @property
    def true_vr_mm_s(self) -> float:
        return self._plant.right.speed_rad_s * self._radius_mm

    @property
    def ref_vl_mm_s(self) -> float:
        return self.firmware.ref_mm_s()[0]

    @property
    def ref_vr_mm_s(self) -> float:
        return self.firmware.ref_mm_s()[1]

    @property
    def failsafe(self) -> bool:
        return self.firmware.failsafe

    @property
    def running(self) -> bool:
        return self.firmware.running

    def counters(self) -> dict[str, int]:
        return self.firmware.counters()

    def pose(self) -> tuple[float, float, float]:
        return self.x_mm, self.y_mm, self.theta_rad
