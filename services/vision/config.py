"""Vision configuration: the painted marker and the segmentation thresholds.

Defaults live in ``fieldnav/data/vision.toml``; a user file given with ``--config``
overrides any field it names and keeps the defaults for the rest. Errors name the
file and the field (``file: threshold.goal.hue_max: must be <= 179, got 200``).
"""
from __future__ import annotations

import functools

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.tomlfields import FieldError, Table, load_toml
from fieldnav.services.vision.id_patterns import MAX_PATTERNS, PATTERN_CLASSES, IdPatterns

HUE_MAX = 179  # OpenCV 8-bit HSV: hue is half degrees, 0-179


class VisionConfigError(FieldError):
    """A vision configuration file is malformed; the message names the file and field."""


@dataclass(frozen=True)
class MarkerConfig:
    """How the field is painted: the robot's marker geometry and every object's colour."""

    body_radius_mm: float = ROBOT_RADIUS_MM
    patch_offset_mm: float = 40.0
    patch_radius_mm: float = 25.0
    body_bgr: tuple[int, int, int] = (30, 30, 30)
    rear_patch_bgr: tuple[int, int, int] = (60, 170, 50)
    front_patch_bgr: tuple[int, int, int] = (200, 100, 30)
    goal_bgr: tuple[int, int, int] = (0, 120, 240)
    obstacle_bgr: tuple[int, int, int] = (40, 40, 200)
    # Optional per-robot id patches (thesis 3.3.1 identifies robots by association
    # alone; a colour makes identity survive a robot being lost and found again).
    id_patch_offset_mm: float = 55.0   # id patch centre, left of the heading
    id_patch_radius_mm: float = 18.0
    id_patches: tuple[tuple[int, tuple[int, int, int]], ...] = ()  # (robot_id, bgr)
    # Optional SSL-style id patterns (id_patterns.py): four dots in two colours per robot.
    id_pattern: IdPatterns | None = None

    def id_patch_bgr(self, robot_id: int | None) -> tuple[int, int, int] | None:
        for rid, bgr in self.id_patches:
            if rid == robot_id:
                return bgr
        return None

    @property
    def patch_spacing_mm(self) -> float:
        """Distance between the two patch centres (thesis 3.3.1 uses it as the scale)."""
        return 2.0 * self.patch_offset_mm


@dataclass(frozen=True)
class ColourThreshold:
    """One colour class in OpenCV HSV; hue_min > hue_max wraps through 0."""

    hue_min: int
    hue_max: int
    sat_min: int
    val_min: int

    @property
    def wraps(self) -> bool:
        return self.hue_min > self.hue_max


@dataclass(frozen=True)
class IdPatch:
    """A robot's id colour: the paint and the class that finds it."""

    robot_id: int
    bgr: tuple[int, int, int]
    threshold: ColourThreshold


@dataclass(frozen=True)
class Geometry:
    """Image → field mapping. Without a homography the camera is orthographic,
    looking straight down at the field centre (DESIGN.md §2)."""

    homography: tuple[tuple[float, ...], ...] | None = None   # 3x3, undistorted image px → field mm
    camera_matrix: tuple[tuple[float, ...], ...] | None = None  # 3x3 OpenCV intrinsics
    distortion: tuple[float, ...] = ()                          # OpenCV k1 k2 p1 p2 [k3 ...]


@dataclass(frozen=True)
class AreaThresholds:
    min_patch_px: int = 40
    min_goal_px: int = 40
    min_obstacle_px: int = 30


@dataclass(frozen=True)
class SearchConfig:
    front_window_frac: float = 0.08
    spacing_tolerance: float = 0.3
    coarse_factor: int = 8
    coarse_factor_unknown_scale: int = 4
    coarse_min_patch_radius_px: float = 2.0
    scale_average_frames: int = 30
    full_pass_every: int = 1
    track_pad_px: int = 12


@dataclass(frozen=True)
class TrackerConfig:
    max_speed_mm_s: float = 300.0
    gate_margin_mm: float = 40.0
    lost_after_s: float = 1.0
    alpha: float = 0.85
    beta: float = 0.3
    predict_latency_s: float = 0.0


@dataclass(frozen=True)
class VisionConfig:
    marker: MarkerConfig
    rear_patch: ColourThreshold
    front_patch: ColourThreshold
    goal: ColourThreshold
    obstacle: ColourThreshold
    area: AreaThresholds
    search: SearchConfig
    tracker: TrackerConfig
    geometry: Geometry = Geometry()
    id_patches: tuple[IdPatch, ...] = ()
    # The two dot colours' classes when robots wear id patterns (marker.id_pattern), else ().
    pattern_thresholds: tuple[ColourThreshold, ...] = ()
    source: str = ""
    # [ball] max_radius_mm: an orange blob no larger than this (area-equivalent radius) is
    # the ball, not the goal; 0 (the default) looks for no ball.
    ball_max_radius_mm: float = 0.0

    def colour_classes(self) -> list[tuple[str, ColourThreshold]]:
        """Every colour class the pipeline segments, in a fixed order."""
        classes = [(name, getattr(self, name)) for name in COLOUR_CLASSES]
        classes += list(zip(PATTERN_CLASSES, self.pattern_thresholds))
        return classes + [(f"id_{p.robot_id}", p.threshold) for p in self.id_patches]


