"""Every colour class of a frame in one pass: a lookup table per HSV channel.

Thesis 3.3 (fig. 3.6) thresholds hue and saturation and ANDs the results, once per
colour. The same test for all classes at once: each class owns one bit; a table per
channel gives, for every channel value, the bits of the classes that accept it, and
the AND of the three tables' outputs is the set of classes a pixel belongs to (the
idea of ssl-vision's colour lookup table, done per channel so that it stays exact):

    bits(p) = H_table[h(p)] & S_table[s(p)] & V_table[v(p)]

Class k holds pixel p exactly when its hue lies in [hue_min, hue_max] (wrapping
through 0 when hue_min > hue_max), s ≥ sat_min and v ≥ val_min — the same pixels
that ``cv2.inRange`` on the HSV image selects, at a fraction of the cost of one
inRange per class.
"""
from __future__ import annotations

import cv2
import numpy as np

from fieldnav.services.vision.config import HUE_MAX, ColourThreshold

MAX_CLASSES = 8  # one bit each in an 8-bit image


def hue_accepts(t: ColourThreshold, hue: np.ndarray) -> np.ndarray:
    if t.wraps:
        return ((hue >= t.hue_min) | (hue <= t.hue_max)) & (hue <= HUE_MAX)
    return (hue >= t.hue_min) & (hue <= t.hue_max)


class ColourClassifier:
    """BGR image → uint8 image whose bit k is set where colour class k matches."""

    def __init__(self, classes: list[tuple[str, ColourThreshold]]):
        if len(classes) > MAX_CLASSES:
            raise ValueError(f"at most {MAX_CLASSES} colour classes, got {len(classes)}")
        self.names = [name for name, _ in classes]
        self.bit = {name: 1 << k for k, name in enumerate(self.names)}
        value = np.arange(256)
        hue, sat, val = (np.zeros(256, np.uint8) for _ in range(3))
        for name, t in classes:
            bit = self.bit[name]
            hue[hue_accepts(t, value)] |= bit
            sat[value >= t.sat_min] |= bit
            val[value >= t.val_min] |= bit
        self._tables = (hue, sat, val)
        # Whether black (HSV 0, 0, 0) belongs to a class: if not, black pixels can
        # separate windows packed into one image (see pipeline._measure_mosaic).
        self.black_is_unclassified = not (hue[0] & sat[0] & val[0])

    def classify(self, bgr: np.ndarray) -> np.ndarray:
        # Three single-channel lookups are ~5x cheaper per pixel than one on 3 channels.
        h, s, v = cv2.split(cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV))
        hue, sat, val = self._tables
        bits = cv2.bitwise_and(cv2.LUT(h, hue), cv2.LUT(s, sat))
        return cv2.bitwise_and(bits, cv2.LUT(v, val), dst=bits)

    def mask(self, bits: np.ndarray, name: str) -> np.ndarray:
        """Nonzero where class ``name`` matches (what connected components want)."""
        return cv2.bitwise_and(bits, self.bit[name])
