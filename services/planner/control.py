"""The planner's control plane, pure: live parameter changes, operator goals, halts.

A ``ParamsChange`` is validated as a whole and applied all at once or not at all
(the thesis changed parameters "online and see the result immediately", 3.6.1.2);
``PlannerSettings`` is immutable, so the service swaps one reference and a frame
never sees half a change. What a remote change may not do:

- name a parameter that does not exist, or give one a value of the wrong type or out
  of range (the same validation as a params file, services/planner/params.py);
- raise a wheel limit beyond the robot's configuration: ``wheel_max_mm_s`` above the
  value the planner started with (its params file: what the robot was set up for, never
  above what the radio can carry, ``LINK_WHEEL_LIMIT_MM_S``), or ``max_speed_mm_s``
  above the wheel limit (a robot cannot drive faster than its wheels turn);
- change the robot's geometry (``wheel_base_mm``): that is a fact of the robot, set in
  the params file;
- load code: a navigator is chosen remotely only among the registered names
  (services/planner/registry.py); ``module:function`` and file plug-ins come only from
  the planner's own command line or topology, so ``builtins:print`` is refused, not
  imported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fieldnav.core.control import GOAL_LIMIT_MM
from fieldnav.core.messages import GoalRequest, ParamsAnswer
from fieldnav.services.planner.params import FIELD_NAMES, ControllerParams, ParamsError, changed
from fieldnav.services.planner.registry import Navigator, get_navigator, is_registered, list_navigators
from fieldnav.services.radio.packet import VELOCITY_BYTE_LIMIT

SERVICE = "planner"
SOURCE = "params/planner"
NAVIGATOR_KEY = "navigator"
# The radio's velocity byte: ±127 in mm/s, or in cm/s above that (services/radio/packet.py).
LINK_WHEEL_LIMIT_MM_S = VELOCITY_BYTE_LIMIT * 10.0
ROBOT_FIXED = ("wheel_base_mm",)


class ChangeRefused(ValueError):
    """A parameter change that is not applied; the message names the parameter."""


@dataclass(frozen=True)
class PlannerSettings:
    params: ControllerParams
    navigator_name: str
    navigator: Navigator

    def values(self) -> dict:
        return {**self.params.as_dict(), NAVIGATOR_KEY: self.navigator_name}


def robot_wheel_limit_mm_s(startup: ControllerParams) -> float:
    """The fastest wheel reference a remote change may allow: the start-up configuration's."""
    return min(startup.wheel_max_mm_s, LINK_WHEEL_LIMIT_MM_S)


def apply_change(settings: PlannerSettings, values: dict, wheel_limit_mm_s: float) -> PlannerSettings:
    """The settings with ``values`` applied as a whole; ChangeRefused naming the parameter if not."""
    values = dict(values)
    unknown = sorted(set(values) - set(FIELD_NAMES) - {NAVIGATOR_KEY})
    if unknown:
        raise ChangeRefused(f"{SOURCE}: unknown parameter{'s' if len(unknown) > 1 else ''} "
                            f"{', '.join(unknown)} (see fieldnav/data/controller.toml; or navigator)")
    for name in ROBOT_FIXED:
        if name in values and values[name] != getattr(settings.params, name):
            raise ChangeRefused(f"{SOURCE}: {name}: the robot's geometry, set only in the planner's params file")
    navigator_name, navigator = settings.navigator_name, settings.navigator
    if NAVIGATOR_KEY in values:
        navigator_name = values.pop(NAVIGATOR_KEY)
        if not isinstance(navigator_name, str) or not is_registered(navigator_name):
            raise ChangeRefused(f"{SOURCE}: navigator: {navigator_name!r} is not a registered navigator "
                                f"(registered: {', '.join(list_navigators())}); plug-ins are chosen only "
                                f"on the planner's command line or topology")
        navigator = get_navigator(navigator_name)
    try:
        params = changed(settings.params, values, SOURCE) if values else settings.params
    except ParamsError as exc:
        raise ChangeRefused(str(exc)) from None
    if params.wheel_max_mm_s > wheel_limit_mm_s:
        raise ChangeRefused(f"{SOURCE}: wheel_max_mm_s: {params.wheel_max_mm_s:g} is beyond the robot's "
                            f"configured limit of {wheel_limit_mm_s:g} mm/s")
    if params.max_speed_mm_s > params.wheel_max_mm_s:
        raise ChangeRefused(f"{SOURCE}: max_speed_mm_s: {params.max_speed_mm_s:g} is beyond the wheel limit "
                            f"wheel_max_mm_s = {params.wheel_max_mm_s:g} mm/s")
    return PlannerSettings(params, navigator_name, navigator)


def answer_change(settings: PlannerSettings, seq: int, values: dict, wheel_limit_mm_s: float,
                  now_ns: int) -> tuple[PlannerSettings, ParamsAnswer]:
    """(settings now in force, the answer to send) for one ParamsChange."""
    try:
        new = apply_change(settings, values, wheel_limit_mm_s)
    except ChangeRefused as exc:
        return settings, ParamsAnswer(seq=seq, stamp_ns=now_ns, service=SERVICE, applied=False,
                                      reason=str(exc), values=settings.values())
    return new, ParamsAnswer(seq=seq, stamp_ns=now_ns, service=SERVICE, applied=True, values=new.values())


def goal_problem(request: GoalRequest, key_robot_id: int, robot_ids: tuple[int, ...],
                 field_size_mm: tuple[float, float] | None = None) -> str | None:
    """Why a goal request is refused, or None when it is taken (a goal off the known field is refused)."""
    if request.robot_id != key_robot_id:
        return f"robot_id {request.robot_id} does not match the key"
    if request.robot_id not in robot_ids:
        return f"robot {request.robot_id} is not driven by this planner"
    for name in ("x_mm", "y_mm"):
        value = getattr(request, name)
        if not math.isfinite(value) or abs(value) > GOAL_LIMIT_MM:
            return f"{name} {value:g} is outside ±{GOAL_LIMIT_MM:g} mm"
    return field_goal_problem(field_size_mm, request.x_mm, request.y_mm)


def field_goal_problem(field_size_mm: tuple[float, float] | None, x_mm: float, y_mm: float) -> str | None:
    """Why a goal off the field is refused (the field's edges are walls: field_walls.py), or None."""
    if field_size_mm is None or (abs(x_mm) <= field_size_mm[0] / 2 and abs(y_mm) <= field_size_mm[1] / 2):
        return None
    return (f"goal ({x_mm:g}, {y_mm:g}) mm is off the field "
            f"({field_size_mm[0]:g} x {field_size_mm[1]:g} mm, centred on the origin)")
