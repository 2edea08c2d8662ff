"""One experiment of thesis chapter 4: a scene run with one controller variant, and its path.

The report and the tests need the path, not only the figures, to say on which side
of an obstacle the robot went (experiments 1-3); it is the true pose at every
camera frame, from the lockstep runner's result.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fieldnav.sim.lockstep import RunResult, run_scenario
from fieldnav.sim.presets import get_preset
from fieldnav.core.scene import Scene
from fieldnav.sim.variants import variant_setup


@dataclass
class ExperimentRun:
    result: RunResult

    @property
    def path_mm(self) -> np.ndarray:
        """(N, 3): t_s, x_mm, y_mm of the true pose at each camera frame."""
        return self.result.path[:, :3]

    @property
    def xy_mm(self) -> np.ndarray:
        return self.result.path[:, 1:3]


def faithful_variant(scene: Scene) -> str:
    """The variant the thesis ran this experiment with (the scene's ``[extra] variant``)."""
    return str(scene.extra.get("variant", "thesis"))


def run_experiment(scene: Scene, variant: str | None = None, *, preset: str = "thesis",
                   truth: bool = False, seed: int = 0, record_dir: Path | None = None) -> ExperimentRun:
    """Runs ``scene`` with ``variant`` (default: the scene's faithful one) in the lockstep runner."""
    variant = variant or faithful_variant(scene)
    navigator, params = variant_setup(variant)
    result = run_scenario(scene, navigator=navigator, params=params, preset=get_preset(preset), seed=seed,
                          truth=truth, variant_label=variant, record_dir=record_dir)
    return ExperimentRun(result)
