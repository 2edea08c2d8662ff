"""``fieldnav bench``: benchmarks with printed figures.

    fieldnav bench vision [...]     vision pipeline against the straightforward full-frame one
    fieldnav bench lockstep [...]   the lockstep runner's speed against real time

Figures are ratios to a baseline measured in the same run, so they mean the same on
a faster or a busier machine.
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def lockstep_main(argv: list[str]) -> int:
    import cv2

    from fieldnav.sim.lockstep import run_scenario
    from fieldnav.sim.presets import PRESETS, get_preset
    from fieldnav.sim.experiments import resolve_scene
    from fieldnav.sim.variants import variant_setup

    parser = argparse.ArgumentParser(prog="fieldnav bench lockstep",
                                     description="Speed of the lockstep runner against real time.")
    parser.add_argument("--scenario", default="scenes/demo.toml", help="scenario name or scene file")
    parser.add_argument("--preset", default="thesis-lab", choices=sorted(PRESETS))
    parser.add_argument("--variant", default="thesis")
    parser.add_argument("--repeat", type=int, default=3, help="runs per mode; the best is reported")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)  # one core per runner; parallel runs scale better than threads inside one
    try:
        scene = resolve_scene(args.scenario)
    except ValueError as exc:
        print(f"fieldnav bench lockstep: {exc}", file=sys.stderr)
        return 2
    navigator, params = variant_setup(args.variant)
    rows = []
    for mode, truth in (("vision", False), ("truth", True)):
        walls = []
        for _ in range(max(1, args.repeat)):
            started = time.perf_counter()
            result = run_scenario(scene, navigator=navigator, params=params, preset=get_preset(args.preset),
                                  truth=truth, variant_label=args.variant)
            walls.append(time.perf_counter() - started)
        # The first run builds the renderer (static scene, noise bank); later runs of the
        # same scene reuse it, as the report and `scenario run all` do.
        first, best = walls[0], min(walls)
        rows.append({"scenario": scene.name, "preset": args.preset, "mode": mode, "outcome": result.outcome,
                     "simulated_s": round(result.time_s, 2), "frames": result.frames,
                     "wall_s_first": round(first, 4), "wall_s_best": round(best, 4),
                     "ms_per_frame": round(1e3 * best / max(1, result.frames), 3),
                     "speedup_first": round(result.time_s / first, 1),
                     "speedup_vs_real_time": round(result.time_s / best, 1)})
    for row in rows:
        if args.json:
            print(json.dumps(row))
        else:
            print(f"{row['scenario']} [{row['preset']}, {row['mode']:<6}] {row['outcome']}: "
                  f"{row['simulated_s']} s simulated in {row['wall_s_best']} s wall "
                  f"({row['ms_per_frame']} ms per frame) = {row['speedup_vs_real_time']}x real time "
                  f"(first run {row['speedup_first']}x)")
    return 0


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    if argv[0] == "vision":
        from fieldnav.services.vision.tools.bench import main as vision_main
        return vision_main(argv[1:])
    if argv[0] == "lockstep":
        return lockstep_main(argv[1:])
    print(f"fieldnav bench: unknown benchmark {argv[0]!r} (vision, lockstep)", file=sys.stderr)
    return 2
