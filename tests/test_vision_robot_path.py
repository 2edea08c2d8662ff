"""The windowed pipeline's robot path in C (window_components.c: the colour table read
through its per-cube summary, and which window sides a component reaches) agrees with
the Python reference path (the full colour table, OpenCV's connected components, the
edge test in Python) on real rendered frames of the benchmark field with 1 and with
11 robots driving."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from fieldnav.services.vision.colour_classes import MAX_CLASSES, ColourClassifier, colour_table
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.floor_model import FloorModel
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.stages.candidates import candidate_rects, coarse_factor
from fieldnav.services.vision.stages.blobs import Blob
from fieldnav.services.vision.stages.components import TOUCH_AREA_FRACTION, WindowComponents, min_areas
from fieldnav.services.vision.stages.windows import measure_windows, merge_rects, reached_sides, window_rects
from fieldnav.services.vision.field_mapping import Orthographic
from fieldnav.services.vision.tools import testset
from fieldnav._vision_kernels import lib
from fieldnav.services.vision.window_components import ComponentFinder, classify, colour_summary, merge_windows

CONFIG = load_vision_config()
FRAMES = 6
MIXED = 0xFF


@pytest.fixture(scope="module", params=[1, 11], ids=["1-robot", "11-robots"])
def rendered(request):
    """Frames of the benchmark field with n robots, and a classifier for their floor."""
    scene, frames = testset.bench_frames(640, 480, request.param, FRAMES, CONFIG.marker)
    floor = FloorModel()
    floor.observe(frames[0])
    assert floor.floor_bgr is not None   # the floor is folded into the table, as in the pipeline
    classifier = ColourClassifier(CONFIG.colour_classes(), floor.floor_bgr)
    mapping = Orthographic(640, 480, scene.camera.mm_per_px)
    return request.param, frames, classifier, mapping


def blob_rows(found) -> list[tuple]:
    return [(name, b.area, b.u, b.v, b.rect, b.label, None if b.contour is None else b.contour.tolist())
            for name, blobs in found.blobs.items() for b in blobs]


def test_the_summary_answers_only_for_cubes_whose_colours_share_their_classes(rendered):
    _, _, classifier, _ = rendered
    summary = colour_summary(classifier)
    table = np.asarray(colour_table(classifier.thresholds, classifier.floor_bgr))
    table = table.reshape(32, 8, 32, 8, 32, 8)   # R, G, B (index B | G << 8 | R << 16): cube, level in it
    low, high = table.min(axis=(1, 3, 5)), table.max(axis=(1, 3, 5))
    shared = np.where(low == high, low, MIXED).reshape(-1)
    cells = summary[:lib.WC_SUMMARY_CELLS]
    assert np.array_equal(cells, shared)
    assert 0 < np.count_nonzero(cells == MIXED) < cells.size / 2   # both kinds occur
    # After the cells: the least chroma and value of any colour with a class.
    colour = np.flatnonzero(np.asarray(colour_table(classifier.thresholds, classifier.floor_bgr)))
    bgr = np.stack((colour & 255, (colour >> 8) & 255, colour >> 16))
    assert summary[lib.WC_SUMMARY_LEAST_CHROMA] == (bgr.max(axis=0) - bgr.min(axis=0)).min()
    assert summary[lib.WC_SUMMARY_LEAST_VALUE] == bgr.max(axis=0).min()


def test_c_and_python_components_agree_in_the_pipelines_windows(rendered):
    n_robots, frames, classifier, mapping = rendered
    min_area = min_areas(CONFIG.area, classifier.names)
    floors = [max(1, int(min_area[name] * TOUCH_AREA_FRACTION)) for name in classifier.names]
    floors += [1 << 30] * (MAX_CLASSES - len(floors))
    finder = ComponentFinder(classifier, floors)
    f = coarse_factor(CONFIG.search, CONFIG.marker, mapping)
    robot_windows = 0
    for image in frames:
        windows = window_rects(candidate_rects(classifier, image, f), 640, 480)
        components, _, sides = finder.find_reaching(image, windows)
        for k, (u0, v0, u1, v1) in enumerate(windows):
            bits = classifier.classify(image[v0:v1, u0:u1])   # the full table, no summary
            reference = []
            for c in range(len(classifier.names)):
                _, _, stats, centroids = cv2.connectedComponentsWithStats(((bits >> c) & 1).astype(np.uint8),
                                                                          connectivity=8)
                reference += sorted((c, int(s[4]), int(s[0]) + u0, int(s[1]) + v0, int(s[0] + s[2]) + u0,
                                     int(s[1] + s[3]) + v0, round(cu + u0, 9), round(cv + v0, 9))
                                    for s, (cu, cv) in zip(stats[1:], centroids[1:]) if s[4] >= floors[c])
            mine = [(c, area, a0, b0, a1, b1, round(u, 9), round(v, 9))
                    for w, c, area, a0, b0, a1, b1, _, u, v in components if w == k]
            assert sorted(mine) == sorted(reference), (k, windows[k])
            edge = [Blob(r[1], r[6], r[7], (r[2], r[3], r[4], r[5])) for r in reference]
            assert sides[k] == reached_sides(windows[k], edge, 640, 480), windows[k]
        robot_windows += len(windows)
    assert robot_windows >= FRAMES * (n_robots + 4)   # every robot, the goal and three obstacles: own windows


def test_c_and_python_edge_tests_grow_the_same_windows(rendered):
    n_robots, frames, classifier, mapping = rendered
    components = WindowComponents(classifier, min_areas(CONFIG.area, classifier.names))
    f = coarse_factor(CONFIG.search, CONFIG.marker, mapping)
    for image in frames:
        # Windows as the candidates give them, and cut down to half their size, so that
        # objects run off their sides and they have to grow.
        rects = candidate_rects(classifier, image, f)
        halves = [(u0, v0, (u0 + u1) // 2, (v0 + v1) // 2) for u0, v0, u1, v1 in rects]
        whole = None
        for start in (rects, halves):
            in_c = measure_windows(lambda w: components.measure_reaching(image, w), start, 640, 480, f)
            in_python = measure_windows(lambda w: components.measure(image, w), start, 640, 480, f)
            assert blob_rows(in_c) == blob_rows(in_python)
            if whole is None:
                whole = blob_rows(in_c)
                assert len(in_c.of("rear_patch")) == len(in_c.of("front_patch")) == n_robots
        # What the halved windows still hold they grew around until it was whole.
        grown = blob_rows(in_c)
        assert grown and all(row in whole for row in grown if row[0] != "obstacle")
        assert {row[:5] for row in grown} <= {row[:5] for row in whole}


def test_the_pipeline_finds_every_robot_in_every_frame_as_the_full_frame_pipeline_does(rendered):
    n_robots, frames, _, mapping = rendered
    ids = list(range(1, n_robots + 1))
    windowed, full = VisionPipeline(CONFIG, ids), VisionPipeline(CONFIG, ids, strategy="full_frame")
    for i, image in enumerate(frames):
        a = windowed.process(image, i * 100_000_000, i, mapping.mm_per_px)
        b = full.process(image, i * 100_000_000, i, mapping.mm_per_px)
        assert sum(not r.missing for r in a.robots) == n_robots
        assert [r.id for r in a.robots] == [r.id for r in b.robots]
        # The same pixels, their centroids summed in another order: equal to rounding.
        assert np.array([(r.x_mm, r.y_mm, r.theta_rad) for r in a.robots]) == pytest.approx(
            np.array([(r.x_mm, r.y_mm, r.theta_rad) for r in b.robots]), abs=1e-9)


def test_c_and_python_merges_of_windows_agree():
    rng = np.random.default_rng(4)
    for n in [0, 1, 2, 5, 20, 60] * 5:
        u0, v0 = rng.integers(0, 600, n), rng.integers(0, 440, n)
        rects = [(int(a), int(b), int(a + w), int(b + h))
                 for a, b, w, h in zip(u0, v0, rng.integers(1, 80, n), rng.integers(1, 80, n))]
        assert merge_windows(rects) == merge_rects(rects), rects
    # Equal u0 (the sort must keep the given order), touching only, and a chain.
    for rects in ([(5, 0, 10, 10), (5, 20, 10, 30), (5, 5, 10, 25)], [(0, 0, 10, 10), (10, 0, 20, 10)],
                  [(0, 0, 10, 10), (8, 0, 20, 4), (15, 3, 30, 9)], [(30, 30, 40, 40), (0, 0, 10, 10), (5, 5, 35, 35)]):
        assert merge_windows(rects) == merge_rects(rects), rects


def test_the_candidate_grid_read_through_the_summary_has_the_tables_classes(rendered):
    _, frames, classifier, _ = rendered
    for image in frames:
        for f in (1, 5, 8):
            grid = image[f // 2::f, f // 2::f]
            assert np.array_equal(classify(classifier, grid), classifier.classify(grid))
