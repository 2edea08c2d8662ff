"""``fieldnav scenario report``: every experiment of chapter 4 with every variant, as one Markdown table.

Each row is a scenario (a scene file in ``scenes/``), each cell a variant's outcome and
figures (simulated time, path length, minimum clearance), beside what the thesis
reports for that experiment.  The last column says whether the scenario's faithful
variant (the one the thesis ran, ``[extra] variant``) came out as the thesis says, and
if not, why (``[extra] differs_why``, written where the difference is understood).
Under the table, one motion-history image per scenario: the faithful variant's path.
After it, beyond the thesis: the team scenes, and ``fieldnav bench nav``'s table with the
motion history of every world a navigator failed.

A scene states the thesis's result in machine-readable form as ``[extra] expect``:
``reached``, ``not_reached``, ``collided`` or ``trapped``.
"""
from __future__ import annotations

import math
import sys
import tempfile
import time
from pathlib import Path

import cv2

from fieldnav.sim.experiments import faithful_variant, reported_scenario_names, run_experiment, scene_dir
from fieldnav.sim.lockstep import RunResult
from fieldnav.runfolder.recorder import MOTION_HISTORY_PNG
from fieldnav.core.scene import Scene, load_scene
from fieldnav.sim.variants import VARIANTS

REPORT_MD = "report.md"
IMAGE_DIR = "images"
# Motion histories are re-encoded as JPEG: the camera noise makes a PNG ~500 kB each.
IMAGE_JPEG_QUALITY = 85  # OpenCV JPEG quality, 0-100
EXPECTATIONS = ("reached", "not_reached", "collided", "trapped")
# Beyond the thesis (issue #12): teams on one field, and the ball; one row each, with the
# scene's own variant (``[extra] variant``, default hybrid: sim/variants.py), after the thesis's table.
NAV_WORLDS_PER_KIND = 1   # the report's `bench nav` worlds of each kind (the full table is in docs/navigation.md)
TEAM_SCENES = ("team2-swap", "team2-corridor", "team4-cross", "team8-circle", "team11-circle", "chase")


def matches_thesis(outcome: str, expect: str) -> bool:
    """Whether a run's outcome is what the thesis reports (``expect`` as in ``[extra] expect``)."""
    if expect == "not_reached":
        return outcome != "reached"
    return outcome == expect


def expectation(scene: Scene) -> str | None:
    expect = scene.extra.get("expect")
    if expect is None:
        return None
    if expect not in EXPECTATIONS:
        raise ValueError(f"{scene.source}: extra.expect: expected one of {', '.join(EXPECTATIONS)}, got {expect!r}")
    return expect


def cell(result: RunResult) -> str:
    clearance = f"{result.min_clearance_mm:.0f}" if math.isfinite(result.min_clearance_mm) else "–"
    return f"**{result.outcome}** {result.time_s:.1f} s, {result.path_mm:.0f} mm, clr {clearance} mm"


def verdict(scene: Scene, faithful: RunResult) -> str:
    expect = expectation(scene)
    if expect is None:
        return "(no thesis result stated)"
    if matches_thesis(faithful.outcome, expect):
        return "as the thesis"
    why = scene.extra.get("differs_why", "not yet understood")
    return f"**differs**: `{faithful.variant}` {faithful.outcome}, the thesis {expect}. {why}"


