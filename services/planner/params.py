"""The controller's parameters: the thesis's control dialog (figure 3.28) as a typed record.

The shipped defaults live in fieldnav/data/controller.toml (one source of truth); a
user's file overrides any subset of them.  ``params.replace(**overrides)`` is the live
tuning path (the thesis changed these "online and see the result immediately", 3.6.1.2)
and goes through the same validation as a file, so a bad value is refused with a
message naming the field.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import fieldnav
from fieldnav.core.tomlfields import FieldError, Table, load_toml

from .obstacle_models import OBSTACLE_MODELS
from .speed_laws import SPEED_LAWS

DEFAULT_PARAMS_PATH = Path(fieldnav.__file__).resolve().parent / "data" / "controller.toml"

ARBITRATIONS = ("original", "modified")


class ParamsError(FieldError):
    """A bad controller parameter: ``source: field: problem``."""


@dataclass(frozen=True)
class ControllerParams:
    # Variant parts (thesis 2.5): which heuristics the layered controller uses.
    obstacle_model: str          # circles | closest_point | pies (2.5.3)
    arbitration: str             # original (2.17-2.18) | modified (2.5.1)
    goal_distance_rule: bool     # OA weight 0 when the goal is nearer than the obstacle (2.5.1)
    weight_exponent: float       # p in theta_ref = OA^p theta_OA + GTr^p theta_DTG (2.16)
    speed_law: str               # constant | distance | distance_cos (2.4.4, 2.5.2)
    # Forces (2.1, 2.2); they cancel out of the layered heading laws but not out of the
    # classical resultant, and they scale the traced force components.
    repulsion_a_mm2: float       # A: |F_obs| = A / d^2, d in mm
    attraction_b_per_mm2: float  # B: |F_goal| = B * r^2, r in mm
    # Force controllers of the OA and DTG layers (2.7, 2.14), dimensionless.
    oa_gain: float
    dtg_gain: float
    # Motion control (2.21, 2.23).
    speed_gain_per_s: float      # K_pr: V = K_pr * r  (mm/s per mm)
    turn_gain_per_s: float       # K_ptheta: u_theta = K_ptheta * theta_ref (rad/s per rad)
    theta_ref_saturation_deg: float  # |theta_ref| clamp inside cos() of the speed law (2.23)
    min_speed_mm_s: float        # V never drops below this while driving (2.5.2)
    max_speed_mm_s: float        # V never exceeds this (4.1: "below 13 cm/s")
    wheel_max_mm_s: float        # each wheel reference is kept within ±this
    wheel_base_mm: float         # L, the interwheel distance (2.3.1)
    goal_tolerance_mm: float     # stop when the goal distance r falls below this
    # Sensor range (2.3.2): a sector ahead of the robot.
    sensor_range_mm: float       # from the robot's centre
    sensor_half_angle_deg: float  # 90 gives the thesis's half-disc
    pie_width_deg: float         # sector width of the pie model (2.5.3: "10-15 degrees")
    # Proximity (4.2.2: OA's output "will be large due to small distance"; 2.5.2: "when
    # robot is close to an obstacle, slowing it down will let it safely avoid the
    # obstacle"): the distance that the layer laws lose, given back to arbitration and speed.
    proximity_full_mm: float     # OA weight is at least 1 at this obstacle distance (edge to point) ...
    proximity_none_mm: float     # ... falling linearly to 0 here; 0 switches the floor off
    slowdown_stop_mm: float      # the speed cap is V_min at this obstacle distance ...
    slowdown_full_mm: float      # ... rising linearly to V_max here; 0 switches the cap off
    # Latency compensation (latency.py; hybrid only): decide on the pose predicted to when the
    # command acts, the frame's age plus command_delay_ms ahead.
    compensate_latency: bool
    command_delay_ms: float      # planner to wheels: the radio frame and the firmware's next tick

    @property
    def sensor_half_angle_rad(self) -> float:
        return math.radians(self.sensor_half_angle_deg)

    @property
    def pie_width_rad(self) -> float:
        return math.radians(self.pie_width_deg)

    @property
    def theta_ref_saturation_rad(self) -> float:
        return math.radians(self.theta_ref_saturation_deg)

    def replace(self, **overrides) -> "ControllerParams":
        """A copy with some fields changed; unknown names and bad values raise ParamsError."""
        merged = {**dataclasses.asdict(self), **overrides}
        return _params_from_table(Table(merged, "params.replace", error=ParamsError))

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _params_from_table(t: Table) -> ControllerParams:
    t.check_known({f.name for f in dataclasses.fields(ControllerParams)})
    p = ControllerParams(
        obstacle_model=t.string("obstacle_model", choices=tuple(OBSTACLE_MODELS)),
        arbitration=t.string("arbitration", choices=ARBITRATIONS),
        goal_distance_rule=t.boolean("goal_distance_rule"),
        weight_exponent=t.number("weight_exponent", positive=True, max=10.0),
        speed_law=t.string("speed_law", choices=tuple(SPEED_LAWS)),
        repulsion_a_mm2=t.number("repulsion_a_mm2", positive=True),
        attraction_b_per_mm2=t.number("attraction_b_per_mm2", positive=True),
        oa_gain=t.number("oa_gain", positive=True),
        dtg_gain=t.number("dtg_gain", positive=True),
        speed_gain_per_s=t.number("speed_gain_per_s", positive=True),
        turn_gain_per_s=t.number("turn_gain_per_s", min=0.0),
        theta_ref_saturation_deg=t.number("theta_ref_saturation_deg", min=0.0, max=89.0),
        min_speed_mm_s=t.number("min_speed_mm_s", min=0.0),
        max_speed_mm_s=t.number("max_speed_mm_s", positive=True),
        wheel_max_mm_s=t.number("wheel_max_mm_s", positive=True),
        wheel_base_mm=t.number("wheel_base_mm", positive=True),
        goal_tolerance_mm=t.number("goal_tolerance_mm", min=0.0),
        sensor_range_mm=t.number("sensor_range_mm", positive=True),
        sensor_half_angle_deg=t.number("sensor_half_angle_deg", positive=True, max=180.0),
        pie_width_deg=t.number("pie_width_deg", min=1.0, max=180.0),
        proximity_full_mm=t.number("proximity_full_mm", min=0.0),
        proximity_none_mm=t.number("proximity_none_mm", min=0.0),
        slowdown_stop_mm=t.number("slowdown_stop_mm", min=0.0),
        slowdown_full_mm=t.number("slowdown_full_mm", min=0.0),
        compensate_latency=t.boolean("compensate_latency"),
        command_delay_ms=t.number("command_delay_ms", min=0.0, max=1000.0),
    )
    if p.proximity_none_mm and p.proximity_none_mm <= p.proximity_full_mm:
        raise t.fail("proximity_none_mm", f"must be > proximity_full_mm ({p.proximity_full_mm:g}) or 0, "
                                          f"got {p.proximity_none_mm:g}")
    if p.slowdown_full_mm and p.slowdown_full_mm <= p.slowdown_stop_mm:
        raise t.fail("slowdown_full_mm", f"must be > slowdown_stop_mm ({p.slowdown_stop_mm:g}) or 0, "
                                         f"got {p.slowdown_full_mm:g}")
    if p.min_speed_mm_s > p.max_speed_mm_s:
        raise t.fail("min_speed_mm_s", f"must be <= max_speed_mm_s ({p.max_speed_mm_s:g}), got {p.min_speed_mm_s:g}")
    return p


@functools.lru_cache(maxsize=1)
def _shipped_defaults() -> ControllerParams:
    return _params_from_table(Table(load_toml(DEFAULT_PARAMS_PATH, ParamsError), str(DEFAULT_PARAMS_PATH),
                                    error=ParamsError))


def load_params(path: str | Path | None = None) -> ControllerParams:
    """The shipped defaults, with the fields of ``path`` (if given) laid over them."""
    defaults = _shipped_defaults()
    if path is None:
        return defaults
    data = load_toml(path, ParamsError)
    return _params_from_table(Table({**defaults.as_dict(), **data}, str(path), error=ParamsError))


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ControllerParams))


def changed(params: ControllerParams, overrides: dict, source: str) -> ControllerParams:
    """``params`` with ``overrides`` laid over it, validated as a whole like a file; a bad
    value raises ParamsError as ``source: field: problem``."""
    return _params_from_table(Table({**params.as_dict(), **overrides}, source, error=ParamsError))
