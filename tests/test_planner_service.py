"""The planner as a process: poses in, commands out, parameters changed live."""
from __future__ import annotations

import subprocess
import sys
import time

from fieldnav.core.bus import Bus, BusOptions, Latest
from fieldnav.core.messages import ControllerTrace, FieldPoses, Goal, Obstacle, RobotPose, WheelCommand
from fieldnav.services.planner.main import parse_assignment
from helpers import planner_on_a_router


def test_assignments_parse_as_toml_values():
    assert parse_assignment("max_speed_mm_s=100") == ("max_speed_mm_s", 100)
    assert parse_assignment("goal_distance_rule=false") == ("goal_distance_rule", False)
    assert parse_assignment("obstacle_model=circles") == ("obstacle_model", "circles")
    assert parse_assignment('navigator="classical"') == ("navigator", "classical")


def test_planner_follows_poses_and_takes_parameter_changes_live(free_port):
    fieldnav = [sys.executable, "-m", "fieldnav"]
    traces: Latest[ControllerTrace] = Latest()
    commands: Latest[WheelCommand] = Latest()
    with planner_on_a_router(free_port, "--robots", "1", "--navigator", "layered") as planner:
        endpoint = planner.endpoint
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            bus.subscribe(bus.keys.trace(1), traces.put)
            bus.subscribe(bus.keys.cmd(1), commands.put)
            poses = bus.publisher(bus.keys.poses())
            obstacle = Obstacle(x_mm=250, y_mm=40, radius_mm=60,
                                contour_mm=[[250 + 60 * c, 40 + 60 * s] for c, s in
                                            ((1, 0), (0.7, 0.7), (0, 1), (-0.7, 0.7), (-1, 0), (-0.7, -0.7), (0, -1), (0.7, -0.7))])

            def publish_until(predicate, timeout_s=10.0):
                deadline = time.monotonic() + timeout_s
                while time.monotonic() < deadline:
                    poses.put(FieldPoses(seq=poses.next_seq(), stamp_ns=time.time_ns(),
                                         robots=[RobotPose(id=1, x_mm=0, y_mm=0, theta_rad=0)],
                                         goal=Goal(x_mm=800, y_mm=0), obstacles=[obstacle]))
                    time.sleep(0.05)
                    if predicate():
                        return True
                return False

            trace_of = lambda: traces.snapshot().get("robot/1/trace")
            assert publish_until(lambda: trace_of() is not None)
            assert "pies" in trace_of().variant
            command = commands.snapshot()["robot/1/cmd"]
            assert command.ctrl == "drive" and command.vl_mm_s > command.vr_mm_s   # obstacle ahead-left: turn right
            # Poses with a malformed contour: the planner says why, stops the robot, keeps running.
            commands.take_fresh()
            broken = Obstacle(x_mm=250, y_mm=40, radius_mm=60, contour_mm=[[1.0, 2.0, 3.0]])
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and commands.snapshot()["robot/1/cmd"].ctrl != "stop":
                poses.put(FieldPoses(seq=poses.next_seq(), stamp_ns=time.time_ns(),
                                     robots=[RobotPose(id=1, x_mm=0, y_mm=0, theta_rad=0)],
                                     goal=Goal(x_mm=800, y_mm=0), obstacles=[broken]))
                time.sleep(0.05)
            assert commands.snapshot()["robot/1/cmd"].ctrl == "stop"
            setter = subprocess.run(fieldnav + ["planner", "set", "--connect", endpoint, "obstacle_model=circles"],
                                    capture_output=True, text=True, timeout=20)
            assert setter.returncode == 0, setter.stderr
            assert publish_until(lambda: "circles" in trace_of().variant)
            bad = subprocess.run(fieldnav + ["planner", "set", "--connect", endpoint, "no_such_gain=3"],
                                 capture_output=True, text=True, timeout=20)
            assert bad.returncode == 1 and "unknown parameter no_such_gain" in bad.stderr, bad.stderr
            assert publish_until(lambda: False, timeout_s=1.0) is False   # keeps planning meanwhile
            assert "circles" in trace_of().variant
    log = planner.log
    assert planner.returncode == 0
    assert "parameters changed" in log
    assert "refused parameter change {'no_such_gain': 3}" in log
    # A contour point of three numbers is refused on arrival (messages.py ranges), named by its field.
    assert "undecodable FieldPoses" in log and "obstacles[0].contour_mm" in log
