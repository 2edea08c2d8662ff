"""Makes every picture of README.md and docs/ from the current code.

    python docs/images/make_readme_images.py            (from the repository root, with fieldnav installed)

1. runs ``fieldnav demo`` (the whole loop, emulated, as separate processes) into a
   scratch run folder and takes from it:
   - demo-motion-history.png   the run folder's motion_history.png
   - demo-forces-obstacle.png  its forces_obstacle.png
   - demo-annotated.png        the movie frame where obstacle avoidance weighs most
     (the figure 3.17 overlay: V, VL, VR, θ_DTG, θ_OA, θ_ref)
2. runs docs/images/make_vision_images.py and make_pattern_images.py for the
   pictures of docs/vision.md.

The demo is a real run, so the pictures show what the code does now (e.g. on which
side the robot passes the obstacle); re-run this after changing the controller.
"""
from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2

HERE = Path(__file__).resolve().parent
DEMO_TIMEOUT_S = 300


def most_avoiding_s(trace_csv: Path) -> float | None:
    """The trace time at which obstacle avoidance weighed most, nearest the obstacle among
    equals (the annotated frame shows both angles at work)."""
    best = None
    with trace_csv.open() as f:
        for row in csv.DictReader(f):
            distance = float(row["obs_dist_mm"])
            key = (float(row["weight_oa"]), -distance if math.isfinite(distance) else -math.inf)
            if best is None or key > best[1]:
                best = (float(row["t_s"]), key)
    return None if best is None else best[0]


def movie_frame(movie: Path, t_s: float, fps: float):
    capture = cv2.VideoCapture(str(movie))
    try:
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        capture.set(cv2.CAP_PROP_POS_FRAMES, max(0, min(count - 1, round(t_s * fps))))
        ok, frame = capture.read()
    finally:
        capture.release()
    if not ok:
        raise RuntimeError(f"{movie}: no frame at {t_s:.1f} s")
    return frame


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="fieldnav-readme-") as scratch:
        run = Path(scratch) / "demo"
        print(f"make_readme_images: running fieldnav demo into {run} ...", file=sys.stderr, flush=True)
        demo = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--out", str(run)],
                              stdout=subprocess.PIPE, text=True, timeout=DEMO_TIMEOUT_S)
        summary = json.loads((run / "summary.json").read_text())
        if demo.returncode != 0:
            print(f"make_readme_images: the demo failed (exit {demo.returncode}; failures: "
                  f"{summary.get('failures')}); no picture changed", file=sys.stderr)
            return 1
        shutil.copyfile(run / "motion_history.png", HERE / "demo-motion-history.png")
        shutil.copyfile(run / "forces_obstacle.png", HERE / "demo-forces-obstacle.png")
        movie = next(run.glob("movie.*"))
        t_s = most_avoiding_s(run / "trace.csv")
        fps = summary.get("frame_rate_hz") or 10.0
        frame = movie_frame(movie, t_s if t_s is not None else summary["time_s"] / 2, fps)
        cv2.imwrite(str(HERE / "demo-annotated.png"), frame)
        print(f"make_readme_images: demo {summary['scene']}: reached={summary['reached']} in "
              f"{summary['time_s']} s, min clearance {summary['min_clearance_mm']} mm; annotated frame at "
              f"{t_s:.1f} s", file=sys.stderr)
    for script in ("make_vision_images.py", "make_pattern_images.py"):
        if subprocess.run([sys.executable, str(HERE / script)], stdout=subprocess.DEVNULL).returncode != 0:
            print(f"make_readme_images: {script} failed", file=sys.stderr)
            return 1
    print("make_readme_images: wrote " + ", ".join(sorted(p.name for p in HERE.glob("*.png"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
