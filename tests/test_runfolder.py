"""The run folder: movie, motion history, trace log, plots, summary (fieldnav.runfolder)."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from fieldnav.core.messages import ControllerTrace
from fieldnav.runfolder import TRACE_COLUMNS, RunRecorder
from fieldnav.runfolder import annotate, plots
from fieldnav.runfolder.field_to_image import FieldToImage
from fieldnav.runfolder.motion_history import (COLLISION_BGR, PathSample, collision_onsets,
                                               render_motion_history, sampling_indices)

W, H = 640, 480
MM_PER_PX = 3.0
FPS = 10.0
FLOOR_GREY = 200
MAPPING = FieldToImage(W, H, MM_PER_PX)


def robot_frame(x_mm: float, y_mm: float) -> np.ndarray:
    """A grey floor with a dark disc where the robot is."""
    image = np.full((H, W, 3), FLOOR_GREY, np.uint8)
    u, v = MAPPING.pixel(x_mm, y_mm)
    cv2.circle(image, (int(round(u)), int(round(v))), 14, (60, 60, 60), -1, cv2.LINE_AA)
    return image


def make_trace(k: int, obstacle_seen: bool) -> ControllerTrace:
    return ControllerTrace(
        seq=k, stamp_ns=k * 100_000_000, robot_id=0, variant="modified",
        goal_fr=1e6 - 3e4 * k, goal_ftheta=2e4 * math.sin(k / 3),
        obs_fr=-50.0 * math.cos(k / 2) if obstacle_seen else 0.0,
        obs_ftheta=80.0 * math.sin(k / 2) if obstacle_seen else 0.0,
        goal_dist_mm=1000.0 - 20 * k, obs_dist_mm=250.0 - k if obstacle_seen else math.inf,
        theta_dtg_rad=0.3 * math.sin(k / 5), theta_oa_rad=-0.8 if obstacle_seen else 0.0,
        weight_oa=0.6 if obstacle_seen else 0.0, weight_gtr=0.4 if obstacle_seen else 1.0,
        theta_ref_rad=0.1, v_mm_s=100.0, vl_mm_s=90.0, vr_mm_s=110.0,
        obs_point_mm=[100.0, 20.0 + k] if obstacle_seen else None)


def record_run(folder: Path, n_frames: int = 30) -> tuple[dict, list[tuple[float, float]]]:
    path = []
    rec = RunRecorder(folder, robot_frame(-600, -100), MM_PER_PX, FPS, goal_mm=(600.0, 100.0),
                      goal_radius_mm=30.0)
    for k in range(n_frames):
        t = k / FPS
        x, y = -600 + 40 * k, -100 + 5 * k
        path.append((x, y))
        trace = make_trace(k, obstacle_seen=10 <= k < 20)
        rec.add_frame(robot_frame(x, y), t, (x, y, 0.1), trace)
        rec.add_trace(t, trace)
        for j in range(10):  # ground truth at 100 Hz, ten per camera frame
            collided = 14 <= k < 16
            rec.add_truth(t + j / 100, x + 4 * j, y + 0.5 * j, 0.1, 95.0, 105.0,
                          -1.0 if collided else 200.0 - k, collided)
    written = rec.finish({"scene": "synthetic", "min_clearance_mm": -1.0, "worst": math.inf,
                          "count": np.int64(3)})
    return written, path


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> tuple[Path, dict, list]:
    folder = tmp_path_factory.mktemp("run")
    written, path = record_run(folder)
    return folder, written, path


def data_pixels(plot_area: np.ndarray) -> int:
    """Pixels of a plot area that are neither its background nor a grid line."""
    pixels = plot_area.reshape(-1, 3).astype(int)
    backgrounds = np.array([plots.PLOT_AREA_BGR, plots.GRID_BGR, plots.ZERO_LINE_BGR])
    distance = np.abs(pixels[:, None, :] - backgrounds[None, :, :]).sum(axis=2).min(axis=1)
    return int((distance > 60).sum())


def test_every_file_is_written(run_folder):
    folder, written, _ = run_folder
    expected = {"motion_history": "motion_history.png", "movie": "movie.avi", "trace": "trace.csv",
                "forces_goal": "forces_goal.png", "forces_obstacle": "forces_obstacle.png",
                "angles": "angles.png", "wheels": "wheels.png", "summary": "summary.json"}
    assert {k: p.name for k, p in written.items()} == expected
    for p in written.values():
        assert p.parent == folder and p.stat().st_size > 0
    assert not list(folder.glob("*.tmp")) and not list(folder.glob(".*"))


def test_png_sizes(run_folder):
    _, written, _ = run_folder
    assert cv2.imread(str(written["motion_history"])).shape == (H, W, 3)
    for key in ("forces_goal", "forces_obstacle", "angles", "wheels"):
        image = cv2.imread(str(written[key]))
        assert image.shape == (plots.DEFAULT_SIZE_PX[1], plots.DEFAULT_SIZE_PX[0], 3), key


def test_plot_areas_hold_data_lines(run_folder):
    _, written, _ = run_folder
    for key in ("forces_goal", "forces_obstacle", "angles", "wheels"):
        image = cv2.imread(str(written[key]))
        for u0, v0, u1, v1 in plots.plot_rectangles(plots.DEFAULT_SIZE_PX, 2):
            inside = image[v0 + 1:v1, u0 + 1:u1]
            assert data_pixels(inside) > 200, key


def test_trace_csv_header_rows_and_values(run_folder):
    _, written, _ = run_folder
    with open(written["trace"], newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == TRACE_COLUMNS
    assert rows[0][0] == "t_s" and rows[0][-2:] == ["obs_point_x_mm", "obs_point_y_mm"]
    assert "obs_point_mm" not in rows[0]
    assert len(rows) == 1 + 30
    column = {name: i for i, name in enumerate(rows[0])}
    no_obstacle, obstacle = rows[1 + 3], rows[1 + 12]
    assert no_obstacle[column["obs_dist_mm"]] == "inf"
    assert no_obstacle[column["obs_point_x_mm"]] == "" and no_obstacle[column["obs_point_y_mm"]] == ""
    assert float(obstacle[column["obs_point_y_mm"]]) == 32.0
    assert float(obstacle[column["t_s"]]) == pytest.approx(1.2)
    assert obstacle[column["variant"]] == "modified"


def test_trace_rows_are_on_disk_before_finish(tmp_path):
    rec = RunRecorder(tmp_path, robot_frame(0, 0), MM_PER_PX, FPS)
    rec.add_trace(0.0, make_trace(0, False))
    rec.add_trace(0.1, make_trace(1, True))
    lines = (tmp_path / "trace.csv").read_text().splitlines()
    assert len(lines) == 3
    rec.finish({})


def test_movie_reads_back_with_every_frame(run_folder):
    _, written, _ = run_folder
    capture = cv2.VideoCapture(str(written["movie"]))
    assert capture.isOpened()
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    assert len(frames) == 30
    assert frames[0].shape == (H, W, 3)
    # Frames carry the overlay: the text panel darkens a top corner.
    corners = frames[5][10:60, 10:60], frames[5][10:60, W - 60:W - 10]
    assert min(corner.mean() for corner in corners) < FLOOR_GREY - 60


def test_summary_is_strict_json(run_folder):
    _, written, _ = run_folder
    text = written["summary"].read_text()

    def reject(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    summary = json.loads(text, parse_constant=reject)
    assert summary == {"scene": "synthetic", "min_clearance_mm": -1.0, "worst": None, "count": 3}


def test_motion_history_marks_path_goal_and_collisions(run_folder):
    _, written, path = run_folder
    image = cv2.imread(str(written["motion_history"])).astype(int)
    blank = robot_frame(-600, -100).astype(int)
    changed = np.abs(image - blank).sum(axis=2) > 30
    for x, y in path[2:-2]:
        u, v = (int(round(c)) for c in MAPPING.pixel(x, y))
        assert changed[v - 2:v + 3, u - 2:u + 3].any(), (x, y)
    # The collision began at frame 14: a red cross is drawn there.
    u, v = (int(round(c)) for c in MAPPING.pixel(*path[14]))
    patch = image[v - 8:v + 9, u - 8:u + 9]
    red = (np.abs(patch - np.array(COLLISION_BGR)).sum(axis=2) < 60).sum()
    assert red > 10
    # The goal ring sits around the goal.
    gu, gv = (int(round(c)) for c in MAPPING.pixel(600.0, 100.0))
    assert changed[gv - 14:gv + 15, gu - 14:gu + 15].sum() > 30


def test_sampling_marks_follow_the_camera_period():
    times = np.arange(0, 100) / 100.0  # 1 s of 100 Hz truth
    marks = sampling_indices(times, 0.1)
    assert list(marks) == list(range(0, 100, 10))
    assert list(collision_onsets(np.array([0, 1, 1, 0, 1, 0], bool))) == [1, 4]


def test_motion_history_without_samples_or_goal():
    image = render_motion_history(robot_frame(0, 0), MM_PER_PX, [], sample_period_s=0.1)
    assert image.shape == (H, W, 3)
    one = render_motion_history(robot_frame(0, 0), MM_PER_PX, [PathSample(0, 0, 0, 0)],
                                sample_period_s=0.1)
    assert one.shape == (H, W, 3)


def test_empty_run_writes_what_it_can(tmp_path):
    rec = RunRecorder(tmp_path / "empty", robot_frame(0, 0), MM_PER_PX, FPS)
    written = rec.finish({"frames": 0})
    assert "movie" not in written
    assert set(written) == {"trace", "motion_history", "forces_goal", "forces_obstacle", "angles",
                            "wheels", "summary"}
    assert (tmp_path / "empty" / "trace.csv").read_text().splitlines() == [",".join(TRACE_COLUMNS)]
    for p in written.values():
        assert p.exists()


def test_finish_is_idempotent_and_closes_the_recorder(tmp_path):
    rec = RunRecorder(tmp_path, robot_frame(0, 0), MM_PER_PX, FPS)
    rec.add_frame(robot_frame(0, 0), 0.0, None, None)
    first = rec.finish({"a": 1})
    assert rec.finish({"a": 2}) == first
    assert json.loads(first["summary"].read_text()) == {"a": 1}
    with pytest.raises(RuntimeError, match="already finished"):
        rec.add_frame(robot_frame(0, 0), 0.1, None, None)


def test_context_manager_finishes_an_interrupted_run(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with RunRecorder(tmp_path, robot_frame(0, 0), MM_PER_PX, FPS) as rec:
            for k in range(3):
                rec.add_frame(robot_frame(10 * k, 0), k / FPS, (10.0 * k, 0.0, 0.0), make_trace(k, False))
            raise KeyboardInterrupt
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["finished"] is False and "KeyboardInterrupt" in summary["interrupted_by"]
    assert cv2.VideoCapture(str(tmp_path / "movie.avi")).get(cv2.CAP_PROP_FRAME_COUNT) == 3


def test_bad_inputs_name_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="first_frame"):
        RunRecorder(tmp_path, np.zeros((H, W), np.uint8), MM_PER_PX, FPS)
    with pytest.raises(ValueError, match="mm_per_px"):
        RunRecorder(tmp_path, robot_frame(0, 0), 0.0, FPS)
    with pytest.raises(ValueError, match="fps"):
        RunRecorder(tmp_path, robot_frame(0, 0), MM_PER_PX, 0)
    rec = RunRecorder(tmp_path, robot_frame(0, 0), MM_PER_PX, FPS)
    rec.add_frame(robot_frame(0, 0), 0.0, None, None)
    with pytest.raises(ValueError, match="320x240"):
        rec.add_frame(np.zeros((240, 320, 3), np.uint8), 0.1, None, None)
    with pytest.raises(ValueError, match="obs_point_mm"):
        rec.add_trace(0.0, ControllerTrace(seq=0, stamp_ns=0, robot_id=0, obs_point_mm=[1.0]))
    rec.finish({})


def test_overlay_arrows_turn_counter_clockwise():
    """theta_ref = +90° from a heading along +x must point up the image (field y up)."""
    image = np.full((H, W, 3), FLOOR_GREY, np.uint8)
    trace = ControllerTrace(seq=0, stamp_ns=0, robot_id=0, theta_ref_rad=math.pi / 2,
                            theta_dtg_rad=-math.pi / 2, theta_oa_rad=math.pi)
    annotate.draw_controller_overlay(image, MAPPING, (0.0, 0.0, 0.0), trace, sensor_range_mm=150.0,
                                     sensor_half_angle_rad=math.pi / 2)
    u, v = (int(round(c)) for c in MAPPING.pixel(0.0, 0.0))

    def near(colour, du, dv):
        patch = image[v + dv - 2:v + dv + 3, u + du - 2:u + du + 3].astype(int)
        return (np.abs(patch - np.array(colour)).sum(axis=2) < 40).any()

    assert near(annotate.THETA_REF_BGR, 0, -annotate.THETA_REF_ARROW_PX + 20)
    assert near(annotate.THETA_DTG_BGR, 0, annotate.LAYER_ARROW_PX - 20)
    assert near(annotate.THETA_OA_BGR, -annotate.LAYER_ARROW_PX + 20, 0)
    assert near(annotate.HEADING_BGR, annotate.HEADING_ARROW_PX - 20, 0)
    assert not near(annotate.THETA_REF_BGR, 0, annotate.THETA_REF_ARROW_PX - 20)


def test_overlay_without_pose_or_trace_only_writes_text():
    image = np.full((H, W, 3), FLOOR_GREY, np.uint8)
    annotate.draw_controller_overlay(image, MAPPING, None, None, t_s=1.0, sensor_range_mm=350.0,
                                     sensor_half_angle_rad=math.pi / 2)
    assert (image[H // 2:, :] == FLOOR_GREY).all()
    assert image[:40, :100].mean() < FLOOR_GREY - 40


def test_plots_survive_nan_inf_constant_and_empty_series():
    t = np.linspace(0, 5, 51)
    wild = np.sin(t)
    wild[[3, 10, 11, 30]] = [np.nan, np.inf, -np.inf, np.nan]
    panels = [
        plots.Panel((plots.Series("wild", t, wild), plots.Series("all inf", t, np.full_like(t, np.inf)),
                     plots.Series("empty", np.array([]), np.array([]))), "value (units)"),
        plots.Panel((plots.Series("constant", t, np.full_like(t, 7.0)),), "value (units)"),
        plots.Panel((plots.Series("lonely", t, np.where(t == 2.5, 1.0, np.nan)),), "x (mm)",
                    y_range=(0.0, 2.0)),
    ]
    image = plots.render_figure(panels, title="edge cases", x_label="time (s)", size_px=(640, 480))
    assert image.shape == (480, 640, 3)
    for u0, v0, u1, v1 in plots.plot_rectangles((640, 480), 3):
        assert data_pixels(image[v0 + 1:v1, u0 + 1:u1]) > 5
    nothing = plots.render_figure([plots.Panel((plots.Series("none", [], []),), "y")],
                                  title="no data", x_label="t (s)")
    assert nothing.shape[:2] == (plots.DEFAULT_SIZE_PX[1], plots.DEFAULT_SIZE_PX[0])


def test_nice_ticks():
    assert plots.nice_step(10.0, 6) == 2.0
    assert plots.nice_step(1.1, 6) == 0.25
    assert plots.nice_step(2.3e6, 7) == 5e5
    assert list(plots.ticks(-0.05, 1.05, 0.25)) == [0.0, 0.25, 0.5, 0.75, 1.0]
    labels, exponent = plots._tick_labels(np.array([0.0, 1e6, 2e6]), 1e6)
    assert (labels, exponent) == (["0", "1", "2"], 6)
