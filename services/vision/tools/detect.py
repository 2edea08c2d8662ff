"""`fieldnav detect IMAGE`: run the vision pipeline on one image file.

Prints one JSON object: every robot found (id, x_mm, y_mm, theta_rad), the ids
expected but not found (``missing``), goal ({x_mm, y_mm} or null) and obstacles
(x_mm, y_mm, radius_mm, contour_mm). With --bench N it also times both pipeline
strategies on the image (stderr).

Ids: with id patches or id patterns configured (``[[id_patch]]`` or ``[id_pattern]
robots`` in the vision config) a robot's id is the one its patch or pattern names. Without them one image cannot tell robots apart, so they are numbered in
field order — from the top of the field down (largest y first), left to right where
two are level within a robot's radius — onto the ids of ``--robots`` (default 1, 2, 3, …).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
import time

import cv2
import msgspec

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.lifecycle import robot_id_list
from fieldnav.services.vision.config import VisionConfigError, load_vision_config
from fieldnav.services.vision.pipeline import VisionPipeline

EXIT_BAD_INPUT = 2


MAX_TEAM = 11                     # robots one image is searched for when no ids are named (a soccer team)


def field_order(robots: list) -> list:
    """Top of the field first, then left to right on a row (rows a robot radius high)."""
    return sorted(robots, key=lambda r: (-round(r.y_mm / ROBOT_RADIUS_MM), r.x_mm))


def name_robots(poses, expected: list[int] | None, by_patch: bool) -> tuple[list, list[int]]:
    """(robots found with their ids, expected ids not found)."""
    found = [r for r in poses.robots if not r.missing]
    if by_patch:
        named = found if expected is None else [r for r in found if r.id in expected]
        seen = {r.id for r in named}
        return named, [i for i in (expected or []) if i not in seen]
    ids = expected if expected is not None else list(range(1, len(found) + 1))
    ordered = field_order(found)
    named = [msgspec.structs.replace(r, id=i) for r, i in zip(ordered, ids)]
    return named, ids[len(named):]


def detections_json(poses, expected: list[int] | None = None, by_patch: bool = False, report=None) -> dict:
    """The frame's finds; with no scale known (``scale_known`` false) no millimetres at
    all, and what was seen only in pixels (``pixels``)."""
    robots, missing = name_robots(poses, expected, by_patch)
    out = {
        "robots": [{"id": r.id, "x_mm": r.x_mm, "y_mm": r.y_mm, "theta_rad": r.theta_rad} for r in robots],
        "missing": missing,
        "goal": None if poses.goal is None else {"x_mm": poses.goal.x_mm, "y_mm": poses.goal.y_mm},
        "obstacles": [{"x_mm": o.x_mm, "y_mm": o.y_mm, "radius_mm": o.radius_mm, "contour_mm": o.contour_mm}
                      for o in poses.obstacles],
        "mm_per_px": poses.mm_per_px,
        "scale_known": poses.valid,
    }
    if report is not None:
        out["scale_source"] = report.scale_source
        if report.scale is not None:
            out["mm_per_px_sigma"] = report.scale.sigma_mm_per_px
        out["pixels"] = {"robots": report.robots_px, "edge_cut_robots": report.edge_cut_px,
                         "goal": report.goal_px, "obstacles": report.obstacles_px}
    return out


def bench(image, config, mm_per_px: float, frames: int) -> dict[str, float]:
    """Milliseconds per frame for each strategy on this image (the better of 3 runs)."""
    out = {}
    for strategy in ("full_frame", "windowed"):
        pipeline = VisionPipeline(config, strategy=strategy)
        best = float("inf")
        for _ in range(3):
            start = time.perf_counter()
            for i in range(frames):
                pipeline.process(image, i * 100_000_000, i, mm_per_px)
            best = min(best, (time.perf_counter() - start) / frames * 1e3)
        out[strategy] = best
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav detect", description="Find robots, goal and obstacles in an image.")
    parser.add_argument("image", help="image file (PNG, JPEG, ...), BGR colour")
    parser.add_argument("--mm-per-px", type=float, default=0.0,
                        help="known scale; 0 (default) measures it from the robots' patch spacing "
                             "(two robots or more whose spacings agree: one alone gives no millimetres)")
    parser.add_argument("--config", help="vision TOML overriding fieldnav/data/vision.toml")
    parser.add_argument("--robots", type=robot_id_list, metavar="ID,ID,...",
                        help="the robot ids expected in the image (default: every robot found, numbered 1, 2, …)")
    parser.add_argument("--json", action="store_true", help="print JSON (the only output format)")
    parser.add_argument("--bench", type=int, default=0, metavar="N",
                        help="also time N frames of each strategy and report ms/frame on stderr")
    args = parser.parse_args(argv)
    if args.mm_per_px < 0:
        print(f"fieldnav detect: --mm-per-px must be >= 0, got {args.mm_per_px:g}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        config = load_vision_config(args.config)
    except VisionConfigError as exc:
        print(f"fieldnav detect: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not Path(args.image).is_file():  # before imread, which would also print its own warning
        print(f"fieldnav detect: {args.image}: file not found", file=sys.stderr)
        return EXIT_BAD_INPUT
    image = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if image is None:
        print(f"fieldnav detect: {args.image}: cannot read as an image", file=sys.stderr)
        return EXIT_BAD_INPUT
    worn = [p.robot_id for p in config.id_patches] + list(config.marker.id_pattern.robots
                                                            if config.marker.id_pattern is not None else [])
    by_patch = bool(worn)
    search_ids = args.robots if by_patch and args.robots else (
        worn if by_patch else list(range(1, 1 + max(MAX_TEAM, len(args.robots or [])))))
    pipeline = VisionPipeline(config, robot_ids=search_ids)
    poses = pipeline.process(image, stamp_ns=0, seq=0, mm_per_px=args.mm_per_px)
    print(json.dumps(detections_json(poses, args.robots, by_patch, pipeline.report)))
    if args.bench > 0:
        figures = bench(image, config, args.mm_per_px, args.bench)
        print(" ".join(f"{k}={v:.3f}ms/frame" for k, v in figures.items())
              + f" speedup={figures['full_frame'] / figures['windowed']:.1f}x", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
