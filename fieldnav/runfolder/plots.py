"""Line plots drawn with OpenCV, for the run folder's graphs (thesis chapter 4, figs 4.15-4.16).

The project has no plotting library, so this is a small one: a figure is a title
and one or more panels stacked over a shared time axis; a panel has its y label
(with the unit), a legend row above it, a grid at "nice" tick values
(1, 2, 2.5, 5 × 10^k) and one anti-aliased polyline per series.

Non-finite samples (NaN, ±inf: e.g. the obstacle distance when no obstacle is in
the sensor range) break the line instead of breaking the plot; a series with no
finite sample is listed in the legend as "(no data)".
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fieldnav.runfolder.field_to_image import DRAW_SHIFT, fixed_length

FONT = cv2.FONT_HERSHEY_SIMPLEX
TITLE_FONT = cv2.FONT_HERSHEY_DUPLEX
TICK_FONT_SCALE = 0.42
LABEL_FONT_SCALE = 0.48
TITLE_FONT_SCALE = 0.68

BACKGROUND_BGR = (255, 255, 255)
PLOT_AREA_BGR = (252, 251, 250)
GRID_BGR = (226, 226, 226)
ZERO_LINE_BGR = (170, 170, 170)
FRAME_BGR = (110, 110, 110)
TEXT_BGR = (40, 40, 40)
# A colour-blind-friendly cycle (Okabe-Ito), BGR.
PALETTE_BGR = (
    (178, 114, 0),     # blue
    (0, 94, 213),      # vermillion
    (115, 158, 0),     # bluish green
    (167, 121, 204),   # reddish purple
    (0, 159, 230),     # orange
    (233, 180, 86),    # sky blue
)

DEFAULT_SIZE_PX = (960, 540)  # width, height
MARGIN_LEFT_PX = 92           # y tick labels and the rotated y label
MARGIN_RIGHT_PX = 24
MARGIN_TOP_PX = 44            # the title
MARGIN_BOTTOM_PX = 56         # x tick labels and the x label
PANEL_HEADER_PX = 24          # legend row above each panel
PANEL_GAP_PX = 14
TICK_PX = 5
LINE_THICKNESS_PX = 2
MARKER_RADIUS_PX = 2.5
MARKER_MIN_SPACING_PX = 9     # series sparser than this also get a dot per sample
TARGET_TICKS = 7
MIN_TICK_SPACING_PX = 28      # vertical room per y tick label
# Tick labels switch to a shared power of ten beyond these magnitudes.
PLAIN_LABELS_BELOW = 1e5
PLAIN_LABELS_ABOVE = 1e-3


@dataclass(frozen=True)
class Series:
    label: str
    x: np.ndarray
    y: np.ndarray
    color_bgr: tuple[int, int, int] | None = None  # None: next palette colour


@dataclass(frozen=True)
class Panel:
    series: tuple[Series, ...]
    y_label: str                               # with the unit, e.g. "speed (mm/s)"
    y_range: tuple[float, float] | None = None  # fixed range, e.g. (0, 1) for weights
    title: str = ""                            # printed left of the legend row


def nice_step(span: float, target_ticks: int = TARGET_TICKS) -> float:
    """A tick spacing of 1, 2, 2.5 or 5 × 10^k giving about target_ticks ticks over span."""
    if not (span > 0 and math.isfinite(span)):
        return 1.0
    raw = span / max(1, target_ticks - 1)
    power = 10.0 ** math.floor(math.log10(raw))
    for multiple in (1.0, 2.0, 2.5, 5.0, 10.0):
        if raw <= multiple * power * (1 + 1e-9):
            return multiple * power
    return 10.0 * power


def ticks(lo: float, hi: float, step: float) -> np.ndarray:
    first = math.ceil(lo / step - 1e-9) * step
    n = int(math.floor((hi - first) / step + 1e-9)) + 1
    values = first + step * np.arange(max(0, n))
    values[np.abs(values) < step * 1e-9] = 0.0  # no "-0"
    return values


def _finite(values: np.ndarray) -> np.ndarray:
    return values[np.isfinite(values)]


def _data_range(arrays: list[np.ndarray]) -> tuple[float, float] | None:
    finite = [_finite(a) for a in arrays]
    finite = [a for a in finite if a.size]
    if not finite:
        return None
    return float(min(a.min() for a in finite)), float(max(a.max() for a in finite))


def _y_limits(data: tuple[float, float] | None, target_ticks: int) -> tuple[float, float, float]:
    """Limits snapped outward to nice ticks, and the tick step."""
    if data is None:
        lo, hi = 0.0, 1.0
    else:
        lo, hi = data
        if hi - lo <= 1e-12 * max(1.0, abs(hi)):
            pad = max(1.0, abs(hi) * 0.1)
            lo, hi = lo - pad, hi + pad
    step = nice_step(hi - lo, target_ticks)
    return math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step, step


def _decimals(step: float) -> int:
    for decimals in range(0, 7):
        if abs(round(step, decimals) - step) < step * 1e-6:
            return decimals
    return 6


def _tick_labels(values: np.ndarray, step: float) -> tuple[list[str], int]:
    """Tick labels and the power of ten factored out of them (0 when none)."""
    biggest = float(np.max(np.abs(values))) if values.size else 0.0
    exponent = 0
    if biggest >= PLAIN_LABELS_BELOW or 0 < biggest < PLAIN_LABELS_ABOVE:
        exponent = int(math.floor(math.log10(biggest)))
    scale = 10.0 ** exponent
    decimals = _decimals(step / scale)
    return [f"{v / scale:.{decimals}f}" for v in values], exponent


def _text_size(text: str, scale: float, font: int = FONT) -> tuple[int, int]:
    (w, h), _ = cv2.getTextSize(text, font, scale, 1)
    return w, h


def _put(image: np.ndarray, text: str, org: tuple[int, int], scale: float,
         color=TEXT_BGR, font: int = FONT) -> None:
    cv2.putText(image, text, org, font, scale, color, 1, cv2.LINE_AA)


def _vertical_label(image: np.ndarray, text: str, centre_u: int, centre_v: int, max_len_px: int) -> None:
    """Text rotated 90° counter-clockwise (OpenCV cannot rotate text, so rotate pixels)."""
    scale = LABEL_FONT_SCALE
    w, h = _text_size(text, scale)
    if w > max_len_px > 0:
        scale *= max_len_px / w
        w, h = _text_size(text, scale)
    pad = 4
    strip = np.full((h + 2 * pad, w + 2 * pad, 3), BACKGROUND_BGR, np.uint8)
    _put(strip, text, (pad, pad + h), scale)
    strip = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
    sh, sw = strip.shape[:2]
    v0 = max(0, min(image.shape[0] - sh, centre_v - sh // 2))
    u0 = max(0, min(image.shape[1] - sw, centre_u - sw // 2))
    image[v0:v0 + sh, u0:u0 + sw] = strip


def _finite_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where mask is True."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


@dataclass(frozen=True)
class _Axes:
    """Maps data to pixels inside one panel's plot rectangle."""

    u0: int
    v0: int
    u1: int
    v1: int
    x_lo: float
    x_hi: float
    y_lo: float
    y_hi: float

    def u(self, x: np.ndarray) -> np.ndarray:
        return self.u0 + (x - self.x_lo) / (self.x_hi - self.x_lo) * (self.u1 - self.u0)

    def v(self, y: np.ndarray) -> np.ndarray:
        return self.v1 - (y - self.y_lo) / (self.y_hi - self.y_lo) * (self.v1 - self.v0)


