"""``fieldnav bench nav``: navigators on generated worlds (fieldnav/sim/nav_worlds.py).

    fieldnav bench nav [--variant V ...] [--truth] [--worlds N] [--seed S] [--kind K ...] [--json]

Each variant drives every world in the lockstep runner (thesis-lab preset: 10 fps,
100 ms vision delay, 9600 baud), through vision unless --truth. Per variant x kind:
success (of the reachable worlds), collisions, trapped/timeout, median path / optimal
and median minimum clearance (of the successful runs), and the mean BARN score.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time

DEFAULT_VARIANTS = ("thesis", "closest_point", "escape", "vfh", "dwa", "hybrid")


def run_world(world, variant: str, truth: bool, seed: int, preset_name: str = "thesis-lab",
              record_dir=None) -> dict:
    """One run of one world: its outcome and its figures (``record_dir``: its run folder, no movie)."""
    from fieldnav.sim.lockstep import run_scenario
    from fieldnav.sim.nav_worlds import barn_score
    from fieldnav.sim.presets import get_preset
    from fieldnav.sim.variants import variant_setup

    preset = get_preset(preset_name)
    navigator, params = variant_setup(variant)
    result = run_scenario(world.scene, navigator=navigator, params=params, preset=preset, seed=seed,
                          truth=truth, variant_label=variant, record_dir=record_dir, movie=False)
    top_speed = min(params.max_speed_mm_s, preset.top_speed_mm_s)
    optimal_s = world.optimal_mm / top_speed
    success = result.outcome == "reached"
    return {"variant": variant, "kind": world.kind, "world": world.scene.name, "detail": world.detail,
            "mode": "truth" if truth else "vision", "reachable": world.reachable,
            "outcome": result.outcome, "time_s": round(result.time_s, 2), "path_mm": round(result.path_mm, 1),
            "optimal_mm": round(world.optimal_mm, 1) if world.reachable else None,
            "path_ratio": round(result.path_mm / world.optimal_mm, 3) if success and world.optimal_mm > 0 else None,
            "min_clearance_mm": round(result.min_clearance_mm, 1) if math.isfinite(result.min_clearance_mm) else None,
            "barn": round(barn_score(success, optimal_s, result.time_s), 4) if world.reachable else None,
            "wall_s": round(result.wall_s, 3), "speedup": round(result.speedup, 1)}


def summarise(runs: list[dict]) -> dict:
    """One row of the table from the runs of one variant on one kind (or all kinds)."""
    reachable = [r for r in runs if r["reachable"]]
    reached = [r for r in reachable if r["outcome"] == "reached"]
    ratios = [r["path_ratio"] for r in reached if r["path_ratio"] is not None]
    clearances = [r["min_clearance_mm"] for r in reachable if r["min_clearance_mm"] is not None]

    def median(values):
        return round(statistics.median(values), 2) if values else None

    return {"worlds": len(runs), "reachable": len(reachable), "reached": len(reached),
            "success": round(len(reached) / len(reachable), 3) if reachable else None,
            "collided": sum(r["outcome"] == "collided" for r in reachable),
            "trapped": sum(r["outcome"] == "trapped" for r in reachable),
            "timeout": sum(r["outcome"] == "timeout" for r in reachable),
            "path_ratio_median": median(ratios), "min_clearance_median_mm": median(clearances),
            "barn": round(statistics.fmean(r["barn"] for r in reachable), 3) if reachable else None,
            "speedup_median": median([r["speedup"] for r in runs])}


def table(runs: list[dict], variants, kinds) -> list[dict]:
    rows = []
    for variant in variants:
        for kind in list(kinds) + ["all"]:
            chosen = [r for r in runs if r["variant"] == variant and (kind == "all" or r["kind"] == kind)]
            if chosen:
                rows.append({"variant": variant, "kind": kind, "mode": chosen[0]["mode"], **summarise(chosen)})
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'variant':<14} {'kind':<10} {'mode':<6} {'success':>9} {'coll':>4} {'trap':>4} {'t/o':>4} "
            f"{'path/opt':>8} {'clear mm':>8} {'BARN':>6} {'x real':>7}")
    lines = [head, "-" * len(head)]
    for r in rows:
        def show(value, fmt):
            return "-" if value is None else format(value, fmt)
        lines.append(f"{r['variant']:<14} {r['kind']:<10} {r['mode']:<6} "
                     f"{r['reached']:>3}/{r['reachable']:<2} {show(r['success'], '.0%'):>4} "
                     f"{r['collided']:>4} {r['trapped']:>4} {r['timeout']:>4} "
                     f"{show(r['path_ratio_median'], '.2f'):>8} {show(r['min_clearance_median_mm'], '.0f'):>8} "
                     f"{show(r['barn'], '.3f'):>6} {show(r['speedup_median'], '.0f'):>7}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    import cv2

    from fieldnav.services.planner.registry import NavigatorError
    from fieldnav.sim.nav_worlds import KINDS, generate_worlds
    from fieldnav.sim.variants import variant_setup

    parser = argparse.ArgumentParser(prog="fieldnav bench nav", description=__doc__.splitlines()[0])
    parser.add_argument("--variant", action="append", help=f"variant to run (repeatable; default: "
                                                           f"{', '.join(DEFAULT_VARIANTS)})")
    parser.add_argument("--truth", action="store_true", help="ground-truth perception instead of vision")
    parser.add_argument("--worlds", type=int, default=2, help="worlds per kind (default 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--kind", action="append", choices=KINDS, help="world kinds (repeatable; default all)")
    parser.add_argument("--runs", action="store_true", help="print every run too")
    parser.add_argument("--json", action="store_true", help="one JSON object per run and per table row")
    args = parser.parse_args(argv)
    if args.worlds < 1:
        print("fieldnav bench nav: --worlds must be at least 1", file=sys.stderr)
        return 2
    variants = args.variant or list(DEFAULT_VARIANTS)
    for v in variants:
        try:
            variant_setup(v)
        except NavigatorError as exc:
            print(f"fieldnav bench nav: {exc}", file=sys.stderr)
            return 2
    kinds = args.kind or list(KINDS)
    cv2.setNumThreads(1)
    started = time.perf_counter()
    worlds = generate_worlds(args.worlds, args.seed, kinds)
    unreachable = [w.scene.name for w in worlds if not w.reachable]
    if unreachable and not args.json:
        print(f"unreachable (left out of success rates): {', '.join(unreachable)}")
    runs = []
    for variant in variants:
        for world in worlds:
            run = run_world(world, variant, args.truth, args.seed)
            runs.append(run)
            if args.json:
                print(json.dumps({"run": run}), flush=True)
            elif args.runs:
                print(f"  {variant:<14} {run['world']:<12} {run['outcome']:<9} {run['time_s']:>6} s "
                      f"path/opt {run['path_ratio']}  clear {run['min_clearance_mm']}  ({run['detail']})",
                      flush=True)
    rows = table(runs, variants, kinds)
    if args.json:
        for row in rows:
            print(json.dumps({"row": row}))
    else:
        print(format_table(rows))
        print(f"{len(runs)} runs in {time.perf_counter() - started:.0f} s wall")
    return 0
