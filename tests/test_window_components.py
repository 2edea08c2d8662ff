"""Vision's connected components of each colour class in windows (window_components.c)
agree with OpenCV's connectedComponentsWithStats on every class, window by window."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.config import ColourThreshold
from fieldnav.services.vision.window_components import (ComponentFinder, SeenWindow, classify, refresh_rows,
                                                         same_pixels)


def components_in_windows(classifier, image, windows, floors, mask_class=-1, mask_min_area=1):
    return ComponentFinder(classifier, floors, mask_class, mask_min_area).find(image, windows)

# Four classes that overlap in hue, so some pixels carry two classes.
CLASSES = [("a", ColourThreshold(0, 60, 60, 40)), ("b", ColourThreshold(40, 100, 60, 40)),
           ("c", ColourThreshold(100, 150, 60, 40)), ("d", ColourThreshold(150, 20, 60, 40))]


def speckled_image(rng, height=90, width=120) -> np.ndarray:
    """Blobs, lines and single pixels of random saturated colours on grey."""
    image = np.full((height, width, 3), 128, np.uint8)
    for _ in range(40):
        hue = int(rng.integers(0, 180))
        bgr = cv2.cvtColor(np.uint8([[[hue, 255, 220]]]), cv2.COLOR_HSV2BGR)[0, 0].tolist()
        kind = rng.integers(3)
        u, v = int(rng.integers(width)), int(rng.integers(height))
        if kind == 0:
            cv2.circle(image, (u, v), int(rng.integers(1, 12)), bgr, -1)
        elif kind == 1:
            cv2.line(image, (u, v), (int(rng.integers(width)), int(rng.integers(height))), bgr, 1)
        else:
            image[v, u] = bgr
    return image


def opencv_components(bits: np.ndarray, bit: int, origin, floor: int) -> list[tuple]:
    if bits.size == 0:
        return []
    n, _, stats, centroids = cv2.connectedComponentsWithStats((bits & bit).astype(np.uint8), connectivity=8)
    du, dv = origin
    return sorted((int(s[4]), int(s[0]) + du, int(s[1]) + dv, int(s[0] + s[2]) + du, int(s[1] + s[3]) + dv,
                   round(c[0] + du, 9), round(c[1] + dv, 9))
                  for s, c in zip(stats[1:], centroids[1:]) if s[4] >= floor)


@pytest.mark.parametrize("seed", range(6))
def test_components_of_every_class_in_every_window_match_opencv(seed):
    rng = np.random.default_rng(seed)
    image = speckled_image(rng)
    classifier = ColourClassifier(CLASSES)
    bits = classifier.classify(image)
    windows = [(0, 0, 120, 90), (10, 5, 70, 60), (50, 40, 51, 41), (100, 0, 120, 90), (30, 30, 30, 40)]
    floors = [1, 3, 1, 6, 1, 1, 1, 1]
    components, masks = components_in_windows(classifier, image, windows, floors, mask_class=1, mask_min_area=5)
    assert [c[0] for c in components] == sorted(c[0] for c in components)       # window by window
    for k, (u0, v0, u1, v1) in enumerate(windows):
        for c in range(len(CLASSES)):
            mine = sorted((area, a0, b0, a1, b1, round(u, 9), round(v, 9))
                          for w, cls, area, a0, b0, a1, b1, _, u, v in components if w == k and cls == c)
            assert mine == opencv_components(bits[v0:v1, u0:u1], 1 << c, (u0, v0), floors[c]), (k, c)
    # Masks: each class-1 component of at least 5 pixels has one, of its bounding box,
    # set on its own pixels (as OpenCV labels them) and nowhere else.
    assert set(masks) == {i for i, c in enumerate(components) if c[1] == 1 and c[2] >= 5}
    assert masks   # the speckles hold some
    for i, mask in masks.items():
        w, _, area, a0, b0, a1, b1, _, _, _ = components[i]
        u0, v0, u1, v1 = windows[w]
        _, labels, stats, _ = cv2.connectedComponentsWithStats((bits[v0:v1, u0:u1] & 2).astype(np.uint8),
                                                               connectivity=8)
        (label,) = [n for n, s in enumerate(stats) if n and (s[0] + u0, s[1] + v0, s[2], s[3], s[4])
                    == (a0, b0, a1 - a0, b1 - b0, area)]
        assert mask.shape == (b1 - b0, a1 - a0)
        assert np.array_equal(mask, np.where(labels[b0 - v0:b1 - v0, a0 - u0:a1 - u0] == label, 255, 0))


def test_masks_that_do_not_fit_the_first_room_are_made_room_for():
    rng = np.random.default_rng(7)
    image = speckled_image(rng, 300, 400)
    classifier = ColourClassifier(CLASSES)
    finder = ComponentFinder(classifier, [1] * 8, 1, 1)
    finder._masks = np.empty(16, np.uint8)   # less than the first mask needs
    components, masks = finder.find(image, [(0, 0, 400, 300)])
    again, same = ComponentFinder(classifier, [1] * 8, 1, 1).find(image, [(0, 0, 400, 300)])
    assert components == again and masks.keys() == same.keys()
    assert all(np.array_equal(masks[i], same[i]) for i in masks)
    assert sum(m.size for m in masks.values()) > 16


def test_components_come_in_the_raster_order_of_their_first_pixel():
    classifier = ColourClassifier(CLASSES)
    image = np.full((20, 20, 3), 128, np.uint8)
    red = cv2.cvtColor(np.uint8([[[30, 255, 220]]]), cv2.COLOR_HSV2BGR)[0, 0]
    image[5:10, 12] = red       # first pixel (12, 5)
    image[2, 15:17] = red       # first pixel (15, 2): earlier in raster order
    image[5, 3] = red           # (3, 5): before (12, 5) on the same row
    components, _ = components_in_windows(classifier, image, [(0, 0, 20, 20)], [1] * 8)
    assert [(c[3], c[4]) for c in components] == [(15, 2), (3, 5), (12, 5)]


def test_many_components_are_all_returned():
    classifier = ColourClassifier(CLASSES)
    image = np.full((64, 64, 3), 128, np.uint8)
    image[::2, ::2] = cv2.cvtColor(np.uint8([[[30, 255, 220]]]), cv2.COLOR_HSV2BGR)[0, 0]   # 1024 single pixels
    components, _ = components_in_windows(classifier, image, [(0, 0, 64, 64)], [1] * 8)
    assert len(components) == 1024


def test_recalled_classes_are_the_looked_up_ones_and_only_identical_rows_are_taken():
    """recall_classes takes a row's class bits from an earlier window only where every
    byte of the row is the same (rows with one byte changed are looked up); the
    bits it gives are classify's, and the components found from them the kernel's own."""
    rng = np.random.default_rng(11)
    classifier = ColourClassifier(CLASSES)
    finder = ComponentFinder(classifier, [1] * 8, mask_class=1, mask_min_area=5)
    window = (7, 4, 107, 84)
    u0, v0, u1, v1 = window
    older, old = speckled_image(rng), speckled_image(rng)
    image = old.copy()
    image[30:50] = speckled_image(rng)[30:50]   # a band that moved ...
    image[60, 50, 1] ^= 1                       # ... and a row one byte off
    image[70:75] = older[70:75]                 # rows seen in another earlier frame
    # Wrong bits in the earlier windows would show: the rows taken from them are not looked up.
    earlier = [SeenWindow(window, w[v0:v1, u0:u1].copy(), classify(classifier, w[v0:v1, u0:u1])) for w in (old, older)]
    classes, source = finder.recall_classes(image, window, earlier)
    assert np.array_equal(classes, classify(classifier, image[v0:v1, u0:u1]))

    def same_row(a: np.ndarray, v: int) -> bool:
        return np.array_equal(image[v, u0:u1], a[v, u0:u1])

    expected = [0 if same_row(old, v) else 1 if same_row(older, v) else -1 for v in range(v0, v1)]
    assert source.tolist() == expected
    assert expected.count(1) == 5 and source[60 - v0] == -1 and expected.count(-1) == 21

    def found(classes_given):
        components, masks, sides = finder.find_reaching(image, [window], classes_given)
        return components, {i: m.tolist() for i, m in masks.items()}, sides

    assert found({0: classes}) == found(None)
    assert found({0: np.zeros_like(classes)})[0] == []   # the kernel labels the classes it is given
    with pytest.raises(ValueError, match="10 x 10 x 3 pixels and 10 x 10 class bits of window"):
        SeenWindow((0, 0, 10, 10), image[:12, :10].copy(), np.zeros((12, 10), np.uint8))


MARK = 0x80   # a class bit CLASSES do not use: bits recalled from a window marked with it show


def test_rows_and_stretches_are_recalled_from_windows_at_other_places():
    """A window a robot at its edge has grown by some rows or columns shares the rest
    with windows kept at other places: the rows one of them holds whole and the same
    are taken from it, and of the others each stretch of 32 pixels an earlier window
    holds and has the same; every bit is classify's."""
    rng = np.random.default_rng(21)
    classifier = ColourClassifier(CLASSES)
    finder = ComponentFinder(classifier, [1] * 8, mask_class=1, mask_min_area=5)
    image = speckled_image(rng, 120, 240)
    window = (40, 30, 140, 90)
    u0, v0, u1, v1 = window
    taller, wider = (40, 20, 140, 70), (60, 50, 200, 120)    # rows 30-69 of the window whole; columns 60-139

    def kept(place, frame):
        a0, b0, a1, b1 = place
        return SeenWindow(place, frame[b0:b1, a0:a1].copy(), classify(classifier, frame[b0:b1, a0:a1]) | MARK)

    seen = image.copy()
    seen[40:45] ^= 1                                         # rows that were different in every byte then
    classes, source = finder.recall_classes(image, window, [kept(taller, seen), kept(wider, image)])
    assert np.array_equal(classes & (0xFF ^ MARK), classify(classifier, image[v0:v1, u0:u1]))
    rows = np.arange(v0, v1)
    assert source.tolist() == [0 if 30 <= y < 70 and not 40 <= y < 45 else -1 for y in rows]
    expected = np.zeros((v1 - v0, u1 - u0), bool)
    expected[source == 0] = True
    expected[rows >= 70, 32:100] = True    # window columns 32-99: whole tiles inside the wider window's 20-99
    assert np.array_equal((classes & MARK) != 0, expected)
    # Nothing held: every bit looked up.
    nowhere = finder.recall_classes(image, window, [kept((150, 0, 240, 30), image)])
    assert np.array_equal(nowhere[0], classify(classifier, image[v0:v1, u0:u1])) and (nowhere[1] == -1).all()


