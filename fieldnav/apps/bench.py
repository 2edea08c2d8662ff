"""``fieldnav bench``: benchmarks with printed figures.

    fieldnav bench vision [...]     vision pipeline against the straightforward full-frame one
    fieldnav bench lockstep [...]   the lockstep runner's speed against real time
    fieldnav bench render [...]     the emulated camera: ms per rendered frame
    fieldnav bench planner [...]    one control decision per navigator: us per call
    fieldnav bench emulator [...]   the robot emulator (C firmware + motor models): us per 10 ms tick
    fieldnav bench loop [...]       the live loop's latency per hop, capture to serial bytes
    fieldnav bench radio [...]      false accepts of the frame check per 10^6 frames, by flipped bits
    fieldnav bench console [...]    the loop's latency with the operator console streaming, and without
    fieldnav bench nav [...]        navigators on generated worlds: success, path/optimal, BARN score

Figures of vision and lockstep are ratios to a baseline measured in the same run, so
they mean the same on a faster or a busier machine; render, planner and emulator give
plain times per call (the best of --repeat runs), to compare runs on one machine.
"""
from __future__ import annotations

import argparse
import importlib
import json
import statistics
import sys
import time


def at_least_one(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more, got {value}")
    return value


def lockstep_main(argv: list[str]) -> int:
    import cv2

    from fieldnav.core.scene import load_scene
    from fieldnav.sim.experiments import reported_scenario_names, resolve_scene, scene_dir
    from fieldnav.sim.lockstep import run_scenario
    from fieldnav.sim.presets import PRESETS, get_preset
    from fieldnav.sim.variants import variant_setup

    parser = argparse.ArgumentParser(prog="fieldnav bench lockstep",
                                     description="Speed of the lockstep runner against real time.")
    parser.add_argument("--scenario", action="append",
                        help="scenario name or scene file, again for more; 'all': the report's one-robot "
                             "scenarios (default: demo)")
    parser.add_argument("--preset", default="thesis-lab", choices=sorted(PRESETS),
                        help="realism preset (default: %(default)s)")
    parser.add_argument("--variant", default="thesis", help="controller variant (default: %(default)s)")
    # Five: this VM's speed changes by a third for a second or two at a time, and a
    # scene's runs follow one another.
    parser.add_argument("--repeat", type=at_least_one, default=5,
                        help="runs per mode; the best is reported (default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line instead of text")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)  # one core per runner; parallel runs scale better than threads inside one
    try:
        scenes = []
        for name in args.scenario or ["demo"]:
            if name == "all":
                scenes += [scene for scene in (load_scene(scene_dir() / f"{n}.toml") for n in reported_scenario_names())
                           if len(scene.robots) == 1]
            else:
                scenes.append(resolve_scene(name))
    except ValueError as exc:
        print(f"fieldnav bench lockstep: {exc}", file=sys.stderr)
        return 2
    navigator, params = variant_setup(args.variant)
    rows = []
    for scene in scenes:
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
            row = {"scenario": scene.name, "preset": args.preset, "mode": mode, "outcome": result.outcome,
                   "simulated_s": round(result.time_s, 2), "frames": result.frames,
                   "wall_s_first": round(first, 4), "wall_s_best": round(best, 4),
                   "ms_per_frame": round(1e3 * best / max(1, result.frames), 3),
                   "speedup_first": round(result.time_s / first, 1),
                   "speedup_vs_real_time": round(result.time_s / best, 1)}
            rows.append(row)
            if args.json:
                print(json.dumps(row), flush=True)
            else:
                print(f"{row['scenario']} [{row['preset']}, {row['mode']:<6}] {row['outcome']}: "
                      f"{row['simulated_s']} s simulated in {row['wall_s_best']} s wall "
                      f"({row['ms_per_frame']} ms per frame) = {row['speedup_vs_real_time']}x real time "
                      f"(first run {row['speedup_first']}x)", flush=True)
    if len(scenes) > 1:
        for mode in ("vision", "truth"):
            speeds = sorted((r["speedup_vs_real_time"], r["scenario"]) for r in rows if r["mode"] == mode)
            summary = {"summary": mode, "scenarios": len(speeds), "lowest": speeds[0][0], "lowest_scenario": speeds[0][1],
                       "median": round(statistics.median(v for v, _ in speeds), 1),
                       "at_least_100x": sum(v >= 100.0 for v, _ in speeds)}
            print(json.dumps(summary) if args.json else
                  f"{mode}: {summary['at_least_100x']} of {summary['scenarios']} scenarios at >= 100x real time; "
                  f"median {summary['median']}x, lowest {summary['lowest']}x ({summary['lowest_scenario']})")
    return 0


def _best_per_call(call, n: int, repeat: int) -> float:
    """Seconds per call of call(i) for i in range(n), the best of repeat runs."""
    best = float("inf")
    for _ in range(max(1, repeat)):
        started = time.perf_counter()
        for i in range(n):
            call(i)
        best = min(best, (time.perf_counter() - started) / n)
    return best


def _report(rows: list[dict], as_json: bool, line) -> None:
    for row in rows:
        print(json.dumps(row) if as_json else line(row))


def _micro_parser(name: str, description: str, n: int) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"fieldnav bench {name}", description=description)
    parser.add_argument("-n", type=at_least_one, default=n, help=f"calls per run (default: {n})")
    parser.add_argument("--repeat", type=at_least_one, default=3, help="runs; the best is reported (default: 3)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line instead of text")
    return parser


