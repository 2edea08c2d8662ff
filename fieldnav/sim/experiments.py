"""One experiment of thesis chapter 4: a scene run with one controller variant, and its path.

The report and the tests need the path, not only the figures, to say on which side
of an obstacle the robot went (experiments 1-3); it is the true pose at every
camera frame, from the lockstep runner's result.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from fieldnav.sim.lockstep import RunResult, run_scenario
from fieldnav.sim.presets import get_preset
from fieldnav.core.scene import Scene, SceneError, load_scene
from fieldnav.sim.variants import DEFAULT_VARIANT, variant_setup


def scene_dir() -> Path:
    return Path(str(resources.files("fieldnav.scenes")))


def scenario_names() -> list[str]:
    """Every scene file in ``scenes/``, by name."""
    return sorted(p.stem for p in scene_dir().glob("*.toml"))


def is_reported(scene: Scene) -> bool:
    """Whether ``run all`` and the report include this scene (``[extra] report``, default true)."""
    flag = scene.extra.get("report", True)
    if not isinstance(flag, bool):
        raise SceneError(f"{scene.source}: extra.report: expected true or false, got {flag!r}")
    return flag


def reported_scenario_names() -> list[str]:
    """The scenarios of ``run all`` and the report: every scene not marked ``report = false``."""
    return [n for n in scenario_names() if is_reported(load_scene(scene_dir() / f"{n}.toml"))]


def resolve_scene(name: str) -> Scene:
    path = Path(name)
    if path.suffix == ".toml" and path.exists():
        return load_scene(path)
    candidates = [n for n in scenario_names() if n == name or n.startswith(name + "-")]
    if len(candidates) != 1:
        known = ", ".join(scenario_names())
        problem = "matches several scenarios" if candidates else "is not a scenario"
        raise SceneError(f"{name!r} {problem} (scenarios: {known})")
    return load_scene(scene_dir() / f"{candidates[0]}.toml")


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
    """The variant the thesis ran this experiment with (the scene's ``[extra] variant``);
    for a scene that is no thesis experiment and names none, the default navigator."""
    return str(scene.extra.get("variant", DEFAULT_VARIANT))


def run_experiment(scene: Scene, variant: str | None = None, *, preset: str = "thesis-lab",
                   truth: bool = False, seed: int = 0, record_dir: Path | None = None) -> ExperimentRun:
    """Runs ``scene`` with ``variant`` (default: the scene's faithful one) in the lockstep runner."""
    variant = variant or faithful_variant(scene)
    navigator, params = variant_setup(variant)
    result = run_scenario(scene, navigator=navigator, params=params, preset=get_preset(preset), seed=seed,
                          truth=truth, variant_label=variant, record_dir=record_dir)
    return ExperimentRun(result)
