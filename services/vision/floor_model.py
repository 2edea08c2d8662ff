"""The floor's colour, learned from the frames, so that no colour class leaks into it.

A floor lit by a warm or a cool light, or painted beige or pinkish, may pass a
class's hue and saturation test (a beige floor under warm light looks orange, a
pinkish one red; issue #15). What every pixel of such a floor shares is its
chromaticity: under brighter or dimmer light (falloff, vignetting) its colour moves
along the line from black through the floor colour F. A pixel c whose distance from
that line is at most FLOOR_DISTANCE_LEVELS grey levels is floor, and belongs to no
class:

    |c|² − (c·F)² / |F|²  ≤  FLOOR_DISTANCE_LEVELS²      (the squared distance from the line)
    c·F ≥ FLOOR_MIN_BRIGHTNESS · |F|²                    (at least that bright, along the line)

computed by one function for the colour table (``colour_classes``) and the
full-frame baseline, so that both exclude exactly the same pixels. Painted marker colours are
saturated and lie far from any floor line a camera sees (> 100 levels for the
defaults, > 38 even at 40 % light); sensor noise of σ 8 levels leaves a floor pixel
within 24 levels of its line 99 % of the time (Rayleigh), and the rest are specks
below any blob's minimum area.

``FloorModel`` learns F at the first frame — the per-channel median of a sparse
grid of pixels, the floor being most of what an overhead camera sees — and adapts
it every FLOOR_UPDATE_FRAMES frames (exponential average). What the classifier
uses is F quantised to FLOOR_QUANTUM_LEVELS, so that the colour table is rebuilt
only when the floor's colour really moves. A "floor" too saturated to be one (more
than FLOOR_MAX_SATURATION) — a frame filled by one coloured thing — is not used.
"""
from __future__ import annotations

import numpy as np

FLOOR_DISTANCE_LEVELS = 24      # grey levels from the floor's colour line still counted as floor
FLOOR_SAMPLE_STEP_PX = 16       # the grid the floor colour is measured on
FLOOR_UPDATE_FRAMES = 30        # frames between two measurements
FLOOR_ADAPT_RATE = 0.2          # weight of a new measurement in the average (0-1]
FLOOR_QUANTUM_LEVELS = 8        # the floor colour the classifier uses is rounded to this
FLOOR_MAX_SATURATION = 0.55     # (max - min) / max of the floor colour; above it no floor is modelled
FLOOR_MIN_BRIGHTNESS = 0.35     # × the floor colour: darker colours (the robot's body, its blend
                                # with a patch's edge) are never floor, however grey
FLOOR_MIN_LEVEL = 24            # a darker floor colour has no useful direction

FloorBgr = tuple[int, int, int]


def floor_pixels(bgr: np.ndarray, floor_bgr: FloorBgr) -> np.ndarray:
    """True where a colour (…×3 uint8, BGR) lies within FLOOR_DISTANCE_LEVELS of the
    line from black through floor_bgr, at least FLOOR_MIN_BRIGHTNESS along it.
    Element-wise float32 in a fixed order, so that the same colour always gives the
    same answer (the colour table and the full-frame baseline both call this)."""
    c = np.asarray(bgr, dtype=np.float32)
    b, g, r = c[..., 0], c[..., 1], c[..., 2]
    fb, fg, fr = (np.float32(v) for v in floor_bgr)
    ff = np.float32(fb * fb + fg * fg + fr * fr)
    dot = b * fb + g * fg + r * fr
    distance_sq = b * b + g * g + r * r - dot * dot / ff
    return (distance_sq <= np.float32(FLOOR_DISTANCE_LEVELS ** 2)) & (dot >= np.float32(FLOOR_MIN_BRIGHTNESS) * ff)


class FloorModel:
    """The floor's colour over the frames; ``floor_bgr`` is what classification uses."""

    def __init__(self):
        self._estimate: np.ndarray | None = None
        self._frames_since = 0

    def observe(self, image: np.ndarray) -> bool:
        """Measure the floor at the first frame and every FLOOR_UPDATE_FRAMES after.
        True when floor_bgr changed."""
        if self._estimate is not None and self._frames_since + 1 < FLOOR_UPDATE_FRAMES:
            self._frames_since += 1
            return False
        self._frames_since = 0
        before = self.floor_bgr
        step = FLOOR_SAMPLE_STEP_PX
        sample = image[step // 2::step, step // 2::step].reshape(-1, 3)
        measured = np.median(sample, axis=0)
        if self._estimate is None:
            self._estimate = measured
        else:
            self._estimate = (1 - FLOOR_ADAPT_RATE) * self._estimate + FLOOR_ADAPT_RATE * measured
        return self.floor_bgr != before

    @property
    def floor_bgr(self) -> FloorBgr | None:
        """The floor colour, quantised; None before the first frame or when what was
        measured cannot be a floor (too saturated or too dark)."""
        if self._estimate is None:
            return None
        f = self._estimate
        if f.max() < FLOOR_MIN_LEVEL or (f.max() - f.min()) / f.max() > FLOOR_MAX_SATURATION:
            return None
        q = FLOOR_QUANTUM_LEVELS
        return tuple(int(min(255, max(0, round(c / q) * q))) for c in f.tolist())
