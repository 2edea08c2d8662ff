"""Navigators by name: the built-in variants and users' plug-ins.

A navigator is any callable ``(perception, params, state, now_s) -> Decision``.

Built-ins (thesis 2.4-2.5, chapter 4):

    layered        every heuristic from params (obstacle_model, arbitration,
                   goal_distance_rule, speed_law); with the shipped defaults it is "thesis"
    thesis         the final recommended combination: pies + modified arbitration +
                   goal-distance rule + r*cos(theta_ref) speed (4.3.6, 4.4)
    closest_point  the same with the closest-point model (experiments 4-10)
    original       the approach of [6] as first implemented: circles, original
                   arbitration, no goal-distance rule, constant speed (2.4, 4.2)
    classical      the classical potential field: sum of forces (classical.py)

The named presets fix the four heuristics and take every number (gains, ranges,
limits, weight exponent) from params.  A name of the form ``package.module:function``
or ``path/to/file.py:function`` loads a user's navigator.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Callable

from .chase import chase
from .classical import classical
from .controller import Decision, NavigatorState, Variant, decide, decide_variant
from .escape import escape
from .hybrid import hybrid
from .field_walls import thesis_blind
from .vfh import vfh_plus
from .dwa import dwa
from .params import ControllerParams
from .perception import Perception
from .latency import with_latency_compensation
from .team_avoidance import with_team_avoidance

Navigator = Callable[[Perception, ControllerParams, NavigatorState, float], Decision]

_NAVIGATORS: dict[str, Navigator] = {}


class NavigatorError(ValueError):
    """A navigator name that cannot be resolved; the message says why."""


def register(name: str) -> Callable[[Navigator], Navigator]:
    """Decorator: make a navigator available to get_navigator(name)."""
    def add(navigator: Navigator) -> Navigator:
        if not callable(navigator):
            raise NavigatorError(f"navigator {name!r}: {navigator!r} is not callable")
        _NAVIGATORS[name] = navigator
        return navigator
    return add


def new_state() -> NavigatorState:
    """Fresh per-robot memory for any navigator (one per robot, kept by the caller)."""
    return NavigatorState()


def list_navigators() -> list[str]:
    return sorted(_NAVIGATORS)


def is_registered(name: str) -> bool:
    """Whether ``name`` is a registered navigator (never loads anything)."""
    return name in _NAVIGATORS


def get_navigator(name: str) -> Navigator:
    """A built-in or registered navigator by name, or a plug-in given as ``module:function``."""
    if name in _NAVIGATORS:
        return _NAVIGATORS[name]
    if ":" not in name:
        raise NavigatorError(f"unknown navigator {name!r} (built-in: {', '.join(list_navigators())}; "
                             f"or give a plug-in as package.module:function or file.py:function)")
    module_name, _, attribute = name.rpartition(":")
    module = _load_module(module_name, name)
    navigator = getattr(module, attribute, None)
    if navigator is None:
        raise NavigatorError(f"navigator {name!r}: {module_name} has no attribute {attribute!r}")
    if not callable(navigator):
        raise NavigatorError(f"navigator {name!r}: {attribute} is not callable")
    return navigator


def _load_module(module_name: str, full_name: str):
    if module_name.endswith(".py") or "/" in module_name or "\\" in module_name:
        path = Path(module_name)
        if not path.is_file():
            raise NavigatorError(f"navigator {full_name!r}: file {path} not found")
        unique = f"fieldnav_plugin_{abs(hash(str(path.resolve())))}"
        spec = importlib.util.spec_from_file_location(unique, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[unique] = module
        try:
            spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[unique]
            raise NavigatorError(f"navigator {full_name!r}: {path} failed to load: {exc!r}") from exc
        return module
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        raise NavigatorError(f"navigator {full_name!r}: module {module_name!r} not found ({exc.name})") from exc
    except Exception as exc:
        raise NavigatorError(f"navigator {full_name!r}: module {module_name!r} failed to import: {exc!r}") from exc


def _preset(variant: Variant) -> Navigator:
    def navigate(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
        return decide_variant(perception, params, state, now_s, variant)
    navigate.__name__ = variant.name
    navigate.__doc__ = f"Layered controller preset {variant.label}."
    return navigate


# The thesis's navigators see no field walls (field_walls.py: its chapter 4 rests on that);
# the layered ones avoid other robots by reciprocal velocity obstacles (team_avoidance.py),
# which keep a robot inside the field; alone on the field they decide exactly as before.
register("layered")(with_team_avoidance(thesis_blind(decide)))
register("thesis")(with_team_avoidance(thesis_blind(_preset(Variant("thesis", "pies", "modified", True, "distance_cos")))))
register("closest_point")(with_team_avoidance(thesis_blind(
    _preset(Variant("closest_point", "closest_point", "modified", True, "distance_cos")))))
register("original")(thesis_blind(_preset(Variant("original", "circles", "original", False, "constant"))))
register("classical")(classical)
register("escape")(with_team_avoidance(thesis_blind(escape)))   # trap detection and boundary following
register("chase")(with_team_avoidance(chase))     # to the ball, and push it to the target (chase.py)
register("vfh")(vfh_plus)   # VFH+ (Ulrich & Borenstein 1998), a baseline (vfh.py)
register("dwa")(dwa)   # the dynamic window approach (Fox, Burgard & Thrun 1997), a baseline (dwa.py)
register("hybrid")(with_latency_compensation(with_team_avoidance(hybrid)))   # A* sub-goals on the seen grid, followed with the thesis's layers (hybrid.py)
