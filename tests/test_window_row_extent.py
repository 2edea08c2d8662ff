"""window_components.c notes each row's classes and the columns they span while it
classifies the row (classify_row_noting); where a window's classes come in already
looked up, row_extent finds them in the bits. Both must give the same components:
on windows of every width from 1 to 13 and wider ones, with classes at a row's first
and last column, in its tail after the groups of five, and in no column at all."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.config import ColourThreshold
from fieldnav.services.vision.window_components import ComponentFinder, classify

CLASSES = [("a", ColourThreshold(0, 60, 60, 40)), ("b", ColourThreshold(40, 100, 60, 40)),
           ("c", ColourThreshold(100, 150, 60, 40)), ("d", ColourThreshold(150, 20, 60, 40))]


def coloured(rng, n: int) -> np.ndarray:
    """n saturated BGR colours of random hue (each of some class or none)."""
    hsv = np.stack([rng.integers(0, 180, n), np.full(n, 255), np.full(n, 220)], axis=1).astype(np.uint8)
    return cv2.cvtColor(hsv.reshape(-1, 1, 3), cv2.COLOR_HSV2BGR).reshape(n, 3)


@pytest.mark.parametrize("seed", range(4))
def test_the_row_extent_noted_while_classifying_is_row_extents(seed):
    rng = np.random.default_rng(seed)
    height, width = 60, 90
    image = np.full((height, width, 3), 128, np.uint8)            # grey: classless five at a time
    spots = rng.random((height, width)) < float(rng.choice([0.02, 0.1, 0.4]))
    image[spots] = coloured(rng, int(spots.sum()))
    image[::7] = 128                                               # rows of no class
    image[3, :] = coloured(rng, width)                             # a row coloured end to end
    classifier = ColourClassifier(CLASSES)
    finder = ComponentFinder(classifier, [1] * 8, mask_class=1, mask_min_area=3)
    windows = [(u, v, u + w, v + 4) for w in range(1, 14) for u, v in ((0, 4 * w - 4), (width - w, 4 * w - 4))]
    windows += [(0, 0, width, height), (5, 2, 64, 40), (int(rng.integers(0, 40)), 41, 89, 60)]
    for window in windows:
        u0, v0, u1, v1 = window
        given = {0: classify(classifier, image[v0:v1, u0:u1])}
        looked_up, masks, sides = finder.find_reaching(image, [window])
        masks = {i: m.tolist() for i, m in masks.items()}
        from_bits, bits_masks, bits_sides = finder.find_reaching(image, [window], given)
        assert (looked_up, masks, sides) == (from_bits, {i: m.tolist() for i, m in bits_masks.items()},
                                             bits_sides), window
