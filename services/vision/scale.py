"""The uncalibrated camera's scale, measured from the robots' patch spacing (thesis
3.3.1: the nominal spacing over the measured one), robust to the odd bad pair.

Each whole pair (not cut by the image edge) of each frame gives one estimate,
spacing_mm / spacing_px; the last `window` estimates are kept. Outliers — a pair
whose patch a highlight bit, a mismatched pair — are rejected by the median
absolute deviation: estimates further than MAD_REJECT scaled MADs (1.4826 · MAD, σ
for normal data) from the median are dropped, and the scale is the mean of the rest
(clipped so, the mean is as robust as the median and, on what is left, 1.25 times
as precise), reported with its standard error σ / √n. With no estimate there is no
scale: no millimetres, not a guess.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

MAD_REJECT = 3.0            # scaled MADs from the median beyond which an estimate is an outlier
MAD_TO_SIGMA = 1.4826       # σ of normal data per MAD
ESTIMATES_PER_FRAME = 11    # the window holds `frames` frames of a full team


@dataclass(frozen=True)
class ScaleEstimate:
    mm_per_px: float
    sigma_mm_per_px: float     # standard error of mm_per_px
    samples: int               # estimates kept after rejection
    rejected: int


class RobustScale:
    def __init__(self, frames: int):
        self._estimates: deque[float] = deque(maxlen=max(1, frames) * ESTIMATES_PER_FRAME)
        self._cached: ScaleEstimate | None = None

    def add(self, spacings_px, spacing_mm: float) -> None:
        new = [spacing_mm / d for d in spacings_px if d > 0 and math.isfinite(d)]
        if new:
            self._estimates.extend(new)
            self._cached = None

    def estimate(self) -> ScaleEstimate | None:
        if not self._estimates:
            return None
        if self._cached is None:
            x = np.fromiter(self._estimates, float)
            median = float(np.median(x))
            mad = float(np.median(np.abs(x - median))) * MAD_TO_SIGMA
            kept = x[np.abs(x - median) <= MAD_REJECT * mad] if mad > 0 else x
            value = float(np.mean(kept))
            # One estimate says nothing of its spread: its uncertainty is all of it.
            sigma = float(np.std(kept, ddof=1)) / math.sqrt(len(kept)) if len(kept) > 1 else value
            self._cached = ScaleEstimate(value, sigma, len(kept), len(x) - len(kept))
        return self._cached

    def value(self) -> float | None:
        e = self.estimate()
        return None if e is None else e.mm_per_px