def write_report(out_dir: Path, preset: str = "thesis-lab", truth: bool = False,
                 scenarios: list[str] | None = None, variants: list[str] | None = None) -> Path:
    """Runs every scenario × every variant; writes out_dir/report.md and out_dir/images/*.jpg.

    ``scenarios`` defaults to every scene in ``scenes/`` not marked ``[extra] report = false``;
    ``variants`` to every entry of VARIANTS, and may also name registered navigators and
    plug-ins (``module:function``, ``file.py:function``).
    """
    out_dir = Path(out_dir)
    images = out_dir / IMAGE_DIR
    images.mkdir(parents=True, exist_ok=True)
    names = scenarios if scenarios is not None else reported_scenario_names()
    variants = list(variants) if variants is not None else list(VARIANTS)
    wall_start = time.perf_counter()
    rows, figures = [], []
    simulated_s = 0.0
    with tempfile.TemporaryDirectory(prefix="fieldnav-report-") as scratch:
        for index, name in enumerate(names, 1):
            # The report takes minutes: say where it is, on stderr (stdout stays the result).
            print(f"report: {index}/{len(names)} {name} ({time.perf_counter() - wall_start:.0f} s)",
                  file=sys.stderr, flush=True)
            scene = load_scene(scene_dir() / f"{name}.toml")
            faithful = faithful_variant(scene)
            results: dict[str, RunResult] = {}
            for variant in variants + ([faithful] if faithful not in variants else []):
                record_dir = Path(scratch) / name if variant == faithful else None
                results[variant] = run_experiment(scene, variant, preset=preset, truth=truth,
                                                  record_dir=record_dir).result
                simulated_s += results[variant].time_s
            image = images / f"{name}.jpg"
            history = cv2.imread(str(Path(scratch) / name / MOTION_HISTORY_PNG))
            cv2.imwrite(str(image), history, [cv2.IMWRITE_JPEG_QUALITY, IMAGE_JPEG_QUALITY])
            cells = [cell(results[v]) + (" ◆" if v == faithful else "") for v in variants]
            rows.append([f"`{name}`", scene.thesis_outcome or "–", f"`{faithful}`"] + cells
                        + [verdict(scene, results[faithful])])
            figures.append((name, scene, results[faithful], image.relative_to(out_dir)))
    wall_s = time.perf_counter() - wall_start

    perception = "ground truth (`--truth`)" if truth else "vision on rendered frames"
    lines = [
        "# Thesis chapter 4, reproduced",
        "",
        f"Preset `{preset}`, perception: {perception}, seed 0. {len(names)} scenarios × "
        f"{len(variants)} variants; {simulated_s:.0f} s simulated in {wall_s:.0f} s of wall time.",
        "Each cell: outcome, simulated time, path length, minimum clearance between the robot's body and",
        "an obstacle. ◆ marks the scenario's faithful variant (the one the thesis ran).",
        "Regenerate with `fieldnav scenario report --out DIR [--truth] [--preset P]`.",
        "",
        "| scenario | thesis reports | faithful | " + " | ".join(f"`{v}`" for v in variants) + " | vs the thesis |",
        "| --- | --- | --- | " + " | ".join("---" for _ in variants) + " | --- |",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    lines += ["", "## Variants", ""]
    lines += [f"- `{name}`: {VARIANTS[name][2] if name in VARIANTS else 'navigator ' + name + ', packaged parameters'}"
              for name in variants]
    lines += ["", "## Motion histories of the faithful variants", ""]
    for name, scene, result, image in figures:
        lines += [f"### {name}", "", f"{scene.description}. Thesis: {scene.thesis_outcome}. "
                  f"`{result.variant}`: {result.outcome}.", "", f"![{name}]({image.as_posix()})", ""]
    if scenarios is None:
        lines += team_section(preset, truth)
        lines += nav_section(out_dir, images, preset, truth)
    report = out_dir / REPORT_MD
    report.write_text("\n".join(lines), encoding="utf-8")
    return report


def nav_section(out_dir: Path, images: Path, preset: str, truth: bool, per_kind: int = NAV_WORLDS_PER_KIND,
                variants=None) -> list[str]:
    """``fieldnav bench nav`` on a few worlds of each kind, and the motion history of every failure."""
    from fieldnav.apps.bench_nav import DEFAULT_VARIANTS, format_table, run_world, table
    from fieldnav.sim.nav_worlds import KINDS, generate_worlds

    variants = list(variants or DEFAULT_VARIANTS)
    worlds = generate_worlds(per_kind, 0)
    runs, failures = [], []
    with tempfile.TemporaryDirectory(prefix="fieldnav-report-nav-") as scratch:
        for variant in variants:
            print(f"report: bench nav {variant}", file=sys.stderr, flush=True)
            for world in worlds:
                record = Path(scratch) / f"{variant}-{world.scene.name}"
                run = run_world(world, variant, truth, 0, preset, record_dir=record)
                runs.append(run)
                if run["reachable"] and run["outcome"] != "reached":
                    image = images / f"nav-{variant}-{world.scene.name}.jpg"
                    history = cv2.imread(str(record / MOTION_HISTORY_PNG))
                    cv2.imwrite(str(image), history, [cv2.IMWRITE_JPEG_QUALITY, IMAGE_JPEG_QUALITY])
                    failures.append((run, image.relative_to(out_dir)))
    mode = "--truth " if truth else ""
    lines = ["## Beyond the thesis: navigators on generated worlds (issue #13)", "",
             f"`fieldnav bench nav {mode}--worlds {per_kind}` (seed 0; docs/navigation.md): success of the "
             "reachable worlds, collisions, trapped, timeouts, median path / optimal and minimum clearance "
             "of the successful runs, mean BARN score, the runner's median speed-up.", "",
             "```", format_table(table(runs, variants, KINDS)), "```", "",
             "### Motion histories of the failures", ""]
    if not failures:
        lines += ["None.", ""]
    for run, image in failures:
        lines += [f"#### `{run['variant']}` on {run['world']}", "",
                  f"{run['detail']}: {run['outcome']} after {run['time_s']:.1f} s.", "",
                  f"![{run['variant']} {run['world']}]({image.as_posix()})", ""]
    return lines


def team_section(preset: str, truth: bool) -> list[str]:
    """The team and ball scenes: every robot's outcome, in one row per scene."""
    lines = ["## Beyond the thesis: teams and the ball", "",
             "Robots avoid each other by hybrid reciprocal velocity obstacles (services/planner/team_avoidance.py); "
             "`chase` pushes the ball to its robot's target (a scene with a ball is reached when the ball is home).",
             "", "| scenario | variant | robots | run | every robot (id: outcome, time, least gap) |",
             "| --- | --- | --- | --- | --- |"]
    for name in TEAM_SCENES:
        scene = load_scene(scene_dir() / f"{name}.toml")
        result = run_experiment(scene, faithful_variant(scene), preset=preset, truth=truth).result
        robots = "; ".join(f"{r.id}: {r.outcome} {r.time_s:.1f} s"
                           + (f", {r.min_clearance_mm:.0f} mm" if math.isfinite(r.min_clearance_mm) else "")
                           for r in result.robots)
        ball = f", ball at ({result.ball_mm[0]:.0f}, {result.ball_mm[1]:.0f}) mm" if result.ball_mm else ""
        lines.append(f"| `{name}` | `{result.variant}` | {len(result.robots)} | {cell(result)}{ball} | {robots} |")
    return lines + [""]
