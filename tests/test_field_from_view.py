"""The calibrated view bounds the live planner: with no field size given, the field is the
largest one centred on the origin inside the camera's sight (services/planner/field_walls.py),
which vision sends with its poses and fusion joins over its cameras."""
from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from fieldnav.core.bus import Bus, BusOptions, Latest
from fieldnav.core.messages import ControllerTrace, FieldPoses, Goal, GoalRequest, RobotPose
from fieldnav.core.scene import load_scene
from fieldnav.services.fusion.merge import PoseFusion
from fieldnav.services.planner.field_walls import VIEW_CELL_MM, FieldFromView, field_in_view
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.view import view_outline_mm, views_union_mm
from helpers import planner_on_a_router

REPO = Path(__file__).resolve().parents[1]


def _box(x0: float, x1: float, y0: float, y1: float) -> list[list[float]]:
    return [[x0, y1], [x1, y1], [x1, y0], [x0, y0]]


def _inside(outline, x: float, y: float) -> bool:
    polygon = np.asarray(outline, np.float32).reshape(-1, 1, 2)
    return cv2.pointPolygonTest(polygon, (float(x), float(y)), True) >= 0.0


def test_the_emulated_cameras_view_gives_the_scenes_field_to_within_two_cells():
    """The emulated camera's image is the scene's field (pixels x mm per pixel, centred)."""
    for name in ("exp12-u-trap", "demo"):
        scene = load_scene(REPO / "scenes" / f"{name}.toml")
        camera = scene.camera
        outline = view_outline_mm(load_vision_config().geometry, camera.width_px, camera.height_px, camera.mm_per_px)
        width, height = field_in_view(outline)
        true_width, true_height = scene.field_size_mm
        assert true_width - 4 * VIEW_CELL_MM <= width <= true_width, name
        assert true_height - 4 * VIEW_CELL_MM <= height <= true_height, name


def test_the_field_lies_inside_any_view_and_is_none_when_the_view_misses_the_centre():
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(200):   # camera views seen at a slant: quadrilaterals round the origin
        quad = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * rng.uniform(200, 1500, (4, 2)) \
            + rng.uniform(-150, 150, (4, 2))
        field = field_in_view(quad.tolist())
        if field is None:
            assert not _inside(quad, 0.0, 0.0) or min(np.abs(quad).min(axis=0)) < 4 * VIEW_CELL_MM
            continue
        found += 1
        half_w, half_h = field[0] / 2, field[1] / 2
        for x, y in ((-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)):
            assert _inside(quad, x, y), (quad.tolist(), field)
    assert found > 150
    assert field_in_view(_box(100, 900, -300, 300)) is None          # the field's centre is not in sight
    assert field_in_view([[0, 0], [10, 10]]) is None                 # not an outline
    assert field_in_view([[0, 0], [float("nan"), 1], [1, 1]]) is None
    assert field_in_view([]) is None


def test_the_largest_field_is_taken_from_a_view_wider_on_one_side():
    # Wider to the right than to the left: the field is symmetric, so the left edge limits it.
    width, height = field_in_view(_box(-600, 1400, -500, 500))
    assert 1200 - 4 * VIEW_CELL_MM <= width <= 1200 and 1000 - 4 * VIEW_CELL_MM <= height <= 1000


def test_two_cameras_views_joined_give_the_field_neither_sees_alone():
    left, right = _box(-960, 180, -720, 720), _box(-180, 960, -720, 720)   # scenes/two-cameras.toml
    joined = views_union_mm([left, right])
    width, height = field_in_view(joined)
    assert 1920 - 4 * VIEW_CELL_MM <= width <= 1920 + VIEW_CELL_MM and 1440 - 4 * VIEW_CELL_MM <= height <= 1440
    assert field_in_view(left)[0] <= 360
    fusion = PoseFusion([1])
    robot = RobotPose(id=1, x_mm=0.0, y_mm=0.0, theta_rad=0.0)
    fusion.update(FieldPoses(seq=1, stamp_ns=10**12, cam="cam0", robots=[robot], mm_per_px=3.0, view_mm=left), 1)
    fused = fusion.update(FieldPoses(seq=1, stamp_ns=10**12, cam="cam1", robots=[robot], mm_per_px=3.0,
                                     view_mm=right), 2)
    assert fused.view_mm == joined


def test_the_field_is_found_again_only_when_the_view_changes():
    view_field = FieldFromView()
    assert view_field.field_size_mm is None and not view_field.update([])
    assert view_field.update(_box(-500, 500, -400, 400))
    first = view_field.field_size_mm
    assert not view_field.update(_box(-500, 500, -400, 400)) and not view_field.update([])
    assert view_field.field_size_mm == first
    assert view_field.update(_box(-800, 800, -400, 400)) and view_field.field_size_mm[0] > first[0]
    wider = view_field.field_size_mm
    # A scale measured from the patches moves the outline by a millimetre or two each frame:
    # the field is not looked for again until it has moved by a cell.
    assert not view_field.update(_box(-802, 802, -401, 401)) and view_field.field_size_mm == wider
    assert not view_field.update(_box(-804, 804, -403, 403))
    assert view_field.update(_box(-830, 830, -400, 400)) and view_field.field_size_mm[0] > wider[0]


def test_a_planner_given_no_field_takes_the_cameras_view_as_its_walls_and_refuses_goals_off_it(free_port):
    """A real planner process without --field-mm: the view's edge is a wall its trace
    reports, a goal request beyond it is refused, one inside is driven to."""
    view = _box(-600, 600, -400, 400)
    traces: Latest[ControllerTrace] = Latest()
    with planner_on_a_router(free_port, "--robots", "1", "--navigator", "hybrid") as planner:
        with Bus("test", BusOptions(connect=[planner.endpoint], mode="client")) as bus:
            bus.subscribe(bus.keys.trace(1), traces.put)
            poses = bus.publisher(bus.keys.poses())
            goals = bus.publisher(bus.keys.goal(1))

            def publish_until(predicate, timeout_s=10.0):
                deadline = time.monotonic() + timeout_s
                while time.monotonic() < deadline:
                    poses.put(FieldPoses(seq=poses.next_seq(), stamp_ns=time.time_ns(), mm_per_px=3.0,
                                         robots=[RobotPose(id=1, x_mm=480, y_mm=0, theta_rad=0)],
                                         goal=Goal(x_mm=-300, y_mm=0), view_mm=view))
                    time.sleep(0.05)
                    if predicate():
                        return True
                return False

            trace_of = lambda: traces.snapshot().get("robot/1/trace")
            # 120 mm from the view's right edge, heading at it: the edge is the nearest obstacle.
            assert publish_until(lambda: trace_of() is not None and trace_of().obs_point_mm is not None)
            wall_x, _ = trace_of().obs_point_mm
            assert 590 <= wall_x <= 600 and trace_of().obs_dist_mm < 130
            goals.put(GoalRequest(seq=goals.next_seq(), stamp_ns=time.time_ns(), robot_id=1, x_mm=700, y_mm=0))
            goals.put(GoalRequest(seq=goals.next_seq(), stamp_ns=time.time_ns(), robot_id=1, x_mm=100, y_mm=300))
            # The goal inside is taken: the robot now heads for (100, 300), not vision's goal.
            assert publish_until(lambda: trace_of() is not None and
                                 abs(trace_of().goal_dist_mm - np.hypot(480 - 100, 300)) < 5)
    log = planner.log
    assert planner.returncode == 0, log
    assert "field from the camera's view: 1185 x 785 mm" in log
    assert "goal refused: goal (700, 0) mm is off the field (1185 x 785 mm" in log