def test_a_kept_copy_refreshed_from_its_recalled_rows_is_the_windows_copy():
    """refresh_rows, which makes a kept window's copy that of a window whose rows were
    in part recalled from it, copying in only the other rows, gives what a new copy of
    the window gives, byte for byte (the window memo keeps that copy in its place)."""
    rng = np.random.default_rng(5)
    classifier = ColourClassifier(CLASSES)
    finder = ComponentFinder(classifier, [1] * 8, mask_class=1, mask_min_area=5)
    window = (3, 9, 98, 77)
    u0, v0, u1, v1 = window
    old, older = speckled_image(rng), speckled_image(rng)
    image = old.copy()
    image[20:31] = speckled_image(rng)[20:31]   # a band that moved
    image[40, 9, 2] ^= 1                        # a row one byte off
    image[50:53] = older[50:53]                 # rows of another earlier window
    earlier = [SeenWindow(window, w[v0:v1, u0:u1].copy(), classify(classifier, w[v0:v1, u0:u1])) for w in (old, older)]
    _, source = finder.recall_classes(image, window, earlier)
    assert set(source.tolist()) == {-1, 0, 1}
    kept = earlier[0].pixels
    refresh_rows(kept, image, window, source, 0)
    assert np.array_equal(kept, image[v0:v1, u0:u1])
    with pytest.raises(ValueError, match="must be a contiguous 68x95x3"):
        refresh_rows(kept[:10], image, window, source, 0)


