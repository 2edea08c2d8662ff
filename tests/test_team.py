"""Many robots on one field: they cross, swap and meet head-on without touching (issue #12)."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from fieldnav.core.messages import FieldPoses, RobotPose
from fieldnav.core.scene import load_scene
from fieldnav.services.planner import team_avoidance
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.perception import Neighbour, Perception
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.sim.lockstep import run_scenario
from fieldnav.sim.presets import get_preset
from fieldnav.sim.variants import variant_setup

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def run(name: str, truth: bool):
    navigator, params = variant_setup("thesis")
    return run_scenario(load_scene(SCENES / f"{name}.toml"), navigator=navigator, params=params,
                        preset=get_preset("thesis-lab"), truth=truth)


def assert_all_through(result, robots: int):
    assert len(result.robots) == robots
    assert [r.outcome for r in result.robots] == ["reached"] * robots, result.as_dict()["robots"]
    assert result.outcome == "reached"
    assert result.min_clearance_mm > 5.0      # never touching: not even a graze


# --- the pure part ------------------------------------------------------------------

def head_on(vx_other: float = -100.0) -> Perception:
    return Perception(robot_xy_mm=(0.0, 0.0), robot_theta_rad=0.0, goal_xy_mm=(1000.0, 0.0), goal_radius_mm=0.0,
                      obstacles=[], neighbours=[Neighbour(500.0, 0.0, vx_other, 0.0, id=2)],
                      robot_velocity_mm_s=(100.0, 0.0), robot_id=1)


def test_alone_on_the_field_the_thesis_navigator_decides_exactly_as_without_team_avoidance():
    params = load_params()
    poses = FieldPoses(seq=1, stamp_ns=0, robots=[RobotPose(id=1, x_mm=-500, y_mm=20, theta_rad=0.3)])
    perception = Perception.from_poses(poses, 1)
    perception.goal_xy_mm, perception.goal_radius_mm = (600.0, -100.0), 0.0
    wrapped = get_navigator("thesis")(perception, params, new_state(), 0.0)
    raw = get_navigator("thesis").__wrapped__(perception, params, new_state(), 0.0)
    assert wrapped == raw
    assert "+team" not in wrapped.trace["variant"]


def test_head_on_the_robot_keeps_right_and_a_robot_going_away_is_ignored():
    params = load_params()
    decision = get_navigator("thesis")(head_on(), params, new_state(), 0.0)
    assert decision.trace["variant"].endswith("+team")
    assert decision.vl_mm_s > decision.vr_mm_s          # turning right (clockwise)
    away = get_navigator("thesis")(head_on(vx_other=+130.0), params, new_state(), 0.0)
    assert away.vl_mm_s == pytest.approx(away.vr_mm_s, abs=1.0)   # nothing to avoid: straight on


def test_time_to_collision_of_a_ray_and_a_disc():
    import numpy as np
    tc = team_avoidance.time_to_collision(np.array([[500.0, 0.0]]), np.array([[[100.0, 0.0]], [[0.0, 100.0]]]),
                                          np.array([200.0]))
    assert tc[0, 0] == pytest.approx(3.0) and math.isinf(tc[1, 0])
    inside = team_avoidance.time_to_collision(np.array([[100.0, 0.0]]),
                                              np.array([[[50.0, 0.0]], [[-50.0, 0.0]]]), np.array([200.0]))
    assert inside[0, 0] == 0.0 and math.isinf(inside[1, 0])   # closing in forbidden, backing out allowed


def test_in_a_jam_the_lowest_id_runs_out_of_patience_first():
    base = dict(robot_xy_mm=(0.0, 0.0), robot_theta_rad=0.0, goal_xy_mm=(1000.0, 0.0), goal_radius_mm=0.0,
                obstacles=[])
    others = [Neighbour(300.0, 0.0, id=3), Neighbour(0.0, 300.0, id=5)]
    first = Perception(**base, neighbours=others, robot_id=1)
    last = Perception(**base, neighbours=others, robot_id=7)
    assert team_avoidance.patience_s(first) < team_avoidance.patience_s(last)


def test_hrvo_both_robots_pick_the_same_side_and_keep_right_when_head_on():
    import numpy as np
    a, b = np.array([0.0, 0.0]), np.array([500.0, 40.0])
    v_a, v_b = np.array([100.0, 60.0]), np.array([-100.0, 0.0])
    # A's velocity relative to B leans left of the line to B: A passes B on the left, and B,
    # judging the same two robots from its side, passes A on the left too.
    side_a = team_avoidance.passing_sides((b - a)[None, :], (v_a - v_b)[None, :])
    side_b = team_avoidance.passing_sides((a - b)[None, :], (v_b - v_a)[None, :])
    assert side_a[0] == side_b[0] == 1.0
    # Exactly head-on, or both standing: the rule of the road, both keep right.
    head_on_side = team_avoidance.passing_sides(np.array([[500.0, 0.0]]), np.array([[200.0, 0.0]]))
    standing = team_avoidance.passing_sides(np.array([[500.0, 0.0]]), np.array([[0.0, 0.0]]))
    assert head_on_side[0] == standing[0] == -1.0


def deadlocked_pair(robot_id: int) -> Perception:
    """Two robots standing 20 mm apart (body to body), each wanting to drive through the other."""
    from fieldnav.core.body import ROBOT_RADIUS_MM
    centres = 2 * ROBOT_RADIUS_MM + 20.0
    me, other, goal = ((0.0, 0.0), (centres, 0.0), (800.0, 0.0)) if robot_id == 1 else \
        ((centres, 0.0), (0.0, 0.0), (-800.0 + centres, 0.0))
    return Perception(robot_xy_mm=me, robot_theta_rad=0.0 if robot_id == 1 else math.pi, goal_xy_mm=goal,
                      goal_radius_mm=0.0, obstacles=[], neighbours=[Neighbour(*other, id=3 - robot_id)],
                      robot_id=robot_id)


def wish(robot_id: int, speed_mm_s: float = 130.0):
    """v_pref of deadlocked_pair's robot: straight through the other."""
    import numpy as np
    return np.array([speed_mm_s if robot_id == 1 else -speed_mm_s, 0.0])


