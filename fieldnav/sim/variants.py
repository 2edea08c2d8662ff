"""Named controller variants: a navigator plus parameter overrides.

The thesis's experiments each ran one combination of heuristics; a variant names
that combination so that a scene file, the scenario runner and the report can ask
for it by name. Any registered navigator name (or ``module:function`` plug-in) is
also accepted, with the packaged parameters.
"""
from __future__ import annotations

from fieldnav.services.planner.params import ControllerParams, load_params
from fieldnav.services.planner.registry import NavigatorError, get_navigator, list_navigators

# The variant of a scene that names none (``[extra] variant``): the planner's default navigator.
# The thesis's experiments each name their own (the faithful variant).
DEFAULT_VARIANT = "hybrid"

# name -> (navigator, parameter overrides, what it is)
VARIANTS: dict[str, tuple[str, dict, str]] = {
    "thesis": ("layered", {}, "pies + modified arbitration + goal-distance rule + r·cosθ speed (4.3.6)"),
    "original": ("layered", {"obstacle_model": "circles", "arbitration": "original",
                             "goal_distance_rule": False, "speed_law": "constant"},
                 "discrete circles, original arbitration (2.17), constant speed ([6] as first built)"),
    "circles": ("layered", {"obstacle_model": "circles"},
                "discrete circles, closest only (4.2), modified arbitration, r·cosθ speed"),
    "closest_point": ("layered", {"obstacle_model": "closest_point"},
                      "closest point of the continuous obstacle (4.3), with the goal-distance rule"),
    "closest_point_no_rule": ("layered", {"obstacle_model": "closest_point", "goal_distance_rule": False},
                              "closest point without the goal-distance rule (experiment 9)"),
    "classical": ("classical", {}, "classical potential field: sum of forces, steer along the resultant"),
    "escape": ("escape", {"obstacle_model": "closest_point"},
               "ours: closest point, and boundary following out of a trap (Bug2's leave rule; 4.3.4, 5.2)"),
    "vfh": ("vfh", {}, "baseline: VFH+ (Ulrich & Borenstein 1998), polar histogram with hysteresis and masking"),
    "dwa": ("dwa", {}, "baseline: dynamic window approach (Fox, Burgard & Thrun 1997); stops when nothing is admissible"),
    "hybrid": ("hybrid", {}, "ours: A* sub-goals on the seen occupancy grid, followed with the DTG/OA layers"),
}


def variant_setup(name: str, params: ControllerParams | None = None) -> tuple[str, ControllerParams]:
    """(navigator name, parameters) for a variant, a registered navigator or a plug-in.

    Raises NavigatorError naming the variants and navigators when ``name`` is none of them,
    or saying why a plug-in (``module:function``, ``file.py:function``) does not load.
    """
    params = params or load_params()
    if name in VARIANTS:
        navigator, overrides, _ = VARIANTS[name]
        return navigator, params.replace(**overrides)
    if ":" not in name:
        try:
            get_navigator(name)
        except NavigatorError:
            raise NavigatorError(f"unknown variant {name!r} (variants: {', '.join(VARIANTS)}; navigators: "
                                 f"{', '.join(list_navigators())}; or a plug-in as package.module:function "
                                 f"or file.py:function)") from None
    get_navigator(name)  # a plug-in: loads it, or says why not
    return name, params