def test_a_window_is_the_same_as_its_copy_only_where_every_byte_is():
    """same_pixels, the window memo's test of a hit, is numpy's equality of the window
    and the copy: a byte changed in any row, channel or corner is a difference."""
    rng = np.random.default_rng(8)
    image = speckled_image(rng)
    window = (5, 7, 61, 50)
    u0, v0, u1, v1 = window
    seen = SeenWindow(window, image[v0:v1, u0:u1].copy(), np.zeros((v1 - v0, u1 - u0), np.uint8))
    assert same_pixels(image, window, seen)
    for v, u, c in ((v0, u0, 0), (v1 - 1, u1 - 1, 2), (20, 30, 1), (v0, u1 - 1, 2)):
        changed = image.copy()
        changed[v, u, c] ^= 1
        assert not same_pixels(changed, window, seen)
        assert np.array_equal(changed[v0:v1, u0:u1], seen.pixels) is False
    changed = image.copy()
    changed[v0 - 1, u0:u1] ^= 1      # outside the window: no difference
    changed[v0:v1, u1] ^= 1
    assert same_pixels(changed, window, seen)
    with pytest.raises(ValueError, match="must be 43x55x3, got \\(43, 56, 3\\)"):
        same_pixels(image, (5, 7, 60, 50), seen)