def _draw_series(image: np.ndarray, axes: _Axes, series: Series, color: tuple[int, int, int]) -> None:
    x = np.asarray(series.x, dtype=float)
    y = np.asarray(series.y, dtype=float)
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return
    # Only fixed ranges can leave data outside: pin it just past the frame, where the
    # drawing region (the plot area plus one pixel) cuts it off.
    span = axes.y_hi - axes.y_lo
    y = np.clip(y, axes.y_lo - span * 0.02, axes.y_hi + span * 0.02)
    roi = image[axes.v0 - 1:axes.v1 + 2, axes.u0:axes.u1 + 1]
    pts = np.column_stack((axes.u(x) - axes.u0, axes.v(y) - (axes.v0 - 1)))
    pts[~ok] = 0.0  # never drawn; keeps the integer conversion defined
    fixed = np.round(pts * (1 << DRAW_SHIFT)).astype(np.int32)
    runs = _finite_runs(ok)
    lines = [fixed[a:b] for a, b in runs if b - a >= 2]
    if lines:
        cv2.polylines(roi, lines, False, color, LINE_THICKNESS_PX, cv2.LINE_AA, DRAW_SHIFT)
    singles = [fixed[a] for a, b in runs if b - a == 1]
    finite_u = pts[ok, 0]
    spacing_px = (finite_u.max() - finite_u.min()) / max(1, finite_u.size - 1)
    dots = fixed[ok] if spacing_px >= MARKER_MIN_SPACING_PX else singles
    for p in dots:
        cv2.circle(roi, (int(p[0]), int(p[1])), fixed_length(MARKER_RADIUS_PX), color, -1,
                   cv2.LINE_AA, DRAW_SHIFT)


