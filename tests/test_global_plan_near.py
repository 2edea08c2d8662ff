"""The hybrid navigator's grid from one window per obstacle (global_plan.rasterise_near)
against the whole grid's distance transform (global_plan.rasterise)."""
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from fieldnav._planner_kernels import ffi, lib
from fieldnav.services.planner.global_plan import rasterise, rasterise_near

HYBRID_RADII_MM = (90.0, 102.0, 110.0)   # the robot's radius, plus the plan margin, plus a cell


def _random_world(rng):
    """A field of awkward size with polygons (convex and not, some across the edges or off the
    field) and circles."""
    field = (float(rng.choice([3000.0, 3010.0, 2000.0, 1234.5])), float(rng.choice([2000.0, 1990.0, 1500.0, 777.7])))
    polygons = []
    for _ in range(rng.integers(0, 8)):
        cx = rng.uniform(-field[0] / 2 - 200, field[0] / 2 + 200)
        cy = rng.uniform(-field[1] / 2 - 200, field[1] / 2 + 200)
        n = int(rng.integers(3, 12))
        angles = np.sort(rng.uniform(0, 2 * math.pi, n)) if rng.random() < 0.5 else rng.uniform(0, 2 * math.pi, n)
        radii = rng.uniform(5, 400, n)
        polygons.append(np.c_[cx + radii * np.cos(angles), cy + radii * np.sin(angles)])
    circles = [(rng.uniform(-field[0] / 2 - 100, field[0] / 2 + 100), rng.uniform(-field[1] / 2 - 100, field[1] / 2 + 100),
                rng.uniform(1, 200)) for _ in range(rng.integers(0, 4))]
    return field, polygons, circles


def _exactly_rounded(grid, supersample):
    """rasterise's clearances with each distance the float32 nearest the exact one (cv2's own
    transform gives that; IPP's, on one thread or small images, is a unit in the last place off at times)."""
    scale = supersample / grid.cell_mm
    px = (grid.clearance_mm * scale).astype(np.float32).astype(np.float64)
    return np.sqrt(np.rint(px ** 2)).astype(np.float32).astype(float) / scale


@pytest.fixture(params=[None, 1], ids=["opencv-default-threads", "opencv-one-thread"])
def opencv_threads(request):
    """OpenCV's default thread count, then one thread (IPP's transform), restored after."""
    before = cv2.getNumThreads()
    if request.param is not None:
        cv2.setNumThreads(request.param)
    yield request.param
    cv2.setNumThreads(before)


def test_the_capped_grid_is_the_whole_grid_capped_on_random_worlds(opencv_threads):
    rng = np.random.default_rng(1)
    for _ in range(120):
        field, polygons, circles = _random_world(rng)
        supersample = int(rng.choice([2, 4]))
        cell_mm = float(rng.choice([20.0, 25.0]))
        cap_mm = float(rng.choice([110.0, 222.0, 37.3]))
        whole = rasterise(field, cell_mm, polygons, circles, supersample=supersample)
        near = rasterise_near(field, cell_mm, polygons, circles, supersample=supersample, cap_mm=cap_mm)
        assert near.shape == whole.shape and near.field_size_mm == whole.field_size_mm
        assert np.array_equal(near.clearance_mm, np.minimum(_exactly_rounded(whole, supersample), cap_mm))
        for radius in (r for r in HYBRID_RADII_MM if r <= cap_mm):
            assert np.array_equal(near.free(radius), whole.free(radius))
        # Asked again, the remembered windows give the same grid.
        again = rasterise_near(field, cell_mm, polygons, circles, supersample=supersample, cap_mm=cap_mm)
        assert np.array_equal(again.clearance_mm, near.clearance_mm)


def test_a_capped_grid_refuses_radii_beyond_its_cap():
    grid = rasterise_near((3000.0, 2000.0), 20.0, [], [], supersample=2, cap_mm=110.0)
    assert grid.free(110.0).shape == (100, 150)
    with pytest.raises(ValueError, match="capped at 110.0 mm"):
        grid.free(120.0)


def test_an_obstacle_off_the_field_changes_nothing_and_an_empty_field_is_its_edges():
    empty = rasterise_near((3000.0, 2000.0), 20.0, [], [], supersample=2, cap_mm=500.0)
    off = rasterise_near((3000.0, 2000.0), 20.0, [np.array([(5000, 5000), (5100, 5000), (5100, 5100)], float)],
                         [(-9000.0, 0.0, 50.0)], supersample=2, cap_mm=500.0)
    assert np.array_equal(empty.clearance_mm, off.clearance_mm)
    # A cell centre's distance to the frame round the grid: 10 mm pixels, the centre pixel 1 in.
    assert empty.clearance_mm[0, 75] == 20.0 and empty.clearance_mm[50, 0] == 20.0
    assert empty.clearance_mm[50, 75] == 500.0


def _sampled(image, first, step):
    rows, cols = image.shape
    out = np.empty((len(range(first, rows, step)), len(range(first, cols, step))), np.float32)
    assert lib.sampled_distances(ffi.from_buffer("uint8_t[]", np.ascontiguousarray(image, np.uint8)), rows, cols,
                                 first, step, ffi.from_buffer("float[]", out)) == 0
    return out


def test_sampled_distances_are_the_exact_euclidean_ones_rounded_to_float32():
    rng = np.random.default_rng(7)
    for _ in range(200):
        rows, cols = int(rng.integers(3, 40)), int(rng.integers(3, 40))
        image = (rng.random((rows, cols)) < rng.choice([0.0, 0.005, 0.05, 0.3])).astype(np.uint8)
        first, step = int(rng.integers(0, 3)), int(rng.integers(1, 4))
        ys, xs = np.nonzero(image)
        r, c = np.mgrid[first:rows:step, first:cols:step]
        if len(ys):
            squared = ((r[..., None] - ys) ** 2 + (c[..., None] - xs) ** 2).min(axis=-1)
            expected = np.sqrt(squared.astype(np.float64)).astype(np.float32)
        else:
            expected = np.full(r.shape, np.inf, np.float32)
        assert np.array_equal(_sampled(image, first, step), expected)


def test_hybrid_plans_on_the_exact_grid_whatever_opencv_s_thread_count(opencv_threads):
    """Where A* reads hybrid's plan grid (free cells, penalty) it is the whole grid with
    every distance exactly rounded: the same plans on one thread or several."""
    from fieldnav.services.planner.hybrid import CELL_MM, GRID_SUPERSAMPLE, HybridMemory, _plan_grid, plan_costs
    rng = np.random.default_rng(7)
    for _ in range(40):
        field, polygons, circles = _random_world(rng)
        memory = HybridMemory(shapes=(field, polygons, circles), grids=1)
        whole = rasterise(field, CELL_MM, polygons, circles, supersample=GRID_SUPERSAMPLE)
        exact = replace(whole, clearance_mm=_exactly_rounded(whole, GRID_SUPERSAMPLE))
        for radius in (90.0, 85.5):
            memory.plan_grid = None
            free, penalty = plan_costs(_plan_grid(memory, radius), radius)
            exact_free, exact_penalty = plan_costs(exact, radius)
            assert np.array_equal(free, exact_free)
            assert np.array_equal(penalty, exact_penalty)
