"""`fieldnav vision calibrate`: teach vision the camera's geometry and the field's colours.

Geometry. Four or more image points whose field coordinates are known (``--point
u,v,x_mm,y_mm``, e.g. field corners and marks) give the plane homography from image
pixels to the floor (Hartley & Zisserman, "Multiple View Geometry", §4.1, solved by
``cv2.findHomography`` in the least-squares sense). Optional chessboard images
(``--chessboard``) first give the lens intrinsics and distortion (Zhang's method,
``cv2.calibrateCamera``); points are then undistorted before the homography. The
result goes into the ``[geometry]`` table of the output configuration, which the
pipeline then uses instead of the orthographic default.

Colours. Sample pixels of each class — a few points with a radius (``--sample
class:u,v[,r]``) or a label image (``--labels``, same size as the frame, pixel value
k = k-th class of ``fieldnav vision calibrate --list-classes``, 0 = not labelled) —
give each class's thresholds: the hue arc holding the central 98 % of the samples
plus a margin, and saturation and value floors below the darkest and palest samples
(lighting varies by ±30 % across a field; see LEARN_* constants). They go into the
``[threshold.<class>]`` tables of the output configuration.

The output file keeps whatever else it held. An overlay image shows the result:
each class's segmentation painted over the frame, what the pipeline detects with
the new configuration, and the calibrated field grid.
"""
from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path

import cv2
import numpy as np

from fieldnav.services.vision.tools import toml_writer
from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.config import (HUE_MAX, VisionConfig, VisionConfigError,
                                             load_vision_config)
from fieldnav.services.vision.field_mapping import mapping_for
from fieldnav.services.vision.pipeline import VisionPipeline

EXIT_BAD_INPUT = 2
HUE_RANGE = HUE_MAX + 1           # OpenCV hue is a circle of 180 half-degrees
LEARN_PERCENTILE = 1.0            # samples outside the central 98 % are ignored as outliers
LEARN_HUE_MARGIN = 4              # half-degrees added on each side of the sampled hue arc
LEARN_SAT_FACTOR = 0.6            # sat_min = this × the 1st-percentile saturation
LEARN_VAL_FACTOR = 0.5            # val_min = this × the 1st-percentile value (shadows, vignetting)
LEARN_MIN_SAMPLES = 5             # pixels per class at the least
DEFAULT_SAMPLE_RADIUS_PX = 3
GRID_STEP_MM = 250.0              # overlay: field grid spacing
DISPLAY_BGR = {"rear_patch": (0, 255, 0), "front_patch": (255, 0, 0), "goal": (0, 165, 255),
               "obstacle": (0, 0, 255)}
ID_DISPLAY_BGR = (255, 0, 255)


class CalibrationError(ValueError):
    """Bad calibration input; the message says which argument and why."""


# --- geometry --------------------------------------------------------------------------

def parse_point(text: str) -> tuple[float, float, float, float]:
    try:
        u, v, x, y = (float(p) for p in text.split(","))
    except ValueError:
        raise CalibrationError(f"--point {text!r}: expected u,v,x_mm,y_mm (four numbers)") from None
    return u, v, x, y


def lens_from_chessboards(paths: list[str], inner_corners: tuple[int, int], square_mm: float):
    """Camera matrix, distortion coefficients and RMS reprojection error (px) from
    chessboard views (Zhang 2000, via cv2.calibrateCamera)."""
    cols, rows = inner_corners
    board = np.zeros((rows * cols, 3), np.float32)
    board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_mm
    object_points, image_points, size = [], [], None
    for path in paths:
        grey = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if grey is None:
            raise CalibrationError(f"--chessboard {path}: cannot read as an image")
        if size is not None and grey.shape[::-1] != size:
            raise CalibrationError(f"--chessboard {path}: size {grey.shape[::-1]} differs from {size}")
        size = grey.shape[::-1]
        found, corners = cv2.findChessboardCorners(grey, (cols, rows))
        if not found:
            raise CalibrationError(f"--chessboard {path}: no {cols}x{rows} inner-corner chessboard found")
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01))
        object_points.append(board)
        image_points.append(corners)
    if len(paths) < 3:
        raise CalibrationError(f"--chessboard: need at least 3 views, got {len(paths)}")
    # k3 stays 0: with a few views it overfits the image corners (a common OpenCV practice
    # for ordinary lenses); k1, k2 and tangential p1, p2 are estimated.
    rms, k, dist, _, _ = cv2.calibrateCamera(object_points, image_points, size, None, None,
                                             flags=cv2.CALIB_FIX_K3)
    return k, dist.ravel(), float(rms)