def _draw_legend(image: np.ndarray, entries: list[tuple[str, tuple[int, int, int]]],
                 right_u: int, baseline_v: int) -> None:
    """Legend entries in one row, right-aligned, each a short line sample then its label."""
    sample_px, gap_px = 22, 16
    u = right_u
    for label, color in reversed(entries):
        w, h = _text_size(label, TICK_FONT_SCALE)
        u -= w
        _put(image, label, (u, baseline_v), TICK_FONT_SCALE)
        u -= 6 + sample_px
        mid_v = baseline_v - h // 2
        cv2.line(image, (u, mid_v), (u + sample_px, mid_v), color, LINE_THICKNESS_PX, cv2.LINE_AA)
        u -= gap_px


def plot_rectangles(size_px: tuple[int, int], n_panels: int) -> list[tuple[int, int, int, int]]:
    """Each panel's plot area (u0, v0, u1, v1), inclusive, top to bottom."""
    width, height = size_px
    u0, u1 = MARGIN_LEFT_PX, width - MARGIN_RIGHT_PX
    stack_top, stack_bottom = MARGIN_TOP_PX, height - MARGIN_BOTTOM_PX
    panel_h = (stack_bottom - stack_top - PANEL_GAP_PX * (n_panels - 1)) / n_panels
    rectangles = []
    for i in range(n_panels):
        top = int(round(stack_top + i * (panel_h + PANEL_GAP_PX)))
        rectangles.append((u0, top + PANEL_HEADER_PX, u1, int(round(top + panel_h))))
    return rectangles