def test_a_window_off_the_image_is_refused_by_name():
    classifier = ColourClassifier(CLASSES)
    with pytest.raises(ValueError, match=r"window \(0, 0, 21, 5\) does not fit a 20x20 image"):
        components_in_windows(classifier, np.zeros((20, 20, 3), np.uint8), [(0, 0, 5, 5), (0, 0, 21, 5)], [1] * 8)


def test_the_pipeline_sees_a_strided_frame_as_its_contiguous_copy():
    from fieldnav.core.scene import parse_scene
    from fieldnav.services.field_emu.render import Renderer
    from fieldnav.services.vision.config import load_vision_config
    from fieldnav.services.vision.pipeline import VisionPipeline
    config = load_vision_config()
    scene = parse_scene({"robot": {"id": 1, "x_mm": -300.0, "y_mm": 100.0}, "goal": {"x_mm": 500.0, "y_mm": 0.0},
                         "obstacles": [{"shape": "circle", "center_mm": [0.0, 0.0], "radius_mm": 120.0}]}, "t")
    frame = Renderer(scene, config.marker).render([(-300.0, 100.0, 0.5, 1)], 0.0)
    wide = np.zeros((480, 1280, 3), np.uint8)
    wide[:, ::2] = frame                                     # every other column: not adjacent pixels
    strided = VisionPipeline(config).process(wide[:, ::2], 0, 0, 3.0)
    plain = VisionPipeline(config).process(frame, 0, 0, 3.0)
    assert strided == plain and not strided.robots[0].missing


def test_the_pipeline_sees_a_frame_with_padded_rows_as_its_copy():
    """A frame whose rows lie apart in a larger buffer (a crop: adjacent pixels, rows not
    one after the other) gives what its contiguous copy gives: the kernels read it in
    place, the candidate grid, the windows and the bridge test of two nearby circles."""
    from fieldnav.core.scene import parse_scene
    from fieldnav.services.field_emu.render import Renderer
    from fieldnav.services.vision.config import load_vision_config
    from fieldnav.services.vision.pipeline import VisionPipeline
    config = load_vision_config()
    scene = parse_scene({"robot": {"id": 1, "x_mm": -300.0, "y_mm": 100.0}, "goal": {"x_mm": 500.0, "y_mm": 0.0},
                         "obstacles": [{"shape": "circle", "center_mm": [0.0, 0.0], "radius_mm": 60.0},
                                       {"shape": "circle", "center_mm": [130.0, 0.0], "radius_mm": 60.0}]}, "t")
    frame = Renderer(scene, config.marker).render([(-300.0, 100.0, 0.5, 1)], 0.0)
    larger = np.zeros((500, 700, 3), np.uint8)
    larger[10:490, 30:670] = frame
    crop = larger[10:490, 30:670]
    assert not crop.flags.c_contiguous and crop.strides[1:] == (3, 1)
    cropped, plain = VisionPipeline(config), VisionPipeline(config)
    for seq in range(3):   # again: the memories' hits too
        seen = cropped.process(crop, seq * 100_000_000, seq, 3.0)
        assert seen == plain.process(frame.copy(), seq * 100_000_000, seq, 3.0)
        assert len(seen.obstacles) == 2 and not seen.robots[0].missing


