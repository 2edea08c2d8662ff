"""Vision's colour lookup: the one-table path gives exactly the bits of OpenCV's HSV
thresholds (thesis fig. 3.6), for every one of the 2^24 colours."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from fieldnav.services.vision.colour_classes import (TABLE_BYTES, ColourClassifier, build_colour_table,
                                                     colour_table, table_cache_path, table_colours)
from fieldnav.services.vision.config import ColourThreshold, load_vision_config
from fieldnav.services.vision.pipeline import colour_mask

DEFAULT_CLASSES = load_vision_config().colour_classes()
# A wrapping hue band, thresholds at the ends of their ranges, an empty band.
ODD_CLASSES = [("wrap", ColourThreshold(175, 3, 0, 0)), ("bright", ColourThreshold(0, 179, 255, 255)),
               ("none", ColourThreshold(100, 99, 0, 0)), ("low", ColourThreshold(0, 0, 1, 1))]


def every_colour() -> np.ndarray:
    return table_colours(0, TABLE_BYTES)[:, :, :3]


@pytest.mark.parametrize("classes", [DEFAULT_CLASSES, ODD_CLASSES], ids=["default", "odd"])
def test_every_colour_gets_the_classes_whose_hsv_thresholds_accept_it(classes):
    table = build_colour_table(tuple(t for _, t in classes)).reshape(4096, 4096)   # the making, not the cache
    hsv = cv2.cvtColor(np.ascontiguousarray(every_colour()), cv2.COLOR_BGR2HSV)
    for k, (name, threshold) in enumerate(classes):
        accepted = colour_mask(hsv, threshold) > 0
        has_bit = (table & (1 << k)) > 0
        assert np.array_equal(has_bit, accepted), f"class {name}: {np.count_nonzero(has_bit != accepted)} colours differ"
    assert not table[0, 0] or classes is ODD_CLASSES   # black is in no default class


def test_windows_grids_and_out_views_read_and_write_in_place():
    classifier = ColourClassifier(DEFAULT_CLASSES)
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    whole = classifier.classify(image)
    assert np.array_equal(classifier.classify(image[10:50, 20:90]), whole[10:50, 20:90])
    assert np.array_equal(classifier.classify(image[3::8, 5::8]), whole[3::8, 5::8])
    assert np.array_equal(classifier.classify(image[::-1, ::-1]), whole[::-1, ::-1])
    mosaic = np.zeros((60, 200), np.uint8)
    classifier.classify(image[10:50, 20:90], out=mosaic[5:45, 100:170])
    assert np.array_equal(mosaic[5:45, 100:170], whole[10:50, 20:90])
    assert not mosaic[:5].any() and not mosaic[45:].any() and not mosaic[:, :100].any()


def test_wrong_images_are_refused_with_their_shape():
    classifier = ColourClassifier(DEFAULT_CLASSES)
    with pytest.raises(ValueError, match=r"\(10, 10\)"):
        classifier.classify(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="float32"):
        classifier.classify(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="out must be a 4x4"):
        classifier.classify(np.zeros((4, 4, 3), np.uint8), out=np.zeros((4, 5), np.uint8))



def test_tables_are_kept_on_disk_whole_and_rebuilt_when_damaged(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    thresholds = tuple(t for _, t in ODD_CLASSES)
    colour_table.cache_clear()
    built = np.array(colour_table(thresholds))
    path = table_cache_path(thresholds)
    assert path.is_relative_to(tmp_path) and path.stat().st_size == 1 << 24
    assert [p.name for p in path.parent.iterdir()] == [path.name]          # no part files left
    colour_table.cache_clear()
    mapped = colour_table(thresholds)
    assert isinstance(mapped, np.memmap) and np.array_equal(mapped, built)
    path.write_bytes(b"\x00" * 1000)                                        # cut short
    colour_table.cache_clear()
    rebuilt = colour_table(thresholds)
    assert not isinstance(rebuilt, np.memmap) and np.array_equal(rebuilt, built)
    assert path.stat().st_size == 1 << 24
    colour_table.cache_clear()