COLOUR_CLASSES = ("rear_patch", "front_patch", "goal", "obstacle")
MAX_ID_PATCHES = 4  # 4 base classes + 4 id classes fit in one 8-bit class image


def _bgr(t: Table, key: str) -> tuple[int, int, int]:
    value = t.data.get(key)
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in value)):
        raise t.fail(t.name(key), f"expected [b, g, r] integers 0-255, got {value!r}")
    return (value[0], value[1], value[2])


def _parse_marker(t: Table, id_patches: tuple[IdPatch, ...], id_pattern: IdPatterns | None) -> MarkerConfig:
    names = ("body_radius_mm", "patch_offset_mm", "patch_radius_mm", "body_bgr", "rear_patch_bgr",
             "front_patch_bgr", "goal_bgr", "obstacle_bgr", "id_patch_offset_mm", "id_patch_radius_mm")
    t.check_known(set(names))
    marker = MarkerConfig(
        body_radius_mm=t.number("body_radius_mm", positive=True),
        patch_offset_mm=t.number("patch_offset_mm", positive=True),
        patch_radius_mm=t.number("patch_radius_mm", positive=True),
        body_bgr=_bgr(t, "body_bgr"),
        rear_patch_bgr=_bgr(t, "rear_patch_bgr"),
        front_patch_bgr=_bgr(t, "front_patch_bgr"),
        goal_bgr=_bgr(t, "goal_bgr"),
        obstacle_bgr=_bgr(t, "obstacle_bgr"),
        id_patch_offset_mm=t.number("id_patch_offset_mm", 55.0, positive=True),
        id_patch_radius_mm=t.number("id_patch_radius_mm", 18.0, positive=True),
        id_patches=tuple((p.robot_id, p.bgr) for p in id_patches),
        id_pattern=id_pattern,
    )
    if marker.patch_offset_mm + marker.patch_radius_mm > marker.body_radius_mm:
        raise t.fail(t.name("patch_offset_mm"), "patches must lie inside the body disc "
                     f"(offset + patch radius = {marker.patch_offset_mm + marker.patch_radius_mm:g} mm "
                     f"> body radius {marker.body_radius_mm:g} mm)")
    if marker.patch_offset_mm <= marker.patch_radius_mm:
        raise t.fail(t.name("patch_offset_mm"), "the two patches overlap (offset must exceed patch radius)")
    if id_patches:
        reach = marker.id_patch_offset_mm + marker.id_patch_radius_mm
        gap = math.hypot(marker.id_patch_offset_mm, marker.patch_offset_mm)
        if reach > marker.body_radius_mm:
            raise t.fail(t.name("id_patch_offset_mm"), f"id patch reaches {reach:g} mm from the centre, "
                         f"beyond the body radius {marker.body_radius_mm:g} mm")
        if gap < marker.id_patch_radius_mm + marker.patch_radius_mm:
            raise t.fail(t.name("id_patch_offset_mm"), "id patch overlaps the rear or front patch")
    return marker


def _check_pattern_geometry(t: Table, marker: MarkerConfig, p: IdPatterns) -> None:
    """The dots lie on the body, clear of the rear and front patches and of each other."""
    reach = math.hypot(p.forward_mm, p.side_mm) + p.radius_mm
    if reach > marker.body_radius_mm:
        raise t.fail(t.name("side_mm"), f"the dots reach {reach:.1f} mm from the centre, "
                     f"beyond the body radius {marker.body_radius_mm:g} mm")
    if math.hypot(p.forward_mm - marker.patch_offset_mm, p.side_mm) < p.radius_mm + marker.patch_radius_mm:
        raise t.fail(t.name("side_mm"), "the dots overlap the rear or front patch")
    if min(p.forward_mm, p.side_mm) < p.radius_mm:
        raise t.fail(t.name("radius_mm"), "the dots overlap each other (forward_mm and side_mm must exceed it)")