def colours_at_the_classes_bounds(rng, n: int, least_chroma: int, least_value: int) -> np.ndarray:
    """n BGR colours whose chroma (largest channel less smallest) or value (largest
    channel) lies within two levels of the least a class has, the other free."""
    at_chroma = rng.random(n) < 0.5
    chroma = np.where(at_chroma, rng.integers(least_chroma - 2, least_chroma + 3, n), rng.integers(0, 256, n))
    value = np.where(at_chroma, rng.integers(0, 256, n), rng.integers(least_value - 2, least_value + 3, n))
    value = np.clip(np.maximum(value, chroma), 0, 255)
    low = value - np.minimum(chroma, value)
    middle = low + (rng.random(n) * (value - low + 1)).astype(int).clip(0, value - low)
    channels = np.stack((value, low, middle), axis=1)
    return np.take_along_axis(channels, rng.permuted(np.tile([0, 1, 2], (n, 1)), axis=1), axis=1).astype(np.uint8)


@pytest.mark.parametrize("seed", range(4))
def test_pixels_at_the_grey_and_dark_bounds_are_classed_as_the_table_says(seed):
    """The kernel takes five pixels at a time as classless when each is greyer or darker
    than every class's colours (the summary's least chroma and value): on colours
    within two levels of those bounds, in windows of every width from 1 to 13 (every
    place in a group of five, and the row's tail), the components are OpenCV's on the
    table's own classes."""
    from fieldnav._vision_kernels import lib
    from fieldnav.services.vision.window_components import colour_summary
    rng = np.random.default_rng(seed)
    classifier = ColourClassifier(CLASSES)
    summary = colour_summary(classifier)
    least_chroma, least_value = int(summary[lib.WC_SUMMARY_LEAST_CHROMA]), int(summary[lib.WC_SUMMARY_LEAST_VALUE])
    assert 5 < least_chroma < 100 and 5 < least_value < 100   # bounds that leave grey and dark pixels out
    height, width = 40, 96
    image = colours_at_the_classes_bounds(rng, height * width, least_chroma, least_value).reshape(height, width, 3)
    bits = classifier.classify(image)
    assert 0.1 < np.count_nonzero(bits) / bits.size < 0.9   # the bounds cut through these colours
    windows = [(u, v, u + w, v + 3) for w in range(1, 14) for u, v in ((0, 3 * w - 3), (width - w, 3 * w - 3))]
    components, _ = components_in_windows(classifier, image, windows, [1] * 8)
    for k, (u0, v0, u1, v1) in enumerate(windows):
        for c in range(len(CLASSES)):
            mine = sorted((area, a0, b0, a1, b1, round(u, 9), round(v, 9))
                          for w, cls, area, a0, b0, a1, b1, _, u, v in components if w == k and cls == c)
            assert mine == opencv_components(bits[v0:v1, u0:u1], 1 << c, (u0, v0), 1), (k, c)


@pytest.mark.parametrize("seed", range(4))
def test_the_grids_classes_read_four_pixels_at_a_time_are_the_tables(seed):
    """The candidate pass's look-up (summary_lookup, through classify and classify_grid)
    takes four pixels at a time as classless when each is greyer or darker than every
    class's colours: on colours within two levels of those bounds, on grids of every
    step from 1 to 7 and offset, over frames of widths that leave every place in a
    group of four and the row's tail, its bits are the table's own."""
    from fieldnav._vision_kernels import lib
    from fieldnav.services.vision.window_components import classify_grid, colour_summary
    rng = np.random.default_rng(seed)
    classifier = ColourClassifier(CLASSES)
    summary = colour_summary(classifier)
    least_chroma, least_value = int(summary[lib.WC_SUMMARY_LEAST_CHROMA]), int(summary[lib.WC_SUMMARY_LEAST_VALUE])
    for width in (1, 4, 5, 9, 23, 64):
        height = 11
        image = colours_at_the_classes_bounds(rng, height * width, least_chroma, least_value).reshape(height, width, 3)
        image[::3, : width // 2] = 120   # runs of grey, classless at once
        bits = classifier.classify(image)
        assert np.array_equal(classify(classifier, image), bits)
        for step in range(1, 8):
            for offset in range(min(step, width)):
                grid = bits[offset::step, offset::step]
                assert np.array_equal(classify_grid(classifier, image, offset, step), grid), (width, step, offset)
                assert np.array_equal(classify(classifier, image[offset::step, offset::step]), grid)
