"""One experiment of thesis chapter 4: a scene run with one controller variant, and its path.

The lockstep runner returns figures (outcome, time, path length, clearance) but not
the path itself; the report and the tests need the path to say on which side of an
obstacle the robot went (experiments 1-3).  So the variant's navigator is wrapped in
a probe that notes the pose the controller was given at every decision: with
``truth=True`` that is the true pose at each camera frame, through vision it is what
vision measured.  The wrapped navigator decides exactly as the bare one would.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fieldnav.lockstep import RunResult, run_scenario
from fieldnav.presets import get_preset
from fieldnav.scene import Scene
from fieldnav.services.planner.registry import get_navigator, register
from fieldnav.variants import variant_setup

PROBE_NAME = "_experiment_path_probe"  # registry name of the probe, replaced on every run


class PathProbe:
    """A navigator that delegates to another and keeps (t_s, x_mm, y_mm) of every decision."""

    def __init__(self, navigator) -> None:
        self.navigator = navigator
        self.samples: list[tuple[float, float, float]] = []

    def __call__(self, perception, params, state, now_s):
        x, y = perception.robot_xy_mm
        self.samples.append((now_s, x, y))
        return self.navigator(perception, params, state, now_s)


@dataclass
class ExperimentRun:
    result: RunResult
    path_mm: np.ndarray        # (N, 3): t_s, x_mm, y_mm of each controller decision

    @property
    def xy_mm(self) -> np.ndarray:
        return self.path_mm[:, 1:3]


def faithful_variant(scene: Scene) -> str:
    """The variant the thesis ran this experiment with (the scene's ``[extra] variant``)."""
    return str(scene.extra.get("variant", "thesis"))


def run_experiment(scene: Scene, variant: str | None = None, *, preset: str = "thesis",
                   truth: bool = False, seed: int = 0, record_dir: Path | None = None) -> ExperimentRun:
    """Runs ``scene`` with ``variant`` (default: the scene's faithful one) in the lockstep runner."""
    variant = variant or faithful_variant(scene)
    navigator, params = variant_setup(variant)
    probe = PathProbe(get_navigator(navigator))
    register(PROBE_NAME)(probe)
    result = run_scenario(scene, navigator=PROBE_NAME, params=params, preset=get_preset(preset), seed=seed,
                          truth=truth, variant_label=variant, record_dir=record_dir)
    path = np.array(probe.samples, dtype=float).reshape(-1, 3)
    return ExperimentRun(result, path)