def _parse_id_pattern(t: Table) -> tuple[IdPatterns | None, tuple[ColourThreshold, ...]]:
    """[id_pattern]: who wears which pattern (robots), where the dots sit, their two colours."""
    t.check_known({"robots", "forward_mm", "side_mm", "radius_mm", "colour_0", "colour_1"})
    robots = t.data.get("robots", [])
    if not isinstance(robots, list) or not all(
            isinstance(r, int) and not isinstance(r, bool) and 0 <= r <= 250 for r in robots):
        raise t.fail(t.name("robots"), f"expected a list of robot ids 0-250, got {robots!r}")
    if len(set(robots)) != len(robots):
        raise t.fail(t.name("robots"), f"a robot wears one pattern, got {robots!r}")
    if len(robots) > MAX_PATTERNS:
        raise t.fail(t.name("robots"), f"at most {MAX_PATTERNS} patterns, got {len(robots)} robots")
    colours = [t.table(f"colour_{k}") for k in range(2)]
    thresholds = tuple(_parse_threshold(c, {"bgr"}) for c in colours)
    pattern = IdPatterns(robots=tuple(robots), forward_mm=t.number("forward_mm", positive=True),
                         side_mm=t.number("side_mm", positive=True), radius_mm=t.number("radius_mm", positive=True),
                         bgr=(_bgr(colours[0], "bgr"), _bgr(colours[1], "bgr")))
    return (pattern, thresholds) if robots else (None, ())


def _parse_threshold(t: Table, extra: set[str] = frozenset()) -> ColourThreshold:
    t.check_known({"hue_min", "hue_max", "sat_min", "val_min"} | set(extra))
    return ColourThreshold(
        hue_min=t.integer("hue_min", min=0, max=HUE_MAX),
        hue_max=t.integer("hue_max", min=0, max=HUE_MAX),
        sat_min=t.integer("sat_min", min=0, max=255),
        val_min=t.integer("val_min", min=0, max=255),
    )


def _parse_area(t: Table) -> AreaThresholds:
    t.check_known({"min_patch_px", "min_goal_px", "min_obstacle_px"})
    return AreaThresholds(
        min_patch_px=t.integer("min_patch_px", min=1),
        min_goal_px=t.integer("min_goal_px", min=1),
        min_obstacle_px=t.integer("min_obstacle_px", min=1),
    )


def _parse_search(t: Table) -> SearchConfig:
    t.check_known({"front_window_frac", "spacing_tolerance", "coarse_factor", "coarse_factor_unknown_scale",
                   "coarse_min_patch_radius_px", "scale_average_frames", "full_pass_every", "track_pad_px"})
    return SearchConfig(
        front_window_frac=t.number("front_window_frac", positive=True, max=1.0),
        spacing_tolerance=t.number("spacing_tolerance", positive=True, max=1.0),
        coarse_factor=t.integer("coarse_factor", min=1, max=16),
        coarse_factor_unknown_scale=t.integer("coarse_factor_unknown_scale", 4, min=1, max=16),
        coarse_min_patch_radius_px=t.number("coarse_min_patch_radius_px", positive=True),
        scale_average_frames=t.integer("scale_average_frames", min=1),
        full_pass_every=t.integer("full_pass_every", 1, min=1, max=100),
        track_pad_px=t.integer("track_pad_px", 12, min=0, max=200),
    )


def _parse_id_patches(top: Table) -> tuple[IdPatch, ...]:
    patches = []
    for t in top.tables("id_patch"):
        patch = IdPatch(robot_id=t.integer("robot_id", min=0, max=250), bgr=_bgr(t, "bgr"),
                        threshold=_parse_threshold(t, {"robot_id", "bgr"}))
        if any(p.robot_id == patch.robot_id for p in patches):
            raise t.fail(t.name("robot_id"), f"robot {patch.robot_id} has two id patches")
        patches.append(patch)
    if len(patches) > MAX_ID_PATCHES:
        raise top.fail("id_patch", f"at most {MAX_ID_PATCHES} id patch colours, got {len(patches)}")
    return tuple(patches)


def _matrix(t: Table, key: str, rows: int, cols: int) -> tuple[tuple[float, ...], ...] | None:
    value = t.data.get(key)
    if value is None:
        return None
    ok = (isinstance(value, list) and len(value) == rows and all(
        isinstance(r, list) and len(r) == cols and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in r) for r in value))
    if not ok:
        raise t.fail(t.name(key), f"expected a {rows}x{cols} list of numbers, got {value!r}")
    return tuple(tuple(float(v) for v in r) for r in value)


