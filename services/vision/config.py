"""Vision configuration: the painted marker and the segmentation thresholds.

Defaults live in ``fieldnav/data/vision.toml``; a user file given with ``--config``
overrides any field it names and keeps the defaults for the rest. Errors name the
file and the field (``file: threshold.goal.hue_max: must be <= 179, got 200``).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fieldnav.tomlfields import FieldError, Table, load_toml

HUE_MAX = 179  # OpenCV 8-bit HSV: hue is half degrees, 0-179


class VisionConfigError(FieldError):
    """A vision configuration file is malformed; the message names the file and field."""


@dataclass(frozen=True)
class MarkerConfig:
    """How the field is painted: the robot's marker geometry and every object's colour."""

    body_radius_mm: float = 90.0
    patch_offset_mm: float = 40.0
    patch_radius_mm: float = 25.0
    body_bgr: tuple[int, int, int] = (30, 30, 30)
    rear_patch_bgr: tuple[int, int, int] = (60, 170, 50)
    front_patch_bgr: tuple[int, int, int] = (200, 100, 30)
    goal_bgr: tuple[int, int, int] = (0, 120, 240)
    obstacle_bgr: tuple[int, int, int] = (40, 40, 200)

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
class AreaThresholds:
    min_patch_px: int = 40
    min_goal_px: int = 40
    min_obstacle_px: int = 30


@dataclass(frozen=True)
class SearchConfig:
    front_window_frac: float = 0.08
    spacing_tolerance: float = 0.3
    coarse_factor: int = 4
    coarse_min_patch_radius_px: float = 2.0
    scale_average_frames: int = 30


@dataclass(frozen=True)
class TrackerConfig:
    max_speed_mm_s: float = 300.0
    gate_margin_mm: float = 40.0
    lost_after_s: float = 1.0
    alpha: float = 0.85
    beta: float = 0.3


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
    source: str = ""


_COLOUR_CLASSES = ("rear_patch", "front_patch", "goal", "obstacle")


def _bgr(t: Table, key: str) -> tuple[int, int, int]:
    value = t.data.get(key)
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in value)):
        raise t.fail(t.name(key), f"expected [b, g, r] integers 0-255, got {value!r}")
    return (value[0], value[1], value[2])


def _parse_marker(t: Table) -> MarkerConfig:
    names = ("body_radius_mm", "patch_offset_mm", "patch_radius_mm", "body_bgr", "rear_patch_bgr",
             "front_patch_bgr", "goal_bgr", "obstacle_bgr")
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
    )
    if marker.patch_offset_mm + marker.patch_radius_mm > marker.body_radius_mm:
        raise t.fail(t.name("patch_offset_mm"), "patches must lie inside the body disc "
                     f"(offset + patch radius = {marker.patch_offset_mm + marker.patch_radius_mm:g} mm "
                     f"> body radius {marker.body_radius_mm:g} mm)")
    if marker.patch_offset_mm <= marker.patch_radius_mm:
        raise t.fail(t.name("patch_offset_mm"), "the two patches overlap (offset must exceed patch radius)")
    return marker


def _parse_threshold(t: Table) -> ColourThreshold:
    t.check_known({"hue_min", "hue_max", "sat_min", "val_min"})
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
    t.check_known({"front_window_frac", "spacing_tolerance", "coarse_factor", "coarse_min_patch_radius_px",
                   "scale_average_frames"})
    return SearchConfig(
        front_window_frac=t.number("front_window_frac", positive=True, max=1.0),
        spacing_tolerance=t.number("spacing_tolerance", positive=True, max=1.0),
        coarse_factor=t.integer("coarse_factor", min=1, max=16),
        coarse_min_patch_radius_px=t.number("coarse_min_patch_radius_px", positive=True),
        scale_average_frames=t.integer("scale_average_frames", min=1),
    )


def _parse_tracker(t: Table) -> TrackerConfig:
    t.check_known({"max_speed_mm_s", "gate_margin_mm", "lost_after_s", "alpha", "beta"})
    return TrackerConfig(
        max_speed_mm_s=t.number("max_speed_mm_s", positive=True),
        gate_margin_mm=t.number("gate_margin_mm", min=0.0),
        lost_after_s=t.number("lost_after_s", positive=True),
        alpha=t.number("alpha", positive=True, max=1.0),
        beta=t.number("beta", min=0.0, max=2.0),
    )


def parse_vision_config(data: dict, source: str) -> VisionConfig:
    """A VisionConfig from a complete table (defaults already merged in)."""
    top = Table(data, source, error=VisionConfigError)
    top.check_known({"marker", "threshold", "area", "search", "tracker"})
    thresholds = top.table("threshold")
    thresholds.check_known(set(_COLOUR_CLASSES))
    colours = {name: _parse_threshold(thresholds.table(name)) for name in _COLOUR_CLASSES}
    return VisionConfig(
        marker=_parse_marker(top.table("marker")),
        area=_parse_area(top.table("area")),
        search=_parse_search(top.table("search")),
        tracker=_parse_tracker(top.table("tracker")),
        source=source,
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


def load_vision_config(path: str | Path | None = None) -> VisionConfig:
    """The packaged defaults, overridden by the user file at ``path`` if given."""
    import tomllib

    defaults_source = "fieldnav/data/vision.toml"
    defaults = tomllib.loads(default_config_text())
    if path is None:
        return parse_vision_config(defaults, defaults_source)
    override = load_toml(path, VisionConfigError)
    return parse_vision_config(_merge(defaults, override), str(path))
