"""The planner's C kernels against the numpy they replaced, written out here as the reference:
line of sight and string pulling (grid_astar.c), the closest sensed point (sensing.c) and
the robot's place on its path (path_geometry.c). Each must give the same answer bit for bit,
but for a bearing, where numpy's vectorised arctan2 and the C library's atan2 may differ
in the last bit."""
import math

import numpy as np
import pytest

from fieldnav._planner_kernels import ffi, lib
from fieldnav.core.messages import Obstacle
from fieldnav.services.planner.global_plan import line_is_free, shortcut
from fieldnav.services.planner.perception import Perception


def _numpy_line_is_free(free, a, b):
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2) + 1
    t = np.arange(n + 1) / n
    rows = np.rint(a[0] + t * (b[0] - a[0])).astype(int)
    cols = np.rint(a[1] + t * (b[1] - a[1])).astype(int)
    return bool(free[rows, cols].all())


def _numpy_shortcut(free, path):
    if len(path) < 3:
        return list(path)
    out, i = [path[0]], 0
    for j in range(2, len(path)):
        if not _numpy_line_is_free(free, path[i], path[j]):
            i = j - 1
            out.append(path[i])
    return out + [path[-1]]


def test_line_of_sight_and_string_pulling_sample_the_cells_numpy_sampled():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        rows, cols = int(rng.integers(1, 50)), int(rng.integers(1, 70))
        free = rng.random((rows, cols)) < rng.uniform(0.5, 1.0)
        a = (int(rng.integers(rows)), int(rng.integers(cols)))
        b = (int(rng.integers(rows)), int(rng.integers(cols)))
        for cells in (free, np.asfortranarray(free), free.astype(np.uint8)):
            assert line_is_free(cells, a, b) == _numpy_line_is_free(free, a, b)
        path = [(int(rng.integers(rows)), int(rng.integers(cols))) for _ in range(rng.integers(0, 30))]
        assert shortcut(free, path) == _numpy_shortcut(free, path)


def test_line_of_sight_sees_a_change_made_to_the_same_array():
    free = np.ones((10, 10), bool)
    assert line_is_free(free, (0, 0), (9, 9))
    free[5, 5] = False
    assert not line_is_free(free, (0, 0), (9, 9))


def _numpy_closest(perception, range_mm, half_angle_rad):
    seen = perception.sense_points(range_mm, half_angle_rad)
    if seen.bearing_rad.size == 0:
        return None
    i = int(np.argmin(seen.centre_distance_mm))
    return (float(seen.x_mm[i]), float(seen.y_mm[i]), float(seen.centre_distance_mm[i]),
            float(seen.bearing_rad[i]), int(seen.obstacle_index[i]))


def test_the_closest_sensed_point_is_sense_points_closest():
    rng = np.random.default_rng(5)
    for _ in range(2000):
        obstacles = []
        for _ in range(rng.integers(0, 5)):
            points = rng.normal(size=(rng.integers(1, 30), 2)) * 200
            if rng.random() < 0.5:
                points = np.round(points / 10) * 10    # ties in distance and points on the heading
            if rng.random() < 0.2:
                points = points / 100 + points[:1]     # an outline already dense (every edge below 10 mm)
            contour = rng.choice(["list", "fortran", "float32", "none", "array"])
            contour = {"list": points.tolist(), "fortran": np.asfortranarray(points), "float32": points.astype(np.float32),
                       "none": [], "array": points}[contour]
            obstacles.append(Obstacle(x_mm=float(rng.normal() * 200), y_mm=float(rng.normal() * 200),
                                      radius_mm=float(rng.uniform(1, 100)), contour_mm=contour))
        perception = Perception(robot_xy_mm=(float(np.round(rng.normal() * 100)), float(np.round(rng.normal() * 100))),
                                robot_theta_rad=float(rng.choice([0.0, math.pi / 2, math.pi, rng.uniform(-3, 3)])),
                                goal_xy_mm=(0.0, 0.0), goal_radius_mm=0.0, obstacles=obstacles,
                                field_size_mm=(1000.0, 800.0) if rng.random() < 0.5 else None)
        range_mm = float(rng.choice([350.0, 100.0, 1000.0]))
        half_angle = float(rng.choice([math.pi / 2, math.pi, 0.3]))
        seen = perception.closest_sensed_point(range_mm, half_angle)
        expected = _numpy_closest(perception, range_mm, half_angle)
        got = None if seen is None else (seen.x_mm, seen.y_mm, seen.centre_distance_mm, seen.bearing_rad,
                                         seen.obstacle_index)
        if got is None or expected is None:
            assert got == expected
            continue
        # The bearing within a unit in the last place: numpy's arctan2 is vectorised (on
        # AVX-512 it rounds ~7 % of results a unit away from the C library's atan2).
        assert got[:3] + got[4:] == expected[:3] + expected[4:]
        assert abs(got[3] - expected[3]) <= np.spacing(abs(expected[3])), (got, expected)


def test_an_outline_with_a_point_not_finite_is_refused_by_both():
    obstacle = Obstacle(x_mm=0.0, y_mm=0.0, radius_mm=5.0, contour_mm=[[0.0, 0.0], [50.0, 0.0], [math.inf, 10.0]])
    perception = Perception(robot_xy_mm=(0.0, -20.0), robot_theta_rad=0.0, goal_xy_mm=(0.0, 0.0),
                            goal_radius_mm=0.0, obstacles=[obstacle])
    with pytest.raises(ValueError), np.errstate(invalid="ignore"):
        perception.sense_points(350.0, math.pi)
    with pytest.raises(ValueError, match=r"obstacles\[0\].contour_mm"):
        perception.closest_sensed_point(350.0, math.pi)


def test_the_nearest_path_point_and_the_carrot_index_are_numpys():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        path = np.ascontiguousarray(rng.normal(size=(rng.integers(1, 60), 2)) * 300)
        if rng.random() < 0.3:
            path = np.round(path / 20) * 20   # repeated points: ties
        x, y = float(rng.normal() * 300), float(rng.normal() * 300)
        buffer = ffi.from_buffer("double[]", path)
        distance = ffi.new("double *")
        index = lib.path_nearest(buffer, len(path), x, y, distance)
        distances = np.hypot(*(path - np.asarray((x, y))).T)
        assert index == int(np.argmin(distances)) and distance[0] == float(np.min(distances))

        start = int(rng.integers(len(path)))
        lookahead = float(rng.choice([0.0, 260.0, 1e9, rng.uniform(0, 2000)]))
        steps = np.hypot(*np.diff(path[start:], axis=0).T) if len(path) - start > 1 else np.zeros(0)
        along = np.concatenate([[0.0], np.cumsum(steps)])
        length = ffi.new("double *")
        ahead = lib.path_ahead(buffer, len(path), start, lookahead, length)
        assert ahead == start + int(np.searchsorted(along, lookahead)) and length[0] == float(along[-1])