def fit_homography(image_px: np.ndarray, field_mm: np.ndarray, k=None, dist=None):
    """Homography from (undistorted) image pixels to field mm, and the RMS error in
    mm of the points mapped through it."""
    if len(image_px) < 4:
        raise CalibrationError(f"--point: need at least 4 points, got {len(image_px)}")
    pts = np.asarray(image_px, dtype=np.float64).reshape(-1, 1, 2)
    if dist is not None:
        pts = cv2.undistortPoints(pts, k, dist, P=k)
    h, _ = cv2.findHomography(pts, np.asarray(field_mm, dtype=np.float64).reshape(-1, 1, 2), 0)
    if h is None or abs(np.linalg.det(h)) < 1e-12:
        raise CalibrationError("--point: the points do not determine a homography (collinear or repeated?)")
    mapped = cv2.perspectiveTransform(pts, h).reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((mapped - np.asarray(field_mm)) ** 2, axis=1))))
    return h / h[2, 2], rms


# --- colours ---------------------------------------------------------------------------

def parse_sample(text: str, classes: list[str]) -> tuple[str, float, float, float]:
    name, _, rest = text.partition(":")
    if name not in classes:
        raise CalibrationError(f"--sample {text!r}: unknown class {name!r} (classes: {', '.join(classes)})")
    try:
        values = [float(p) for p in rest.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3):
        raise CalibrationError(f"--sample {text!r}: expected class:u,v or class:u,v,radius_px")
    u, v = values[:2]
    return name, u, v, values[2] if len(values) == 3 else DEFAULT_SAMPLE_RADIUS_PX


