"""The uncalibrated camera's scale, measured from the robots' patch spacing (thesis
3.3.1: the nominal spacing over the measured one), robust to the odd bad pair.

Each whole pair (not cut by the image edge) of each frame gives one estimate,
spacing_mm / spacing_px; the last `window` estimates are kept. Outliers — a pair
whose patch a highlight bit, a mismatched pair — are rejected by the median
absolute deviation: estimates further than MAD_REJECT scaled MADs (1.4826 · MAD, σ
for normal data) from the median are dropped, and the scale is the mean of the rest
(clipped so, the mean is as robust as the median and, on what is left, 1.25 times
as precise), reported with its standard error σ / √n. A pair's spacing is never
taken as known better than SPACING_SIGMA_MIN_PX (the pixel grid, the sensor's
noise): σ has that floor, so that pairs that happen to agree to a hundredth of a
pixel do not make the scale look surer than it is.

With no estimate there is no scale: no millimetres, not a guess. Nor is there one
until the estimates agree (``settled``): at least MIN_AGREEING of them kept (one pair
cannot be checked), with a standard error small enough that it moves a point
reach_px from the image centre — the view's corner — by at most SETTLED_SIGMA_MM. A
pair a highlight bit 8.7 % long is so never the scale alone, nor with one good pair
beside it (they disagree: at 4.4 mm/px their standard error moves the corner by
70 mm); a third outvotes it. Until then the frame gives no millimetres (issue #15: the first frame of a clip,
its only pair bitten, put every robot, the goal and the obstacles beyond their
match radii).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

MAD_REJECT = 3.0            # scaled MADs from the median beyond which an estimate is an outlier
MAD_TO_SIGMA = 1.4826       # σ of normal data per MAD
ESTIMATES_PER_FRAME = 11    # the window holds `frames` frames of a full team
SPACING_SIGMA_MIN_PX = 0.05  # px: a pair's spacing is never known better than this
MIN_AGREEING = 2            # estimates kept before a scale is given
SETTLED_SIGMA_MM = 12.0     # mm: the scale's standard error at the view's corner, at most, before it is given


@dataclass(frozen=True)
class ScaleEstimate:
    mm_per_px: float
    sigma_mm_per_px: float     # standard error of mm_per_px
    samples: int               # estimates kept after rejection
    rejected: int

    def settled(self, reach_px: float) -> bool:
        """Whether the estimate may be given out (see the module's text)."""
        return self.samples >= MIN_AGREEING and self.sigma_mm_per_px * reach_px <= SETTLED_SIGMA_MM


class RobustScale:
    def __init__(self, frames: int):
        self._estimates: deque[float] = deque(maxlen=max(1, frames) * ESTIMATES_PER_FRAME)
        self._cached: ScaleEstimate | None = None
        self._spacing_mm = 0.0

    def add(self, spacings_px, spacing_mm: float) -> None:
        new = [spacing_mm / d for d in spacings_px if d > 0 and math.isfinite(d)]
        if new:
            self._estimates.extend(new)
            self._spacing_mm = spacing_mm
            self._cached = None

    def estimate(self) -> ScaleEstimate | None:
        """The estimate from what was added, settled or not."""
        if not self._estimates:
            return None
        if self._cached is None:
            x = np.fromiter(self._estimates, float)
            median = float(np.median(x))
            mad = float(np.median(np.abs(x - median))) * MAD_TO_SIGMA
            kept = x[np.abs(x - median) <= MAD_REJECT * mad] if mad > 0 else x
            value = float(np.mean(kept))
            # An estimate's spread is at least what SPACING_SIGMA_MIN_PX makes of it (mm/px per px of spacing).
            floor = SPACING_SIGMA_MIN_PX * value * value / self._spacing_mm
            # One estimate says nothing of its spread: its uncertainty is all of it.
            sigma = max(float(np.std(kept, ddof=1)), floor) / math.sqrt(len(kept)) if len(kept) > 1 else value
            self._cached = ScaleEstimate(value, sigma, len(kept), len(x) - len(kept))
        return self._cached

    def value(self) -> float | None:
        e = self.estimate()
        return None if e is None else e.mm_per_px

    def settled(self, reach_px: float) -> ScaleEstimate | None:
        """The estimate once it may be given out (``ScaleEstimate.settled``), else None."""
        e = self.estimate()
        return e if e is not None and e.settled(reach_px) else None
