"""`fieldnav bench vision`: vision speed against the straightforward pipeline, and accuracy.

Speed: at 640×480 and 1280×960, with 1 and with 11 robots driving on the benchmark
field (``testset.bench_frames``), milliseconds per frame of the windowed pipeline and
of the straightforward full-frame pipeline (HSV of the whole image, one mask per
colour, connected components on each), measured in the same run on the same frames,
and their ratio. Each figure is the process's CPU time (one OpenCV thread, as in
the services, so CPU time is the time the frame takes on an idle core), the best
of several passes over the frames, so that other load on a shared machine
inflates it as little as possible.

``--robots 1,4,11`` picks the team sizes (default 1 and 11). The windowed passes of
one resolution's team sizes are interleaved: a round is one pass over the frames per
team size, one after the other, and ``--passes`` rounds are timed. On a shared or
virtual machine the CPU's speed changes from second to second, so a size measured in
other seconds than the one robot would be compared with another machine; each pass
is instead compared with the one-robot pass of its own round, and the last column
(JSON ``median_paired_ratio_to_one_robot``) is the median over rounds of those
paired ratios. The full-frame passes (``--baseline-passes``, best of) follow.
``--id-patterns``: the robots wear id patterns and vision reads them.

Accuracy (``--accuracy``): the table of ``accuracy.py`` on the generated test set,
then the held-out table (``heldout_accuracy.py``): frames drawn by an independent
generator (``heldout.py``) under each camera effect alone and all at once, with the
scale given and from the patches.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import cv2

from fieldnav.core.lifecycle import robot_id_list
from fieldnav.services.vision.tools import testset
from fieldnav.services.vision.tools.accuracy import evaluate, format_table
from fieldnav.services.vision.tools.heldout_accuracy import evaluate_heldout, format_heldout_table
from fieldnav.services.vision.config import VisionConfig, VisionConfigError, load_vision_config, with_id_patterns
from fieldnav.services.vision.pipeline import VisionPipeline

CONFIGURATIONS = ((640, 480, 1), (640, 480, 11), (1280, 960, 1), (1280, 960, 11))
TEAM_SIZES = (1, 11)
NS_PER_FRAME = 100_000_000  # frames are stamped 100 ms apart (thesis: 10 fps)


def pass_ms_per_frame(config: VisionConfig, frames, mm_per_px: float, robot_ids: list[int],
                     strategy: str) -> float:
    """One timed pass of a fresh pipeline (tracking from the first frame) over the frames."""
    pipeline = VisionPipeline(config, robot_ids=robot_ids, strategy=strategy)
    start = time.process_time()
    for i, frame in enumerate(frames):
        pipeline.process(frame, i * NS_PER_FRAME, i, mm_per_px)
    return (time.process_time() - start) / len(frames) * 1e3


def warm_up(config: VisionConfig, frames, mm_per_px: float, robot_ids: list[int], strategy: str) -> None:
    """One untimed frame makes the colour table for the frames' floor (once per floor
    and thresholds, then kept: see floor_model)."""
    VisionPipeline(config, robot_ids=robot_ids, strategy=strategy).process(frames[0], 0, 0, mm_per_px)


def median_paired_ratio(one_robot_passes: list[float], passes: list[float]) -> float:
    """Median over rounds of each pass's time over the one-robot pass of its round:
    a round slowed as a whole by the machine leaves its ratio as it was."""
    return statistics.median(b / a for a, b in zip(one_robot_passes, passes, strict=True))


def speed(config: VisionConfig, n_frames: int = 20, passes: int = 30,
          configurations=CONFIGURATIONS, id_patterns: bool = False, baseline_passes: int = 3) -> list[dict]:
    """One row per (width, height, robots): both strategies on the same frames. The
    windowed passes of one resolution's team sizes are interleaved round by round
    (see the module docstring); ``median_paired_ratio_to_one_robot`` is None for the
    one-robot row and for every row when 1 is not among the team sizes.
    id_patterns: the robots wear id patterns (and vision reads them)."""
    if id_patterns:
        config = with_id_patterns(config, list(range(1, max(n for _, _, n in configurations) + 1)))
    resolutions = list(dict.fromkeys((w, h) for w, h, _ in configurations))
    rows = []
    for width, height in resolutions:
        team_sizes = [n for w, h, n in configurations if (w, h) == (width, height)]
        benches = {}
        for n_robots in team_sizes:
            scene, frames = testset.bench_frames(width, height, n_robots, n_frames, config.marker)
            benches[n_robots] = (frames, scene.camera.mm_per_px, list(range(1, n_robots + 1)))
            warm_up(config, *benches[n_robots], "windowed")
        timed = {n: [] for n in team_sizes}
        for _ in range(passes):
            for n_robots in team_sizes:
                timed[n_robots].append(pass_ms_per_frame(config, *benches[n_robots], "windowed"))
        for n_robots in team_sizes:
            frames, scale, ids = benches[n_robots]
            warm_up(config, frames, scale, ids, "full_frame")
            baseline = min(pass_ms_per_frame(config, frames, scale, ids, "full_frame")
                           for _ in range(baseline_passes))
            windowed = min(timed[n_robots])
            paired = None
            if 1 in timed and n_robots != 1:
                paired = round(median_paired_ratio(timed[1], timed[n_robots]), 3)
            rows.append({"width": width, "height": height, "robots": n_robots, "ms_per_frame": round(windowed, 4),
                         "baseline_ms_per_frame": round(baseline, 4), "ratio": round(baseline / windowed, 2),
                         "median_paired_ratio_to_one_robot": paired})
    return rows


def accuracy(config: VisionConfig, n_cases: int, seed: int = 0):
    rows = []
    for width, height in testset.RESOLUTIONS:
        cases = testset.accuracy_cases(width, height, n_cases, config.marker, seed)
        rows.append(evaluate(cases, config))
        if (width, height) == testset.RESOLUTIONS[0]:
            rows.append(evaluate(cases, config, scale_given=False))
    return rows


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav bench vision", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON object per line per configuration")
    parser.add_argument("--frames", type=int, default=20, help="frames per configuration (default 20)")
    parser.add_argument("--passes", type=int, default=30,
                        help="speed: interleaved rounds of windowed passes (one per team size; default 30)")
    parser.add_argument("--baseline-passes", type=int, default=3,
                        help="speed: full-frame passes per configuration; the best counts (default 3)")
    parser.add_argument("--accuracy", action="store_true", help="print the accuracy table instead of speed")
    parser.add_argument("--cases", type=int, default=100, help="accuracy: frames per resolution (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="accuracy: test set seed")
    parser.add_argument("--heldout-seeds", type=int, default=10,
                        help="accuracy: held-out frames (seeds) per condition and scale source (default 10)")
    parser.add_argument("--config", help="vision TOML overriding fieldnav/data/vision.toml")
    parser.add_argument("--robots", type=robot_id_list, default=list(TEAM_SIZES), metavar="N,N,...",
                        help="speed: team sizes to measure at each resolution (default 1,11; at most 11)")
    parser.add_argument("--id-patterns", action="store_true",
                        help="speed: the robots wear id patterns ([id_pattern], docs/vision.md) and vision reads them")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.passes < 1 or args.baseline_passes < 1 or args.cases < 1 or args.heldout_seeds < 0:
        print("fieldnav bench vision: --frames, --passes, --baseline-passes and --cases must be >= 1, "
              "--heldout-seeds >= 0", file=sys.stderr)
        return 2
    if not all(1 <= n <= len(testset.bench_loop_centres(11)) for n in args.robots):
        print(f"fieldnav bench vision: --robots: team sizes must be 1-11, got {args.robots}", file=sys.stderr)
        return 2
    try:
        config = load_vision_config(args.config)
    except VisionConfigError as exc:
        print(f"fieldnav bench vision: {exc}", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    if args.accuracy:
        rows = accuracy(config, args.cases, args.seed)
        heldout = evaluate_heldout(config, args.heldout_seeds, first_seed=args.seed) if args.heldout_seeds else []
        if args.json:
            for row in rows + heldout:
                print(json.dumps(row.as_dict()))
        else:
            print(format_table(rows))
            if heldout:
                print()
                print(format_heldout_table(heldout))
        return 0
    configurations = [(w, h, n) for w, h in testset.RESOLUTIONS for n in args.robots]
    rows = speed(config, args.frames, args.passes, configurations, id_patterns=args.id_patterns,
                 baseline_passes=args.baseline_passes)
    if args.json:
        for row in rows:
            print(json.dumps(row))
        return 0
    worn = ", robots wearing id patterns" if args.id_patterns else ""
    print(f"vision CPU ms per frame (windowed: best of {args.passes} interleaved passes over {args.frames} frames, "
          f"full-frame: best of {args.baseline_passes}; one OpenCV thread{worn})")
    print("vs 1 robot: median over the rounds of the pass's cost over the one-robot pass of its round")
    print(f"{'image':>10} {'robots':>6} {'windowed':>9} {'full-frame':>10} {'ratio':>6} {'vs 1 robot':>10}")
    for r in rows:
        paired = r["median_paired_ratio_to_one_robot"]
        versus = f"{paired:>9.2f}x" if paired is not None else f"{'':>10}"
        print(f"{r['width']:>5}x{r['height']:<4} {r['robots']:>6} {r['ms_per_frame']:>9.3f} "
              f"{r['baseline_ms_per_frame']:>10.3f} {r['ratio']:>5.1f}x {versus}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
