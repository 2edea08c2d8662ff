"""``fieldnav scenario``: run the thesis's experiments in the lockstep runner, and report.

    fieldnav scenario list
    fieldnav scenario run NAME|all [--variant V] [--preset P] [--seed N] [--truth] [--json] [--out DIR]
    fieldnav scenario report [--out DIR] [--variant V ...] [--preset P] [--truth]

A scenario is a scene file in ``scenes/`` (``exp01-…`` to ``exp12-…`` after chapter 4
of the thesis), or a path to any scene file.  A scene whose ``[extra]`` says
``report = false`` (the demo, the multi-robot scene) runs by name but is left out of
``run all`` and of the report.  A variant is a name of ``fieldnav.sim.variants.VARIANTS``,
a registered navigator, or a plug-in (``package.module:function``, ``file.py:function``).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from fieldnav.sim.presets import PRESETS, get_preset
from fieldnav.core.scene import Scene, SceneError
from fieldnav.core.scene import load_scene
from fieldnav.sim.experiments import (faithful_variant, is_reported, reported_scenario_names, resolve_scene,
                                      scenario_names, scene_dir)
from fieldnav.services.planner.registry import NavigatorError
from fieldnav.sim.variants import VARIANTS, variant_setup


def check_variant(name: str) -> str:
    """``name`` if it names a variant, a navigator or a loadable plug-in; else NavigatorError."""
    variant_setup(name)
    return name


class Progress:
    """A one-line progress bar on a terminal; silent otherwise."""

    def __init__(self, label: str, enabled: bool) -> None:
        self.label = label
        self.enabled = enabled
        self._last = -1

    def __call__(self, t_s: float, limit_s: float) -> None:
        if not self.enabled:
            return
        percent = int(100 * t_s / limit_s)
        if percent == self._last:
            return
        self._last = percent
        filled = percent // 5
        sys.stderr.write(f"\r{self.label:<40} [{'#' * filled}{'.' * (20 - filled)}] {t_s:5.1f}/{limit_s:g} s")
        sys.stderr.flush()

    def done(self, outcome: str) -> None:
        if self.enabled:
            sys.stderr.write(f"\r{self.label:<40} {outcome:<40}\n")
            sys.stderr.flush()


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


ROW = "{scenario:<34} {variant:<16} {outcome:<11} {time:>8} {path:>9} {clearance:>13} {speedup:>9} {thesis:<8}"


def table_header() -> str:
    return ROW.format(scenario="scenario", variant="variant", outcome="outcome", time="time s", path="path mm",
                      clearance="clearance mm", speedup="speed-up", thesis="thesis").rstrip()


def table_row(d: dict, thesis: str) -> str:
    clearance = d["min_clearance_mm"]
    return ROW.format(scenario=d["scenario"], variant=d["variant"], outcome=d["outcome"], time=f"{d['time_s']:.1f}",
                      path=f"{d['path_mm']:.0f}",
                      clearance="-" if clearance is None else f"{float(clearance):.0f}",
                      speedup=f"x{d['speedup']:.0f}", thesis=thesis).rstrip()


def run_one(scene: Scene, variant: str, preset: str, seed: int, truth: bool, out: Path | None, show: bool):
    from fieldnav.sim.lockstep import run_scenario

    navigator, params = variant_setup(variant)
    progress = Progress(f"{scene.name} {variant} {preset}", show)
    # A plug-in's name may hold "/" and ":"; the folder name keeps letters, digits, "._-".
    folder = re.sub(r"[^A-Za-z0-9._-]+", "_", f"{scene.name}-{variant}-{preset}-s{seed}")
    record_dir = out / folder if out else None
    result = run_scenario(scene, navigator=navigator, params=params, preset=get_preset(preset), seed=seed,
                          truth=truth, variant_label=variant, record_dir=record_dir, progress=progress)
    progress.done(result.outcome)
    return result


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav scenario", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the scenarios and variants")
    run = sub.add_parser("run", help="run scenarios in the lockstep runner")
    run.add_argument("name", help="scenario name (exp01, exp12-u-trap, ...), a scene file, or 'all'")
    run.add_argument("--variant", default=None, help=f"controller variant ({', '.join(VARIANTS)}), a navigator "
                                                     "name, or a plug-in module:function / file.py:function; "
                                                     "default: the scenario's own")
    run.add_argument("--preset", default="thesis-lab", choices=sorted(PRESETS),
                     help="realism preset (default: thesis-lab)")
    run.add_argument("--seed", type=non_negative_int, default=0, help="seed of the camera noise and the "
                                                                      "emulated link (default: 0)")
    run.add_argument("--truth", action="store_true", help="bypass vision: perfect perception")
    run.add_argument("--json", action="store_true", help="print one JSON object per run (default: a table row)")
    run.add_argument("--out", help="write a run folder per run under this folder")
    report = sub.add_parser("report", help="write the scenario x variant table (Markdown with images)")
    report.add_argument("--out", default="docs/report",
                        help="folder for report.md and its images (default: docs/report)")
    report.add_argument("--preset", default="thesis-lab", choices=sorted(PRESETS),
                        help="realism preset (default: thesis-lab)")
    report.add_argument("--truth", action="store_true", help="bypass vision")
    report.add_argument("--variant", action="append", default=None,
                        help="a column (repeatable; variant, navigator name or plug-in); default: every variant")
    args = parser.parse_args(argv)

    if args.command == "list":
        for name in scenario_names():
            scene = load_scene(scene_dir() / f"{name}.toml")
            note = "" if is_reported(scene) else "  (not in 'run all' or the report)"
            print(f"{name:<34} {scene.description}{note}")
        print("\nvariants:", ", ".join(VARIANTS))
        return 0
    if args.command == "report":
        from fieldnav.apps.report import write_report
        try:
            variants = [check_variant(v) for v in args.variant] if args.variant else None
        except NavigatorError as exc:
            print(f"fieldnav scenario report: {exc}", file=sys.stderr)
            return 2
        path = write_report(Path(args.out), preset=args.preset, truth=args.truth, variants=variants)
        print(f"report: {path}")
        return 0
    try:
        scenes = ([load_scene(scene_dir() / f"{n}.toml") for n in reported_scenario_names()]
                  if args.name == "all" else [resolve_scene(args.name)])
        if args.variant is not None:
            check_variant(args.variant)
    except (SceneError, NavigatorError) as exc:
        print(f"fieldnav scenario: {exc}", file=sys.stderr)
        return 2
    from fieldnav.apps.report import expectation, matches_thesis

    show = sys.stderr.isatty()
    out = Path(args.out) if args.out else None
    if not args.json:
        print(table_header(), flush=True)
    stated = matching = 0
    for scene in scenes:
        variant = args.variant or faithful_variant(scene)
        result = run_one(scene, variant, args.preset, args.seed, args.truth, out, show)
        expect = expectation(scene)
        agrees = expect is not None and matches_thesis(result.outcome, expect)
        stated += expect is not None
        matching += agrees
        if args.json:
            print(json.dumps(result.as_dict()), flush=True)
        else:
            thesis = "-" if expect is None else ("match" if agrees else "differs")
            print(table_row(result.as_dict(), thesis), flush=True)
    if not args.json:
        print(f"{matching} of {stated} match the thesis "
              "(speed-up: simulated time / wall time; thesis: outcome against the thesis's, "
              "for the scenario's own variant)")
    return 0
