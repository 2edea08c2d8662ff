"""Makes the pictures of docs/vision.md and prints the commands of its walkthrough.

    /work/venv/bin/python docs/images/make_vision_images.py

The frame is rendered by the field emulator and then seen through a tilted camera
(a perspective warp), on a field painted in other colours than the defaults, under
uneven light, with white tape crosses at known field positions. The walkthrough
calibrates geometry from the crosses and colours from a few clicked points.
"""
from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path

import cv2
import numpy as np

from fieldnav.core.scene import parse_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.tools import calibrate
from fieldnav.services.vision.config import MarkerConfig

HERE = Path(__file__).resolve().parent
MM_PER_PX = 3.0
TAPE_MM = [(-800.0, -600.0), (800.0, -600.0), (800.0, 600.0), (-800.0, 600.0), (0.0, 0.0), (0.0, 600.0)]
ROBOTS = [(-420.0, -250.0, 0.6, 1), (250.0, 280.0, -2.4, 2)]
GOAL = (650.0, -380.0)
PAINT = MarkerConfig(rear_patch_bgr=(200, 50, 200), front_patch_bgr=(200, 200, 40),
                     goal_bgr=(40, 220, 230), obstacle_bgr=(220, 60, 120))
TILT = cv2.getPerspectiveTransform(np.float32([[0, 0], [639, 0], [639, 479], [0, 479]]),
                                   np.float32([[60, 25], [600, 45], [635, 470], [15, 455]]))


def ortho_px(x: float, y: float) -> tuple[float, float]:
    return 320 + x / MM_PER_PX, 240 - y / MM_PER_PX


def seen_px(x: float, y: float) -> tuple[float, float]:
    (u, v), = cv2.perspectiveTransform(np.float64([[ortho_px(x, y)]]), TILT)[0]
    return float(u), float(v)


def main() -> int:
    scene = parse_scene({
        "camera": {"mm_per_px": MM_PER_PX, "noise_sigma": 3.0, "gradient": 0.3, "vignette": 0.25,
                   "floor_bgr": [170, 195, 215]},
        "robot": {"id": 1, "x_mm": ROBOTS[0][0], "y_mm": ROBOTS[0][1]},
        "goal": {"x_mm": GOAL[0], "y_mm": GOAL[1]},
        "obstacles": [{"shape": "circle", "center_mm": [-50.0, 150.0], "radius_mm": 110.0},
                      {"shape": "rect", "center_mm": [420.0, -40.0], "size_mm": [240.0, 60.0], "angle_deg": 35.0},
                      {"shape": "polygon", "points_mm": [[-700, 250], [-480, 250], [-480, 310], [-640, 310],
                                                         [-640, 470], [-700, 470]]}],
    }, "doc")
    ortho = Renderer(scene, PAINT, seed=11).render(ROBOTS, 0.0)
    for x, y in TAPE_MM:
        u, v = (int(round(c)) for c in ortho_px(x, y))
        cv2.drawMarker(ortho, (u, v), (245, 245, 245), cv2.MARKER_CROSS, 14, 3)
    frame = cv2.warpPerspective(ortho, TILT, (640, 480), flags=cv2.INTER_LINEAR, borderValue=(60, 60, 60))
    frame_path = HERE / "vision-frame.png"
    cv2.imwrite(str(frame_path), frame)

    out = Path("/tmp/fieldnav-doc-vision.toml")
    out.unlink(missing_ok=True)
    geometry = ["--image", "docs/images/vision-frame.png", "--out", "field.toml"]
    for x, y in TAPE_MM:
        u, v = seen_px(x, y)
        geometry += ["--point", f"{u:.1f},{v:.1f},{x:g},{y:g}"]
    off = PAINT.patch_offset_mm
    clicks = []
    for x, y, th, _ in ROBOTS:
        clicks += [("rear_patch", x - off * math.cos(th), y - off * math.sin(th)),
                   ("front_patch", x + off * math.cos(th), y + off * math.sin(th))]
    clicks += [("goal", *GOAL), ("obstacle", -50.0, 150.0), ("obstacle", 420.0, -40.0), ("obstacle", -670.0, 360.0)]
    colours = ["--image", "docs/images/vision-frame.png", "--out", "field.toml"]
    for name, x, y in clicks:
        u, v = seen_px(x, y)
        colours += ["--sample", f"{name}:{u:.0f},{v:.0f},4"]

    def run(argv, overlay: Path):
        real = [str(frame_path) if a == "docs/images/vision-frame.png" else str(out) if a == "field.toml" else a
                for a in argv]
        if calibrate.main(real + ["--overlay", str(overlay)]) != 0:
            raise SystemExit("calibration failed")
        print("fieldnav vision calibrate " + " ".join(shlex.quote(a) for a in argv))

    run(geometry, HERE / "vision-geometry.png")
    run(colours, HERE / "vision-calibrated.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
