"""The layered potential-field controller (thesis 2.4, with the modifications of 2.5).

One decision, top to bottom:

1. goal geometry: r = centre distance minus the goal radius, bearing beta_goal (3.3.2);
   stop when there is no goal or r is below the goal tolerance;
2. DTG layer: attractive force (2.2, 2.9) -> theta_DTG (2.15);
3. obstacle model picks one representative point in the sensor range (2.5.3);
4. OA layer: repulsive force (2.1) -> theta_OA (2.8);
5. arbitration: OA weight (2.17/2.18 or 2.5.1), goal-distance rule, theta_ref (2.16);
6. speed law -> V (2.23); motion control -> V_L, V_R (2.21-2.22).

Pure: the result depends only on the arguments.  ``state`` is the per-robot memory a
navigator may keep; this one only counts decisions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from fieldnav.core.messages import ControllerTrace

from . import arbitration, layers
from .motion_control import wheel_speeds
from .obstacle_models import OBSTACLE_MODELS
from .params import ControllerParams
from .perception import Perception, side_of
from .speed_laws import SPEED_LAWS, proximity_speed_cap

LEFT = 1.0   # tie-break side when goal or obstacle is exactly ahead/behind: CCW
TRACE_FIELDS = tuple(f for f in ControllerTrace.__struct_fields__ if f not in ("seq", "stamp_ns", "robot_id"))


@dataclass
class NavigatorState:
    """Per-robot memory kept between decisions by the service that calls a navigator."""

    decisions: int = 0
    last_decision_s: float | None = None
    # Free-form memory for plug-in navigators (e.g. a sub-goal, hysteresis on a side).
    memory: dict = field(default_factory=dict)
    # Work that serves the next decision, not this one (hybrid's grid and A* replans): the
    # planner service runs it after the command is out, so it is off the loop's latency;
    # otherwise the navigator runs it at the start of its next decision. Either way it
    # runs between the two decisions on the same inputs, so the commands are the same.
    deferred: list = field(default_factory=list)

    def run_deferred(self) -> None:
        while self.deferred:
            self.deferred.pop(0)()


@dataclass(frozen=True)
class Decision:
    vl_mm_s: float
    vr_mm_s: float
    ctrl: str      # "drive" | "stop"
    trace: dict    # exactly TRACE_FIELDS
    # Where the navigator wants to go, in the robot's frame (rad), when it knows better
    # than theta_ref, which saturates at 90 degrees (2.15): team avoidance's v_pref.
    wish_bearing_rad: float | None = None

    def trace_message(self, seq: int, stamp_ns: int, robot_id: int) -> ControllerTrace:
        return ControllerTrace(seq=seq, stamp_ns=stamp_ns, robot_id=robot_id, **self.trace)


@dataclass(frozen=True)
class Variant:
    """The heuristics one layered navigator uses (thesis 2.5)."""

    name: str
    obstacle_model: str
    arbitration: str
    goal_distance_rule: bool
    speed_law: str

    @classmethod
    def from_params(cls, params: ControllerParams, name: str = "layered") -> "Variant":
        return cls(name, params.obstacle_model, params.arbitration, params.goal_distance_rule, params.speed_law)

    @property
    def label(self) -> str:
        rule = "+goal_rule" if self.goal_distance_rule else ""
        return f"{self.name}({self.obstacle_model},{self.arbitration}{rule},{self.speed_law})"


def empty_trace(variant: str) -> dict:
    return {"variant": variant, "goal_fr": 0.0, "goal_ftheta": 0.0, "obs_fr": 0.0, "obs_ftheta": 0.0,
            "goal_dist_mm": 0.0, "obs_dist_mm": math.inf, "theta_dtg_rad": 0.0, "theta_oa_rad": 0.0,
            "weight_oa": 0.0, "weight_gtr": 1.0, "theta_ref_rad": 0.0, "v_mm_s": 0.0,
            "vl_mm_s": 0.0, "vr_mm_s": 0.0, "obs_point_mm": None}


def stop(trace: dict) -> Decision:
    trace.update(v_mm_s=0.0, vl_mm_s=0.0, vr_mm_s=0.0)
    return Decision(0.0, 0.0, "stop", trace)


def decide(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    """The layered controller with every heuristic chosen by ``params``."""
    return decide_variant(perception, params, state, now_s, Variant.from_params(params))


def decide_variant(perception: Perception, params: ControllerParams, state: NavigatorState,
                   now_s: float, variant: Variant) -> Decision:
    state.decisions += 1
    state.last_decision_s = now_s
    trace = empty_trace(variant.label)
    if perception.goal_xy_mm is None:
        return stop(trace)

    # 1. Goal geometry (3.3.2).
    centre_distance, goal_bearing = perception.goal_polar()
    r = centre_distance - perception.goal_radius_mm
    trace["goal_dist_mm"] = r
    goal_side = side_of(goal_bearing, LEFT)

    # 2. DTG layer (2.4.2).
    goal_fr, goal_ftheta = layers.goal_force(r, goal_bearing, params.attraction_b_per_mm2)
    theta_dtg = layers.dtg_heading_change(goal_fr, goal_ftheta, params.dtg_gain, goal_side)
    trace.update(goal_fr=goal_fr, goal_ftheta=goal_ftheta, theta_dtg_rad=theta_dtg)
    if r < params.goal_tolerance_mm:
        return stop(trace)

    # 3-5. Obstacle model, OA layer (2.4.1), arbitration (2.4.3, 2.5.1).
    weight_oa, theta_oa = 0.0, 0.0
    view = OBSTACLE_MODELS[variant.obstacle_model](perception, params, goal_side)
    if view is not None:
        obs_fr, obs_ftheta = layers.obstacle_force(view.distance_mm, view.bearing_rad, params.repulsion_a_mm2)
        theta_oa = layers.oa_heading_change(obs_fr, obs_ftheta, params.oa_gain, view.dead_ahead_side)
        if variant.arbitration == "original":
            weight_oa = arbitration.original_weight(view.bearing_rad)
        else:
            weight_oa = arbitration.modified_weight(view.bearing_rad, goal_bearing)
        # The proximity terms guard the body against the nearest point sensed, whatever point
        # the model steers by: the pie model's representative can lie far beyond a wall the
        # robot is sliding along.
        weight_oa = max(weight_oa, arbitration.proximity_floor(view.nearest_distance_mm, params.proximity_full_mm,
                                                               params.proximity_none_mm))
        goal_edge_distance = r - perception.robot_radius_mm
        if variant.goal_distance_rule and arbitration.goal_is_nearer(goal_edge_distance, view.nearest_distance_mm):
            weight_oa = 0.0
        trace.update(obs_fr=obs_fr, obs_ftheta=obs_ftheta, obs_dist_mm=view.distance_mm,
                     theta_oa_rad=theta_oa, obs_point_mm=list(view.point_xy_mm))
    theta_ref = arbitration.combine(theta_oa, theta_dtg, weight_oa, params.weight_exponent)

    # 6. Speed law (2.5.2) and motion control (2.4.4).
    v = SPEED_LAWS[variant.speed_law](r, theta_ref, params)
    if view is not None:
        v = min(v, proximity_speed_cap(view.nearest_distance_mm, params))
    vl, vr = wheel_speeds(v, theta_ref, params)
    trace.update(weight_oa=weight_oa, weight_gtr=1.0 - weight_oa, theta_ref_rad=theta_ref,
                 v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr)
    return Decision(vl, vr, "drive", trace)