def render_main(argv: list[str]) -> int:
    from fieldnav.apps.scenario import resolve_scene
    from fieldnav.core.scene import SceneError
    from fieldnav.services.field_emu.render import Renderer
    from fieldnav.services.vision.config import load_vision_config

    parser = _micro_parser("render", "Milliseconds per frame of the emulated overhead camera.", 200)
    parser.add_argument("--scenario", default="demo", help="scenario name or scene file")
    args = parser.parse_args(argv)
    try:
        scene = resolve_scene(args.scenario)
    except SceneError as exc:
        print(f"fieldnav bench render: {exc}", file=sys.stderr)
        return 2
    renderer = Renderer(scene, load_vision_config().marker, seed=3)
    start = scene.robots[0]
    # The robot moves a millimetre and turns a little each frame; moving obstacles move with time.
    seconds = _best_per_call(lambda i: renderer.render([(start.x_mm + i, start.y_mm, start.theta_rad + 0.01 * i)],
                                                       0.1 * i), args.n, args.repeat)
    camera = scene.camera
    _report([{"benchmark": "render", "scenario": scene.name, "width_px": camera.width_px,
              "height_px": camera.height_px, "obstacles": len(scene.obstacles), "frames": args.n,
              "ms_per_frame": round(seconds * 1e3, 3)}], args.json,
            lambda r: f"render {r['width_px']}x{r['height_px']}, {r['scenario']} ({r['obstacles']} obstacles): "
                      f"{r['ms_per_frame']} ms/frame")
    return 0


def _planner_scene():
    """Five obstacles of 100 outline points each around a goal 800 mm ahead."""
    import math

    from fieldnav.core.messages import Obstacle
    from fieldnav.core.geometry import circle_outline

    obstacles = []
    for i, (x, y) in enumerate([(250, 150), (300, -120), (150, 250), (400, 0), (-300, 100)]):
        radius = 60 + 5 * i
        outline = circle_outline(x, y, radius, spacing_mm=2 * math.pi * radius / 100)
        obstacles.append(Obstacle(x_mm=x, y_mm=y, radius_mm=radius, contour_mm=outline.tolist()))
    return obstacles


def planner_main(argv: list[str]) -> int:
    from fieldnav.services.planner.controller import NavigatorState
    from fieldnav.services.planner.params import load_params
    from fieldnav.services.planner.perception import Perception
    from fieldnav.services.planner.registry import get_navigator, list_navigators

    parser = _micro_parser("planner", "Microseconds per control decision, for each navigator, with a new "
                                      "Perception each call (5 obstacles x 100 outline points).", 300)
    args = parser.parse_args(argv)
    obstacles, params = _planner_scene(), load_params()

    def perception(i: int) -> Perception:
        return Perception(robot_xy_mm=(0.0, 0.0), robot_theta_rad=0.01 * i, goal_xy_mm=(800.0, 50.0),
                          goal_radius_mm=30.0, obstacles=obstacles, robot_radius_mm=90.0)

    rows = []
    for name in list_navigators():
        navigator, state = get_navigator(name), NavigatorState()
        seconds = _best_per_call(lambda i: navigator(perception(i), params, state, i * 0.1), args.n, args.repeat)
        rows.append({"benchmark": "planner", "navigator": name,
                     "outline_points": sum(len(o.contour_mm) for o in obstacles), "calls": args.n,
                     "us_per_call": round(seconds * 1e6, 1)})
    _report(rows, args.json, lambda r: f"decide[{r['navigator']}] 5 obstacles x 100 points: "
                                       f"{r['us_per_call']:.0f} us per call (incl. new Perception)")
    return 0


def emulator_main(argv: list[str]) -> int:
    from fieldnav.services.radio.packet import encode_frame
    from fieldnav.services.robot_emu.robot import TICK_S, EmulatedRobot

    ticks_per_command = 10                     # the planner sends at 10 Hz
    parser = _micro_parser("emulator", "Microseconds per 10 ms tick of EmulatedRobot.step while driving "
                                       "(the C firmware and the motor models; a command every 10 ticks).", 2000)
    args = parser.parse_args(argv)
    frame = encode_frame([(1, 100, 60, "drive")], seq=0)
    best = float("inf")
    for _ in range(max(1, args.repeat)):
        robot = EmulatedRobot(1)
        seconds = _best_per_call(lambda i: (robot.feed(frame), robot.step(TICK_S * ticks_per_command)),
                                 args.n, 1)
        best = min(best, seconds / ticks_per_command)
    _report([{"benchmark": "emulator", "ticks": args.n * ticks_per_command, "us_per_tick": round(best * 1e6, 2)}],
            args.json, lambda r: f"EmulatedRobot.step: {r['us_per_tick']} us per 10 ms tick while driving "
                                 f"(feed every 10 ticks included; target < 20 us)")
    return 0


def _own_module(module: str):
    """A benchmark kept in a module of its own, imported only when it runs."""
    return lambda argv: importlib.import_module(module).main(argv)


# name -> main(argv): every benchmark but vision and lockstep, which live elsewhere.
BENCHMARKS = {"render": render_main, "planner": planner_main, "emulator": emulator_main,
              "radio": _own_module("fieldnav.apps.bench_radio"), "console": _own_module("fieldnav.apps.bench_console"),
              "loop": _own_module("fieldnav.apps.bench_loop"), "nav": _own_module("fieldnav.apps.bench_nav")}


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    if argv[0] == "vision":
        from fieldnav.services.vision.tools.bench import main as vision_main
        return vision_main(argv[1:])
    if argv[0] == "lockstep":
        return lockstep_main(argv[1:])
    if argv[0] in BENCHMARKS:
        return BENCHMARKS[argv[0]](argv[1:])
    print(f"fieldnav bench: unknown benchmark {argv[0]!r} (vision, lockstep, {', '.join(BENCHMARKS)})", file=sys.stderr)
    return 2
