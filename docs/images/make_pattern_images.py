"""Makes docs/images/id-patterns.png, the id patterns of docs/vision.md ("Many robots").

    python docs/images/make_pattern_images.py            (from the repository root, with fieldnav installed)

Left: every pattern, 1 to 16, drawn by the emulated camera (field_emu/render.py) on a
robot heading up the image, at 1 mm per pixel, with its number and its colour bits
(slots 0-3; 1 = colour 1); the first names the slots. Right: eleven robots wearing
patterns 1-11 in a 640×480 camera frame at 3 mm/px, each ringed and labelled with the
id vision read from it (services/vision/stages/identity.py).
"""
from __future__ import annotations

import math
import sys
import tomllib
from pathlib import Path

import cv2
import numpy as np

from fieldnav.core.scene import parse_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.config import default_config_text, parse_vision_config
from fieldnav.services.vision.id_patterns import MAX_PATTERNS
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.tools import testset

HERE = Path(__file__).resolve().parent
CELL_PX = 220            # one pattern's cell, at 1 mm/px
COLUMNS = 4
TEXT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)


def team_config(robots):
    data = tomllib.loads(default_config_text())
    data["id_pattern"]["robots"] = list(robots)
    return parse_vision_config(data, "make_pattern_images")


def pattern_sheet() -> np.ndarray:
    """Patterns 1-16 on robots heading up, 1 mm/px; robot id = pattern number here."""
    config = team_config(range(1, MAX_PATTERNS + 1))
    rows = MAX_PATTERNS // COLUMNS
    width, height = COLUMNS * CELL_PX, rows * CELL_PX
    scene = parse_scene({"camera": {"width_px": width, "height_px": height, "mm_per_px": 1.0,
                                    "floor_bgr": [235, 235, 235]},
                         "robots": [{"id": 1, "x_mm": 0.0, "y_mm": 0.0, "goal_mm": [0.0, 0.0]}]},
                        "pattern sheet")
    centres = {p: ((p - 1) % COLUMNS * CELL_PX + CELL_PX / 2 - width / 2,
                   height / 2 - ((p - 1) // COLUMNS * CELL_PX + CELL_PX / 2 - 14)) for p in range(1, MAX_PATTERNS + 1)}
    image = Renderer(scene, config.marker).render([(x, y, math.pi / 2, p) for p, (x, y) in centres.items()], 0.0)
    pattern = config.marker.id_pattern
    for p, (x, y) in centres.items():
        u, v = int(x + width / 2), int(height / 2 - y)
        bits = "".join(str(colour) for _, _, colour in pattern.dots(p))
        label = f"{p}: {bits}"
        size, _ = cv2.getTextSize(label, TEXT, 0.55, 1)
        cv2.putText(image, label, (u - size[0] // 2, v + 106), TEXT, 0.55, INK, 1, cv2.LINE_AA)
        if p == 1:   # name the slots: ahead is up, left is left
            for k, (ahead, left, _) in enumerate(pattern.dots(p)):
                cv2.putText(image, str(k), (int(u - left * 1.0) - 5, int(v - ahead * 1.0) + 5), TEXT, 0.5,
                            (255, 255, 255), 2, cv2.LINE_AA)
    return image


def team_frame() -> np.ndarray:
    """Eleven patterned robots as the camera sees them, and the ids vision reads."""
    config = team_config(range(1, 12))
    scene = testset.bench_scene(640, 480)
    poses = [(x, y, 0.9 * k + 0.3, k + 1) for k, (x, y) in enumerate(testset.bench_loop_centres(11))]
    image = Renderer(scene, config.marker, seed=3).render(poses, 0.0)
    seen = VisionPipeline(config, robot_ids=list(range(1, 12))).process(image, 0, 0, scene.camera.mm_per_px)
    out = image.copy()
    for r in seen.robots:
        if r.missing:
            continue
        u, v = 320 + r.x_mm / scene.camera.mm_per_px, 240 - r.y_mm / scene.camera.mm_per_px
        cv2.circle(out, (int(u), int(v)), 33, (255, 255, 0), 2, cv2.LINE_AA)
        cv2.putText(out, str(r.id), (int(u) + 26, int(v) - 26), TEXT, 0.7, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, str(r.id), (int(u) + 26, int(v) - 26), TEXT, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main() -> int:
    sheet, frame = pattern_sheet(), team_frame()
    scale = sheet.shape[0] / frame.shape[0]
    frame = cv2.resize(frame, (int(frame.shape[1] * scale), sheet.shape[0]), interpolation=cv2.INTER_AREA)
    gap = np.full((sheet.shape[0], 16, 3), 255, np.uint8)
    path = HERE / "id-patterns.png"
    cv2.imwrite(str(path), np.hstack((sheet, gap, frame)))
    print(f"make_pattern_images: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