def test_in_a_deadlock_the_higher_id_backs_off_and_the_lower_id_does_not():
    memory = {1: {"deadlocked_s": {}, "yield_to": 0, "yield_until_s": -math.inf},
              2: {"deadlocked_s": {}, "yield_to": 0, "yield_until_s": -math.inf}}
    step_s = 0.1
    yielding = {1: [], 2: []}
    for k in range(int((team_avoidance.DEADLOCK_S + 0.5) / step_s)):
        for rid in (1, 2):
            yielding[rid].append(team_avoidance.giving_way_to(deadlocked_pair(rid), wish(rid), memory[rid], step_s,
                                                              k * step_s))
    assert all(n is None for n in yielding[1])
    first = next(k for k, n in enumerate(yielding[2]) if n is not None)
    assert first * step_s == pytest.approx(team_avoidance.DEADLOCK_S, abs=step_s + 1e-9)
    assert yielding[2][first].id == 1
    # Giving way, robot 2 (facing robot 1) turns round to back off along the line, away from
    # robot 1; without the rule it wants to drive on towards it.
    params = load_params()
    base = get_navigator("thesis").__wrapped__(deadlocked_pair(2).without_neighbours(), params, new_state(), 0.0)
    backing = team_avoidance.avoid(deadlocked_pair(2), params, base, yield_from=yielding[2][first])
    assert abs(backing.trace["theta_ref_rad"]) > math.radians(120.0) and backing.trace["v_mm_s"] == 0.0
    assert abs(base.trace["theta_ref_rad"]) < math.radians(10.0)


def test_robots_parked_side_by_side_are_no_deadlock():
    memory = {"deadlocked_s": {}, "yield_to": 0, "yield_until_s": -math.inf}
    for k in range(int(3.0 * team_avoidance.DEADLOCK_S / 0.1)):
        assert team_avoidance.giving_way_to(deadlocked_pair(2), wish(2, 0.0), memory, 0.1, k * 0.1) is None