def render_figure(panels: list[Panel], *, title: str, x_label: str,
                  size_px: tuple[int, int] = DEFAULT_SIZE_PX,
                  x_range: tuple[float, float] | None = None, shared_y: bool = False) -> np.ndarray:
    """A BGR uint8 image of the panels stacked over one shared x axis.

    shared_y gives every panel without a fixed y_range the same y limits, so that
    panels of the same quantity (commanded and measured speed) compare by eye.
    """
    if not panels:
        raise ValueError("render_figure: no panels to draw")
    width, height = size_px
    image = np.full((height, width, 3), BACKGROUND_BGR, np.uint8)
    tw, th = _text_size(title, TITLE_FONT_SCALE, TITLE_FONT)
    _put(image, title, ((width - tw) // 2, 14 + th), TITLE_FONT_SCALE, font=TITLE_FONT)

    xs = [np.asarray(s.x, dtype=float) for p in panels for s in p.series]
    data_x = x_range or _data_range(xs)
    if data_x is None or data_x[1] - data_x[0] <= 0:
        centre = data_x[0] if data_x else 0.0
        data_x = (centre, centre + 1.0)
    x_lo, x_hi = data_x
    x_step = nice_step(x_hi - x_lo)
    x_ticks = ticks(x_lo, x_hi, x_step)

    all_y = _data_range([np.asarray(s.y, dtype=float) for p in panels for s in p.series])
    colour_index = 0
    for i, (panel, (u0, v0, u1, v1)) in enumerate(zip(panels, plot_rectangles(size_px, len(panels)))):
        # Short panels get fewer ticks so that tick labels never touch.
        wanted_ticks = max(3, min(TARGET_TICKS, (v1 - v0) // MIN_TICK_SPACING_PX))
        if panel.y_range is not None:
            y_lo, y_hi = panel.y_range
            y_step = nice_step(y_hi - y_lo, wanted_ticks)
        else:
            data_y = all_y if shared_y else _data_range([np.asarray(s.y, dtype=float)
                                                         for s in panel.series])
            y_lo, y_hi, y_step = _y_limits(data_y, wanted_ticks)
        axes = _Axes(u0, v0, u1, v1, x_lo, x_hi, y_lo, y_hi)
        cv2.rectangle(image, (u0, v0), (u1, v1), PLOT_AREA_BGR, -1)

        y_ticks = ticks(y_lo, y_hi, y_step)
        for y in y_ticks:
            v = int(round(float(axes.v(y))))
            color = ZERO_LINE_BGR if y == 0.0 and y_lo < 0 < y_hi else GRID_BGR
            cv2.line(image, (u0, v), (u1, v), color, 1)
        for x in x_ticks:
            u = int(round(float(axes.u(x))))
            cv2.line(image, (u, v0), (u, v1), GRID_BGR, 1)

        legend = []
        for series in panel.series:
            color = series.color_bgr or PALETTE_BGR[colour_index % len(PALETTE_BGR)]
            colour_index += 1
            _draw_series(image, axes, series, color)
            has_data = bool(np.isfinite(np.asarray(series.y, dtype=float)).any())
            legend.append((series.label if has_data else f"{series.label} (no data)", color))
        cv2.rectangle(image, (u0, v0), (u1, v1), FRAME_BGR, 1)
        _draw_legend(image, legend, u1, v0 - 7)
        if panel.title:
            _put(image, panel.title, (u0, v0 - 7), LABEL_FONT_SCALE)

        labels, exponent = _tick_labels(y_ticks, y_step)
        for y, label in zip(y_ticks, labels):
            v = int(round(float(axes.v(y))))
            cv2.line(image, (u0 - TICK_PX, v), (u0, v), FRAME_BGR, 1)
            w, h = _text_size(label, TICK_FONT_SCALE)
            _put(image, label, (u0 - TICK_PX - 4 - w, v + h // 2), TICK_FONT_SCALE)
        y_label = panel.y_label + (f"  x 1e{exponent}" if exponent else "")
        _vertical_label(image, y_label, 16, (v0 + v1) // 2, v1 - v0)

        last = i == len(panels) - 1
        for x in x_ticks:
            u = int(round(float(axes.u(x))))
            cv2.line(image, (u, v1), (u, v1 + (TICK_PX if last else 0)), FRAME_BGR, 1)
        if last:
            labels, exponent = _tick_labels(x_ticks, x_step)
            for x, label in zip(x_ticks, labels):
                u = int(round(float(axes.u(x))))
                w, h = _text_size(label, TICK_FONT_SCALE)
                _put(image, label, (u - w // 2, v1 + TICK_PX + 6 + h), TICK_FONT_SCALE)
            label = x_label + (f"  x 1e{exponent}" if exponent else "")
            w, h = _text_size(label, LABEL_FONT_SCALE)
            _put(image, label, ((u0 + u1 - w) // 2, height - 12), LABEL_FONT_SCALE)
    return image


def write_png(path: Path, image: np.ndarray) -> Path:
    """Write image as PNG; a failure (bad folder, full disk) raises naming the file."""
    if not cv2.imwrite(str(path), image):
        raise OSError(f"{path}: could not write PNG")
    return path