def sampled_hsv(image: np.ndarray, samples: list[tuple[str, float, float, float]]) -> dict[str, np.ndarray]:
    """HSV pixels of each class within each sample's radius."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    vv, uu = np.mgrid[0:image.shape[0], 0:image.shape[1]]
    out: dict[str, list[np.ndarray]] = {}
    for name, u, v, r in samples:
        if not (0 <= u < image.shape[1] and 0 <= v < image.shape[0]):
            raise CalibrationError(f"--sample {name}:{u:g},{v:g}: outside the {image.shape[1]}x{image.shape[0]} image")
        inside = (uu - u) ** 2 + (vv - v) ** 2 <= r * r
        out.setdefault(name, []).append(hsv[inside])
    return {name: np.concatenate(parts) for name, parts in out.items()}


def labelled_hsv(image: np.ndarray, labels: np.ndarray, classes: list[str]) -> dict[str, np.ndarray]:
    if labels.shape[:2] != image.shape[:2]:
        raise CalibrationError(f"--labels: size {labels.shape[1]}x{labels.shape[0]} differs from the frame's "
                               f"{image.shape[1]}x{image.shape[0]}")
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    out = {}
    for k, name in enumerate(classes, start=1):
        picked = hsv[labels == k]
        if len(picked):
            out[name] = picked
    unknown = set(np.unique(labels).tolist()) - set(range(len(classes) + 1))
    if unknown:
        raise CalibrationError(f"--labels: values {sorted(unknown)} name no class (1..{len(classes)})")
    return out


def learn_threshold(hsv: np.ndarray) -> dict[str, int]:
    """Thresholds that hold the sampled pixels with room for lighting changes.

    Hue is circular: the samples' circular mean (Fisher, "Statistical Analysis of
    Circular Data", §2.2) is the centre, and the arc spans the 1st to 99th
    percentile of the signed hue differences from it, plus LEARN_HUE_MARGIN."""
    if len(hsv) < LEARN_MIN_SAMPLES:
        raise CalibrationError(f"only {len(hsv)} sample pixels (need {LEARN_MIN_SAMPLES})")
    hue = hsv[:, 0].astype(float)
    angle = hue * 2 * math.pi / HUE_RANGE
    centre = math.atan2(np.sin(angle).mean(), np.cos(angle).mean()) * HUE_RANGE / (2 * math.pi)
    offset = (hue - centre + HUE_RANGE / 2) % HUE_RANGE - HUE_RANGE / 2
    low, high = np.percentile(offset, [LEARN_PERCENTILE, 100 - LEARN_PERCENTILE])
    hue_min = int(math.floor(centre + low - LEARN_HUE_MARGIN)) % HUE_RANGE
    hue_max = int(math.ceil(centre + high + LEARN_HUE_MARGIN)) % HUE_RANGE
    sat = np.percentile(hsv[:, 1], LEARN_PERCENTILE)
    val = np.percentile(hsv[:, 2], LEARN_PERCENTILE)
    return {"hue_min": hue_min, "hue_max": hue_max, "sat_min": int(sat * LEARN_SAT_FACTOR),
            "val_min": int(val * LEARN_VAL_FACTOR)}


# --- output ----------------------------------------------------------------------------

def update_config_file(path: Path, geometry: dict | None, thresholds: dict[str, dict] | None,
                       id_classes: dict[str, int]) -> None:
    """Write geometry and thresholds into the TOML at path, keeping its other content."""
    data = tomllib.loads(path.read_text()) if path.exists() else {}
    if geometry is not None:
        data["geometry"] = geometry
    for name, t in (thresholds or {}).items():
        if name in id_classes:
            patch = next((p for p in data.get("id_patch", []) if p.get("robot_id") == id_classes[name]), None)
            if patch is None:
                raise CalibrationError(f"{path}: no [[id_patch]] with robot_id = {id_classes[name]} to update")
            patch.update(t)
        else:
            data.setdefault("threshold", {})[name] = t
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(toml_writer.dumps(data, "Vision configuration; geometry and thresholds written by "
                                           "`fieldnav vision calibrate`."))
    tmp.replace(path)  # atomic: a running vision service never reads half a file


def overlay(image: np.ndarray, config: VisionConfig, mm_per_px: float) -> np.ndarray:
    """The frame with each colour class painted over it, the detections outlined, and
    the field grid if the configuration is calibrated."""
    out = image.copy()
    classifier = ColourClassifier(config.colour_classes())
    bits = classifier.classify(image)
    for name in classifier.names:
        mask = classifier.mask(bits, name) > 0
        colour = np.array(DISPLAY_BGR.get(name, ID_DISPLAY_BGR), dtype=np.float32)
        out[mask] = (0.35 * out[mask] + 0.65 * colour).astype(np.uint8)
    height, width = image.shape[:2]
    poses = VisionPipeline(config, robot_ids=list(range(1, 12))).process(image, 0, 0, mm_per_px)
    mapping = mapping_for(config.geometry, width, height, poses.mm_per_px or None)
    if mapping is None:
        return out
    to_px = lambda pts: np.round(mapping.to_image(np.asarray(pts, dtype=float))).astype(np.int32)
    if config.geometry.homography is not None:
        corners = mapping.to_field(np.array([[0, 0], [width - 1, 0], [0, height - 1], [width - 1, height - 1]]))
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        for x in np.arange(math.floor(lo[0] / GRID_STEP_MM), math.ceil(hi[0] / GRID_STEP_MM) + 1) * GRID_STEP_MM:
            cv2.polylines(out, [to_px([(x, y) for y in np.linspace(lo[1], hi[1], 40)])], False, (255, 255, 255), 1,
                          cv2.LINE_AA)
        for y in np.arange(math.floor(lo[1] / GRID_STEP_MM), math.ceil(hi[1] / GRID_STEP_MM) + 1) * GRID_STEP_MM:
            cv2.polylines(out, [to_px([(x, y) for x in np.linspace(lo[0], hi[0], 40)])], False, (255, 255, 255), 1,
                          cv2.LINE_AA)
        (cu, cv), = to_px([(0.0, 0.0)])
        cv2.circle(out, (int(cu), int(cv)), 4, (255, 255, 255), -1)
    m = config.marker
    for r in poses.robots:
        if r.missing:
            continue
        ring = [(r.x_mm + m.body_radius_mm * math.cos(a), r.y_mm + m.body_radius_mm * math.sin(a))
                for a in np.linspace(0, 2 * math.pi, 36)]
        cv2.polylines(out, [to_px(ring)], True, (255, 255, 0), 2, cv2.LINE_AA)
        tip = (r.x_mm + 1.6 * m.body_radius_mm * math.cos(r.theta_rad), r.y_mm + 1.6 * m.body_radius_mm * math.sin(r.theta_rad))
        a, b = to_px([(r.x_mm, r.y_mm), tip])
        cv2.arrowedLine(out, tuple(int(v) for v in a), tuple(int(v) for v in b), (255, 255, 0), 2, cv2.LINE_AA)
    for o in poses.obstacles:
        cv2.polylines(out, [to_px(o.contour_mm)], True, (0, 255, 255), 2, cv2.LINE_AA)
    if poses.goal is not None:
        (gu, gv), = to_px([(poses.goal.x_mm, poses.goal.y_mm)])
        cv2.drawMarker(out, (int(gu), int(gv)), (255, 255, 255), cv2.MARKER_CROSS, 18, 2)
    return out


# --- command line ----------------------------------------------------------------------

def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav vision calibrate", description=__doc__.splitlines()[0])
    parser.add_argument("--image", help="a camera frame of the field (PNG, JPEG, ...)")
    parser.add_argument("--out", help="configuration file to write into (created if missing; other content kept)")
    parser.add_argument("--config", help="configuration to start from (default: --out if it exists, else defaults)")
    g = parser.add_argument_group("geometry")
    g.add_argument("--point", action="append", default=[], metavar="U,V,X,Y",
                   help="an image pixel and its field position in mm (repeat, at least 4)")
    g.add_argument("--chessboard", nargs="+", default=[], metavar="IMAGE",
                   help="chessboard views for lens intrinsics and distortion (at least 3)")
    g.add_argument("--board", default="9x6", help="chessboard inner corners, COLSxROWS (default 9x6)")
    g.add_argument("--square-mm", type=float, default=25.0, help="chessboard square size (default 25 mm)")
    c = parser.add_argument_group("colours")
    c.add_argument("--sample", action="append", default=[], metavar="CLASS:U,V[,R]",
                   help="pixels of a colour class within R px of (u, v) (repeat)")
    c.add_argument("--labels", help="label image: pixel value k marks the k-th class, 0 unlabelled")
    c.add_argument("--list-classes", action="store_true", help="print the colour classes and their label values")
    parser.add_argument("--overlay", help="write the segmentation overlay image here "
                                          "(default: next to --out, named <out>_overlay.png)")
    parser.add_argument("--mm-per-px", type=float, default=0.0,
                        help="overlay only: orthographic scale when there is no geometry (0: from the patches)")
    args = parser.parse_args(argv)
    try:
        start = args.config or (args.out if args.out and Path(args.out).exists() else None)
        config = load_vision_config(start)
        classes = [name for name, _ in config.colour_classes()]
        if args.list_classes:
            for k, name in enumerate(classes, start=1):
                print(f"{k} {name}")
            return 0
        if not args.image or not args.out:
            raise CalibrationError("--image and --out are required")
        image = cv2.imread(args.image, cv2.IMREAD_COLOR)
        if image is None:
            raise CalibrationError(f"--image {args.image}: cannot read as an image")
        out = Path(args.out)
        geometry = thresholds = None
        if args.point or args.chessboard:
            geometry = _geometry(args, image)
        if args.sample or args.labels:
            thresholds = _thresholds(args, image, classes)
        if geometry is None and thresholds is None:
            raise CalibrationError("nothing to calibrate: give --point (geometry) and/or --sample/--labels (colours)")
        id_classes = {f"id_{p.robot_id}": p.robot_id for p in config.id_patches}
        if start and Path(start).resolve() != out.resolve() and Path(start).exists() and not out.exists():
            out.write_text(Path(start).read_text())
        update_config_file(out, geometry, thresholds, id_classes)
        config = load_vision_config(out)
        picture = overlay(image, config, args.mm_per_px)
        overlay_path = Path(args.overlay) if args.overlay else out.with_name(out.stem + "_overlay.png")
        if not cv2.imwrite(str(overlay_path), picture):
            raise CalibrationError(f"--overlay {overlay_path}: cannot write")
    except (CalibrationError, VisionConfigError) as exc:
        print(f"fieldnav vision calibrate: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if geometry is not None:
        print(f"geometry: homography from {len(args.point)} points, RMS {geometry['rms_mm']:.3f} mm on them"
              + (f"; lens from {len(args.chessboard)} chessboard views" if args.chessboard else ""))
    for name, t in (thresholds or {}).items():
        print(f"threshold.{name}: hue {t['hue_min']}-{t['hue_max']}, sat >= {t['sat_min']}, val >= {t['val_min']}")
    print(f"wrote {out} and {overlay_path}")
    return 0


def _geometry(args, image: np.ndarray) -> dict:
    points = [parse_point(p) for p in args.point]
    k = dist = None
    result: dict = {}
    if args.chessboard:
        try:
            cols, rows = (int(v) for v in args.board.lower().split("x"))
        except ValueError:
            raise CalibrationError(f"--board {args.board!r}: expected COLSxROWS, e.g. 9x6") from None
        k, dist, lens_rms = lens_from_chessboards(args.chessboard, (cols, rows), args.square_mm)
        result["camera_matrix"] = k.tolist()
        result["distortion"] = dist.tolist()
    image_px = np.array([p[:2] for p in points])
    field_mm = np.array([p[2:] for p in points])
    h, rms = fit_homography(image_px, field_mm, k, dist)
    result.update(homography=h.tolist(), image_points=image_px.tolist(), field_points_mm=field_mm.tolist(),
                  rms_mm=rms)
    return result


def _thresholds(args, image: np.ndarray, classes: list[str]) -> dict[str, dict]:
    pixels: dict[str, list[np.ndarray]] = {}
    if args.labels:
        labels = cv2.imread(args.labels, cv2.IMREAD_GRAYSCALE)
        if labels is None:
            raise CalibrationError(f"--labels {args.labels}: cannot read as an image")
        for name, hsv in labelled_hsv(image, labels, classes).items():
            pixels.setdefault(name, []).append(hsv)
    if args.sample:
        for name, hsv in sampled_hsv(image, [parse_sample(s, classes) for s in args.sample]).items():
            pixels.setdefault(name, []).append(hsv)
    out = {}
    for name, parts in pixels.items():
        try:
            out[name] = learn_threshold(np.concatenate(parts))
        except CalibrationError as exc:
            raise CalibrationError(f"class {name}: {exc}") from None
    return out