def test_the_closing_speed_is_limited_by_the_gap_not_cut_at_one_brake_distance():
    from fieldnav.core.body import ROBOT_RADIUS_MM

    def limit(gap_mm: float, bearing_deg: float = 0.0, vx_other: float = 0.0) -> float:
        d = 2 * ROBOT_RADIUS_MM + gap_mm
        b = math.radians(bearing_deg)
        p = Perception(robot_xy_mm=(0.0, 0.0), robot_theta_rad=0.0, goal_xy_mm=(1000.0, 0.0), goal_radius_mm=0.0,
                       obstacles=[], neighbours=[Neighbour(d * math.cos(b), d * math.sin(b), vx_other, 0.0, id=2)])
        return team_avoidance.closing_speed_limit_mm_s(p)

    floor, reaction = team_avoidance.CONTACT_FLOOR_MM, team_avoidance.REACTION_S
    assert limit(floor + 30.0) == pytest.approx(30.0 / reaction)          # slower the nearer ...
    assert limit(floor + 15.0) == pytest.approx(15.0 / reaction)
    assert limit(floor) == 0.0 and limit(floor - 5.0) == 0.0               # ... none at the floor
    assert limit(floor + 15.0, bearing_deg=60.0) == pytest.approx(2.0 * 15.0 / reaction)  # oblique: half closes
    assert limit(floor + 15.0, vx_other=50.0) == pytest.approx(15.0 / reaction + 50.0)    # it drives away too
    assert math.isinf(limit(5.0, bearing_deg=120.0))                      # behind the heading: no limit


def test_truth_perception_carries_the_other_robots_velocities_and_ids():
    scene = load_scene(SCENES / "team2-swap.toml")
    p = Perception.from_scene(scene, (0.0, 0.0, 0.0, 50.0, 0.0, 1), 0.0,
                              other_robots=[(400.0, 0.0, math.pi, -80.0, 5.0, 2)])
    assert p.robot_velocity_mm_s == (50.0, 0.0) and p.robot_id == 1
    assert p.neighbours == [Neighbour(400.0, 0.0, -80.0, 5.0, id=2)]
    assert len(p.obstacles) == 1 and p.without_neighbours().obstacles == []


def test_vision_perception_carries_the_tracker_velocities():
    poses = FieldPoses(seq=1, stamp_ns=0, robots=[RobotPose(id=1, x_mm=0, y_mm=0, theta_rad=0, vx_mm_s=10.0),
                                                  RobotPose(id=2, x_mm=400, y_mm=0, theta_rad=0, vx_mm_s=-90.0)])
    p = Perception.from_poses(poses, 1)
    assert p.robot_velocity_mm_s == (10.0, 0.0)
    assert p.neighbours[0].vx_mm_s == -90.0 and p.neighbours[0].id == 2


# --- whole runs: every robot through, no touching -----------------------------------

@pytest.mark.parametrize("name, robots", [("team2-swap", 2), ("team4-cross", 4), ("team2-corridor", 2),
                                          ("team8-circle", 8)])
def test_the_team_gets_through_with_perfect_perception(name, robots):
    assert_all_through(run(name, truth=True), robots)


@pytest.mark.parametrize("name, robots", [("team2-swap", 2), ("team2-corridor", 2)])
def test_the_team_gets_through_seen_by_vision(name, robots):
    assert_all_through(run(name, truth=False), robots)


# Slower (seconds each): listed as integration in tests/conftest.py.
@pytest.mark.parametrize("name, robots", [("team4-cross", 4), ("team8-circle", 8), ("team11-circle", 11)])
def test_a_large_team_gets_through_seen_by_vision(name, robots):
    assert_all_through(run(name, truth=False), robots)


def test_eleven_robots_swap_across_the_circle_with_perfect_perception():
    assert_all_through(run("team11-circle", truth=True), 11)


# --- the live team's pieces ---------------------------------------------------------