def _parse_geometry(t: Table) -> Geometry:
    t.check_known({"homography", "camera_matrix", "distortion", "image_points", "field_points_mm", "rms_mm"})
    homography = _matrix(t, "homography", 3, 3)
    camera_matrix = _matrix(t, "camera_matrix", 3, 3)
    distortion = t.data.get("distortion", [])
    if not isinstance(distortion, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in distortion) \
            or len(distortion) not in (0, 4, 5, 8, 12, 14):
        raise t.fail(t.name("distortion"), f"expected 4, 5, 8, 12 or 14 numbers, got {distortion!r}")
    if distortion and camera_matrix is None:
        raise t.fail(t.name("distortion"), "needs camera_matrix too")
    if homography is not None and abs(_det3(homography)) < 1e-12:
        raise t.fail(t.name("homography"), "is singular")
    return Geometry(homography, camera_matrix, tuple(float(v) for v in distortion))


def _det3(m) -> float:
    return (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))


def _parse_tracker(t: Table) -> TrackerConfig:
    t.check_known({"max_speed_mm_s", "gate_margin_mm", "lost_after_s", "alpha", "beta", "predict_latency_s"})
    return TrackerConfig(
        max_speed_mm_s=t.number("max_speed_mm_s", positive=True),
        gate_margin_mm=t.number("gate_margin_mm", min=0.0),
        lost_after_s=t.number("lost_after_s", positive=True),
        alpha=t.number("alpha", positive=True, max=1.0),
        beta=t.number("beta", min=0.0, max=2.0),
        predict_latency_s=t.number("predict_latency_s", 0.0, min=0.0, max=2.0),
    )


def parse_vision_config(data: dict, source: str) -> VisionConfig:
    """A VisionConfig from a complete table (defaults already merged in)."""
    top = Table(data, source, error=VisionConfigError)
    top.check_known({"marker", "threshold", "area", "search", "tracker", "geometry", "id_patch", "id_pattern", "ball"})
    ball = top.table("ball", {})
    ball.check_known({"max_radius_mm"})
    thresholds = top.table("threshold")
    thresholds.check_known(set(COLOUR_CLASSES))
    colours = {name: _parse_threshold(thresholds.table(name)) for name in COLOUR_CLASSES}
    id_patches = _parse_id_patches(top)
    pattern_table = top.table("id_pattern")
    id_pattern, pattern_thresholds = _parse_id_pattern(pattern_table)
    if id_pattern is not None and id_patches:
        raise top.fail("id_patch", "give either [[id_patch]] colours or [id_pattern] robots, not both")
    marker = _parse_marker(top.table("marker"), id_patches, id_pattern)
    if id_pattern is not None:
        _check_pattern_geometry(pattern_table, marker, id_pattern)
    return VisionConfig(
        marker=marker,
        geometry=_parse_geometry(top.table("geometry", {})),
        id_patches=id_patches,
        pattern_thresholds=pattern_thresholds,
        area=_parse_area(top.table("area")),
        search=_parse_search(top.table("search")),
        tracker=_parse_tracker(top.table("tracker")),
        source=source,
        ball_max_radius_mm=ball.number("max_radius_mm", 0.0, min=0.0),
        **colours,
    )


def _merge(defaults: dict, override: dict) -> dict:
    """Override's fields replace the defaults'; nested tables merge field by field."""
    merged = dict(defaults)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(defaults.get(key), dict):
            merged[key] = _merge(defaults[key], value)
        else:
            merged[key] = value
    return merged


def default_config_text() -> str:
    return resources.files("fieldnav").joinpath("data/vision.toml").read_text()


PACKAGED_CONFIG_SOURCE = "fieldnav/data/vision.toml"


def load_vision_config(path: str | Path | None = None) -> VisionConfig:
    """The packaged defaults, overridden by the user file at ``path`` if given."""
    import tomllib

    text = default_config_text()
    if path is None:
        return _packaged_config(text)
    override = load_toml(path, VisionConfigError)
    return parse_vision_config(_merge(tomllib.loads(text), override), str(path))


@functools.lru_cache(maxsize=2)
def _packaged_config(text: str) -> VisionConfig:
    """The packaged defaults' configuration, parsed once per text: the lockstep runner asks
    for it every run, and parsing it took most of a run's set-up (~2 ms). A VisionConfig
    is frozen, so every caller may have the same one."""
    import tomllib

    return parse_vision_config(tomllib.loads(text), PACKAGED_CONFIG_SOURCE)


def with_id_patterns(config: VisionConfig, robot_ids: list[int]) -> VisionConfig:
    """The configuration with robot_ids[p - 1] wearing id pattern p, in the packaged
    dots and colours (for a caller that dresses robots itself: the lockstep runner
    for a scene with id_patterns, the benchmark)."""
    import tomllib
    from dataclasses import replace

    data = tomllib.loads(default_config_text())
    data["id_pattern"]["robots"] = list(robot_ids)
    worn = parse_vision_config(data, config.source or PACKAGED_CONFIG_SOURCE)
    return replace(config, marker=replace(config.marker, id_pattern=worn.marker.id_pattern),
                   pattern_thresholds=worn.pattern_thresholds)
