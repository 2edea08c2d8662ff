"""DC motor, gearbox and wheel, advanced in closed form one firmware tick at a time.

Model (per wheel, wheel-side quantities; thesis 2.4.5: static and dynamic friction
are why the wheel loop needs integral action):

    armature voltage     V = duty · V_supply                      (PWM average)
    armature current     i = (V − K_e·G·ω) / R                    (inductance neglected:
                                                                   L/R ≈ 0.1 ms ≪ 10 ms tick)
    wheel                J·dω/dt = G·K_t·i − b·ω − τ_c·sgn(ω)     (while turning)
    at rest              stays at rest while |G·K_t·V/R| ≤ τ_s     (static friction)

While the wheel turns one way this is linear, J·dω/dt = a·V − B·ω − s·τ_c with
a = G·K_t/R and B = b + G²·K_t·K_e/R, so over a tick of constant duty

    ω(t) = ω∞ + (ω0 − ω∞)·e^(−t/T),   ω∞ = (a·V − s·τ_c)/B,   T = J/B,
    θ(t) = θ0 + ω∞·t + (ω0 − ω∞)·T·(1 − e^(−t/T)),

exact, unconditionally stable and cheap (e^(−dt/T) is computed once). A tick in which
the wheel would pass through zero is split at the crossing, t* = T·ln((ω0 − ω∞)/(−ω∞)),
and the static-friction test decides what happens for the rest of it.

J is the wheel's own inertia plus the rotor's through the gearbox plus half the robot's
mass at the wheel radius (each wheel carries half the robot; the coupling through the
robot's rotational inertia is neglected).

EmulatedRobot's tick runs this arithmetic in C (firmware/host/plant.c, fed by
WheelDrive.c_fields), operation for operation; tests/test_robot_emu.py holds the two to
the bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class MotorParams:
    """One drive: a small DC motor with gearbox, as on the EyeBot (thesis 3.5)."""

    supply_v: float = 7.2                 # battery voltage at 100 % duty, V
    armature_resistance_ohm: float = 2.0
    torque_constant_nm_per_a: float = 0.0066   # K_t; equal to K_e in SI units
    back_emf_v_s_per_rad: float = 0.0066       # K_e, at the motor shaft
    gear_ratio: float = 40.0              # motor turns per wheel turn
    rotor_inertia_kg_m2: float = 1.0e-7
    wheel_inertia_kg_m2: float = 2.0e-6
    viscous_nm_s_per_rad: float = 0.002   # b, wheel side (bearings, gearbox oil)
    coulomb_nm: float = 0.025             # τ_c, kinetic friction torque at the wheel
    static_nm: float = 0.04               # τ_s, breakaway torque at the wheel (≥ τ_c)

    def __post_init__(self) -> None:
        for name in ("supply_v", "armature_resistance_ohm", "torque_constant_nm_per_a",
                     "back_emf_v_s_per_rad", "gear_ratio"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MotorParams: {name} must be positive, got {getattr(self, name)!r}")
        if not 0 <= self.coulomb_nm <= self.static_nm:
            raise ValueError(f"MotorParams: need 0 <= coulomb_nm <= static_nm, got "
                             f"{self.coulomb_nm!r} and {self.static_nm!r}")


class WheelDrive:
    """State of one motor-driven wheel: angle (rad) and speed (rad/s), wheel side."""

    __slots__ = ("angle_rad", "speed_rad_s", "_volts_per_pct", "_gain", "_damping",
                 "_time_constant_s", "_coulomb", "_static", "_dt_s", "_decay", "_settle_s")

    def __init__(self, params: MotorParams, load_inertia_kg_m2: float, dt_s: float) -> None:
        inertia = (params.wheel_inertia_kg_m2 + load_inertia_kg_m2
                   + params.rotor_inertia_kg_m2 * params.gear_ratio ** 2)
        self._volts_per_pct = params.supply_v / 100.0
        # a = G·K_t/R (N·m per V) and B = b + G²·K_t·K_e/R (N·m·s/rad), see module doc.
        self._gain = params.gear_ratio * params.torque_constant_nm_per_a / params.armature_resistance_ohm
        self._damping = (params.viscous_nm_s_per_rad + params.gear_ratio ** 2
                         * params.torque_constant_nm_per_a * params.back_emf_v_s_per_rad
                         / params.armature_resistance_ohm)
        self._time_constant_s = inertia / self._damping
        self._coulomb = params.coulomb_nm
        self._static = params.static_nm
        self._dt_s = dt_s
        self._decay = math.exp(-dt_s / self._time_constant_s)
        self._settle_s = self._time_constant_s * (1.0 - self._decay)
        self.angle_rad = 0.0
        self.speed_rad_s = 0.0

    @property
    def time_constant_s(self) -> float:
        return self._time_constant_s

    def c_fields(self) -> dict[str, float]:
        """State and model constants by the field names of plant_wheel_t (firmware/include/
        plant.h), whose C tick does advance()'s arithmetic for the emulated robot."""
        return {"angle_rad": self.angle_rad, "speed_rad_s": self.speed_rad_s,
                "volts_per_pct": self._volts_per_pct, "gain": self._gain, "damping": self._damping,
                "time_constant_s": self._time_constant_s, "coulomb_nm": self._coulomb,
                "static_nm": self._static, "dt_s": self._dt_s, "decay": self._decay, "settle_s": self._settle_s}

    def advance(self, duty_pct: float) -> float:
        """Advance one tick at constant duty; returns the wheel's turn in rad."""
        drive = self._gain * duty_pct * self._volts_per_pct
        w0 = self.speed_rad_s
        if w0 == 0.0:
            return self._from_rest(drive, self._dt_s, self._decay, self._settle_s)
        friction = self._coulomb if w0 > 0.0 else -self._coulomb
        w_inf = (drive - friction) / self._damping
        if (w_inf > 0.0) == (w0 > 0.0) and w_inf != 0.0:
            # No zero crossing possible: the whole tick is one exponential.
            self.speed_rad_s = w_inf + (w0 - w_inf) * self._decay
            turn = w_inf * self._dt_s + (w0 - w_inf) * self._settle_s
            self.angle_rad += turn
            return turn
        # Decelerating towards (and maybe through) zero.
        t_zero = self._time_constant_s * math.log((w0 - w_inf) / -w_inf) if w_inf != 0.0 else math.inf
        if t_zero >= self._dt_s:
            self.speed_rad_s = w_inf + (w0 - w_inf) * self._decay
            turn = w_inf * self._dt_s + (w0 - w_inf) * self._settle_s
            self.angle_rad += turn
            return turn
        decay = math.exp(-t_zero / self._time_constant_s)
        turn = w_inf * t_zero + (w0 - w_inf) * self._time_constant_s * (1.0 - decay)
        self.angle_rad += turn
        self.speed_rad_s = 0.0
        rest_s = self._dt_s - t_zero
        rest_decay = math.exp(-rest_s / self._time_constant_s)
        return turn + self._from_rest(drive, rest_s, rest_decay,
                                      self._time_constant_s * (1.0 - rest_decay))

    def _from_rest(self, drive: float, dt_s: float, decay: float, settle_s: float) -> float:
        if abs(drive) <= self._static:
            return 0.0
        # Breaking away: kinetic friction opposes the new direction, and |drive| > τ_s ≥ τ_c
        # keeps ω∞ on the drive's side, so no second crossing in this tick.
        w_inf = (drive - math.copysign(self._coulomb, drive)) / self._damping
        self.speed_rad_s = w_inf * (1.0 - decay)
        turn = w_inf * (dt_s - settle_s)
        self.angle_rad += turn
        return turn
