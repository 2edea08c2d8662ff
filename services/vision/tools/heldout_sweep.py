"""A long sweep of one held-out condition with the scale given, for the rare misses
that ten seeds do not show (issue #15: robots missed in about 1 of 150 frames of all
the effects at once).

    python -m fieldnav.services.vision.tools.heldout_sweep [--condition "all at once"]
        [--seeds 250] [--first-seed 0] [--frames 4] [--list]

Frames 0 … frames-1 of each seed (``heldout.heldout_frame``), each by a fresh
pipeline with the camera's mm per pixel, scored as in ``heldout_accuracy``; prints
that table's row and, with ``--list``, every missed or phantom robot, goal and
obstacle by seed and frame; progress every ten seeds on stderr (each run gives the same figures: everything is a pure
function of the seeds).
"""
from __future__ import annotations

import argparse
import sys

import cv2

from fieldnav.services.vision.config import VisionConfigError, load_vision_config
from fieldnav.services.vision.tools.heldout import CONDITIONS
from fieldnav.services.vision.tools.heldout_accuracy import evaluate_frames_given, format_heldout_table


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m fieldnav.services.vision.tools.heldout_sweep",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--condition", default="all at once", help="a held-out condition (default: all at once)")
    parser.add_argument("--seeds", type=int, default=250, help="seeds (default 250)")
    parser.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--frames", type=int, default=4, help="frames per seed (default 4)")
    parser.add_argument("--list", action="store_true", help="list each frame with a miss or a phantom")
    parser.add_argument("--config", help="vision TOML overriding fieldnav/data/vision.toml")
    args = parser.parse_args(argv)
    if args.condition not in CONDITIONS:
        print(f"heldout_sweep: --condition must be one of: {', '.join(CONDITIONS)}; got {args.condition!r}",
              file=sys.stderr)
        return 2
    if args.seeds < 1 or args.frames < 1 or args.first_seed < 0:
        print("heldout_sweep: --seeds and --frames must be >= 1, --first-seed >= 0", file=sys.stderr)
        return 2
    try:
        config = load_vision_config(args.config)
    except VisionConfigError as exc:
        print(f"heldout_sweep: {exc}", file=sys.stderr)
        return 2
    cv2.setNumThreads(1)

    def progress(done: int, total: int) -> None:
        if done % 10 == 0 or done == total:
            print(f"heldout_sweep: {done}/{total} seeds", file=sys.stderr, flush=True)

    row, faults = evaluate_frames_given(args.condition, config, args.seeds, args.frames, args.first_seed, progress)
    print(format_heldout_table([row]))
    if args.list:
        for seed, frame, what in faults:
            print(f"seed {seed} frame {frame}: {what}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