def test_vision_gets_the_start_poses_from_the_scene_and_parses_them():
    from fieldnav.core.processes import command_line
    from fieldnav.core.topology import load_topology
    from fieldnav.services.vision.service import start_pose
    topology = load_topology(Path(__file__).resolve().parents[1] / "deploy" / "team.toml")
    vision = next(p for p in topology.processes if p.service == "vision")
    argv = command_line(topology, vision, Path("/tmp/run"))
    starts = [argv[i + 1] for i, a in enumerate(argv) if a == "--start"]
    assert len(starts) == 11
    first = load_scene(SCENES / "team.toml").robots[0]
    rid, x, y, theta = start_pose(starts[0])
    assert (rid, x, y) == (first.id, pytest.approx(first.x_mm), pytest.approx(first.y_mm))
    assert theta == pytest.approx(first.theta_rad, abs=1e-3)
    with pytest.raises(Exception, match="ID=X,Y,THETA_DEG"):
        start_pose("1=2,3")


def test_the_team_topology_keeps_every_robot_at_25_hz_or_more_on_9600_baud():
    from fieldnav.core.topology import load_topology
    from fieldnav.services.radio.packet import max_update_hz
    topology = load_topology(Path(__file__).resolve().parents[1] / "deploy" / "team.toml")
    assert len(topology.robots) == 11 and topology.rates.camera_fps == 60
    for link in topology.links.values():
        n = len(topology.robots_on(link.name))
        assert link.baud == 9600 and min(max_update_hz(n), topology.rates.radio_max_hz) >= 25.0
    emulators = [p for p in topology.processes if p.service == "robot-emu"]
    assert sorted(p.options["link"] for p in emulators) == sorted(topology.links)


def test_the_run_folder_shows_every_robot(tmp_path):
    import csv
    import numpy as np
    from fieldnav.core.messages import ControllerTrace
    from fieldnav.runfolder.recorder import RunRecorder
    frame = np.full((120, 160, 3), 200, np.uint8)
    recorder = RunRecorder(tmp_path, frame, 10.0, 10.0, movie=False, robot_id=2)
    for k in range(20):
        for rid, y in ((1, -300.0), (2, 0.0), (3, 300.0)):
            recorder.add_truth(k * 0.1, -500.0 + 40.0 * k, y, 0.0, 100.0, 100.0, 200.0, False, robot_id=rid)
            recorder.add_trace(k * 0.1, ControllerTrace(seq=k, stamp_ns=k, robot_id=rid, variant="thesis+team"))
    files = recorder.finish({"robots": [{"id": 1}, {"id": 2}, {"id": 3}]})
    rows = list(csv.DictReader(open(files["trace"])))
    assert sorted({r["robot_id"] for r in rows}) == ["1", "2", "3"]
    assert {"wheels", "wheels_robot1", "wheels_robot3", "angles_robot3"} <= set(files)
    history = __import__("cv2").imread(str(files["motion_history"]))
    # The trails of robots 1 and 3 (30 mm = 3 px above and below the frame's centre row) are drawn.
    assert (np.abs(history[30, 20:140].astype(int) - 200).sum(axis=1) > 60).any()
    assert (np.abs(history[90, 20:140].astype(int) - 200).sum(axis=1) > 60).any()


def test_the_live_team_demo_brings_every_robot_home_without_touching(tmp_path):
    import json
    import subprocess
    import sys
    topology = Path(__file__).resolve().parents[1] / "deploy" / "team.toml"
    done = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--topology", str(topology),
                           "--out", str(tmp_path / "run"), "--time-limit", "90"],
                          capture_output=True, text=True, timeout=300)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert done.returncode == 0, done.stderr[-2000:]
    assert summary["reached"] and summary["collisions"] == 0
    assert [r["id"] for r in summary["robots"]] == list(range(1, 12))
    assert all(r["reached"] and r["collisions"] == 0 for r in summary["robots"])
    assert (tmp_path / "run" / "wheels_robot11.png").exists()


def test_the_report_has_a_row_for_every_team_scene_and_the_chase():
    from fieldnav.apps.report import TEAM_SCENES, team_section
    rows = [line for line in team_section("thesis-lab", truth=True) if line.startswith("| `")]
    assert [row.split("`")[1] for row in rows] == list(TEAM_SCENES)
    assert all("**reached**" in row for row in rows)
    assert "ball at (" in rows[-1]
