"""The control plane: params queries answered, halt, resume, goals; real processes over Zenoh on loopback."""
from __future__ import annotations

import dataclasses
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fieldnav.apps.launcher import Launcher, endpoint_host_port, wait_for_port
from fieldnav.core import control
from fieldnav.core.bus import Bus, BusOptions, Latest
from fieldnav.core.messages import HaltRequest, RobotTruth, WheelCommand
from fieldnav.core.topology import load_topology
from fieldnav.services.planner.control import apply_change, ChangeRefused, PlannerSettings, robot_wheel_limit_mm_s
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.registry import get_navigator
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.live_config import apply_live_change, live_values
from helpers import wait_until as _wait

REPO = Path(__file__).resolve().parents[1]
FIELDNAV = [sys.executable, "-m", "fieldnav"]
STILL_MM_S = 5.0          # wheels "stopped": measured speed below this
HALT_BOUND_S = 1.0        # loose: the goal is 0.3 s (fieldnav console's Stop), measured and printed


# --- pure parts -------------------------------------------------------------------------------

def _settings() -> PlannerSettings:
    return PlannerSettings(load_params(), "layered", get_navigator("layered"))


def test_a_change_is_applied_whole_or_not_at_all():
    s = _settings()
    limit = robot_wheel_limit_mm_s(s.params)
    new = apply_change(s, {"max_speed_mm_s": 60, "navigator": "classical"}, limit)
    assert new.params.max_speed_mm_s == 60 and new.navigator_name == "classical"
    with pytest.raises(ChangeRefused, match="sensor_range_mm"):
        apply_change(s, {"max_speed_mm_s": 60, "sensor_range_mm": -1}, limit)
    assert s.params.max_speed_mm_s == 130 and s.navigator_name == "layered"   # untouched


@pytest.mark.parametrize("values, named", [
    ({"no_such_gain": 3}, "no_such_gain"),
    ({"max_speed_mm_s": "fast"}, "max_speed_mm_s: expected a number"),
    ({"max_speed_mm_s": 500}, "max_speed_mm_s: 500 is beyond the wheel limit"),
    ({"wheel_max_mm_s": 1000}, "wheel_max_mm_s: 1000 is beyond the robot's configured limit"),
    ({"wheel_base_mm": 90}, "wheel_base_mm"),
    ({"navigator": "builtins:print"}, "'builtins:print' is not a registered navigator"),
    ({"navigator": "/tmp/evil.py:navigate"}, "not a registered navigator"),
    ({"navigator": 3}, "navigator: 3"),
])
def test_bad_changes_are_refused_naming_the_parameter(values, named):
    s = _settings()
    with pytest.raises(ChangeRefused, match=named):
        apply_change(s, values, robot_wheel_limit_mm_s(s.params))


def test_halt_state_per_robot_and_all():
    h = control.HaltState([1, 2, 3])
    assert h.apply(HaltRequest(seq=1, stamp_ns=0, halt=True, robot_ids=[2, 9])) == {2}
    assert h.halted == {2}
    assert h.apply(HaltRequest(seq=2, stamp_ns=0, halt=True)) == {1, 3}
    h.apply(HaltRequest(seq=3, stamp_ns=0, halt=False, robot_ids=[1]))
    assert h.halted == {2, 3}
    h.apply(HaltRequest(seq=4, stamp_ns=0, halt=False))
    assert h.halted == set()


def test_vision_thresholds_change_by_class_and_field():
    c = load_vision_config()
    new = apply_live_change(c, {"goal.hue_min": 12, "area.min_goal_px": 60})
    assert new.goal.hue_min == 12 and new.area.min_goal_px == 60 and new.obstacle == c.obstacle
    assert live_values(new)["goal.hue_min"] == 12
    for bad, named in (({"goal.hue_min": 200}, "goal.hue_min: must be <= 179"),
                       ({"goal.hue": 1}, "goal.hue"), ({"marker.body_radius_mm": 1}, "marker.body_radius_mm")):
        with pytest.raises(ValueError, match=named):
            apply_live_change(c, bad)


# --- live ---------------------------------------------------------------------------------------



def _set(service: str, endpoint: str, *assignments: str) -> subprocess.CompletedProcess:
    return subprocess.run(FIELDNAV + [service, "set", "--connect", endpoint, *assignments],
                          capture_output=True, text=True, timeout=30)


@pytest.fixture(scope="module")
def demo(tmp_path_factory, free_port):
    topology = load_topology(REPO / "deploy" / "demo.toml")
    topology = dataclasses.replace(topology, router=f"tcp/127.0.0.1:{free_port()}")
    run_dir = tmp_path_factory.mktemp("control")
    with Launcher(topology, run_dir, echo=False) as launcher, \
            Bus("test", BusOptions(connect=[topology.router], mode="client")) as bus:
        truths: Latest[RobotTruth] = Latest()
        commands: Latest[WheelCommand] = Latest()
        bus.subscribe(bus.keys.truth(1), truths.put)
        bus.subscribe(bus.keys.cmd(1), commands.put)
        truth = lambda: truths.snapshot().get("robot/1/truth")
        deadline = time.monotonic() + 30.0       # every test starts with the robot driven by the planner
        while (truth() is None or not commands.snapshot()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert truth() is not None and commands.snapshot(), "no ground truth, or no planner commanding it"
        yield launcher, bus, topology.router, truth, commands
        assert launcher.check() == []


def _speed(t: RobotTruth) -> float:
    return (t.vl_mm_s + t.vr_mm_s) / 2


def _planner_log(launcher) -> str:
    child = next(c for c in launcher.children if c.process.service == "planner")
    return child.log_path.read_text()


def test_planner_set_changes_the_commands_and_refuses_bad_changes(demo):
    launcher, bus, endpoint, truth, commands = demo
    assert _wait(lambda: (t := truth()) and _speed(t) > 40, 30.0), "the robot never started driving"
    good = _set("planner", endpoint, "max_speed_mm_s=50")
    print(f"\nplanner set max_speed_mm_s=50 -> exit {good.returncode}\n{good.stdout}{good.stderr}")
    assert good.returncode == 0, good.stderr
    assert "max_speed_mm_s = 50.0" in good.stdout
    time.sleep(0.3)
    seen = []
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        for c in commands.take_fresh().values():
            seen.append((c.vl_mm_s + c.vr_mm_s) / 2)
        time.sleep(0.02)
    assert seen and max(seen) <= 50.5, seen     # the planner's commanded speed now stays under the new limit
    assert _wait(lambda: (t := truth()) and 0 < _speed(t) < 60, 3.0)
    for assignment, reason in (("no_such_gain=3", "unknown parameter no_such_gain"),
                               ("max_speed_mm_s=fast", "max_speed_mm_s: expected a number"),
                               ("max_speed_mm_s=500", "max_speed_mm_s: 500 is beyond"),
                               ("navigator=builtins:print", "'builtins:print' is not a registered navigator"),
                               (f"navigator={REPO}/tests/conftest.py:free_port", "not a registered navigator")):
        bad = _set("planner", endpoint, assignment)
        print(f"planner set {assignment} -> exit {bad.returncode}: {bad.stderr.strip()}")
        assert bad.returncode == 1 and reason in bad.stderr, bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr
    assert launcher.check() == []                  # the planner kept running ...
    answer = control.ask_params(bus, bus.keys.params(), {}, 5.0)
    assert answer.applied and answer.values["max_speed_mm_s"] == 50 and answer.values["navigator"] == "hybrid"
    assert control.ask_params(bus, bus.keys.params(), {"max_speed_mm_s": 130}, 5.0).applied


def test_halt_stops_at_once_and_holds_until_resumed(demo):
    launcher, bus, endpoint, truth, commands = demo
    assert _wait(lambda: (t := truth()) and _speed(t) > 40, 20.0), "the robot is not driving"
    control.send_halt(bus, bus.keys.halt(), True, [2])          # another robot: this one drives on
    time.sleep(0.5)
    assert _speed(truth()) > 30
    sent = time.monotonic()
    control.send_halt(bus, bus.keys.halt(), True, [1])
    still = _wait(lambda: (t := truth()) and abs(t.vl_mm_s) < STILL_MM_S and abs(t.vr_mm_s) < STILL_MM_S, 5.0)
    latency_s = time.monotonic() - sent
    print(f"\nhalt: wheels under {STILL_MM_S:g} mm/s {latency_s * 1e3:.0f} ms after the request")
    assert still and latency_s < HALT_BOUND_S, f"{latency_s:.3f} s"
    end = time.monotonic() + 2.0                               # frames keep coming; it stays stopped
    commands.take_fresh()
    while time.monotonic() < end:
        t = truth()
        assert abs(t.vl_mm_s) < STILL_MM_S and abs(t.vr_mm_s) < STILL_MM_S, t
        time.sleep(0.02)
    stops = commands.take_fresh()
    assert stops and all(c.ctrl == "stop" for c in stops.values())
    assert not truth().failsafe                                  # stopped by commands, not by silence
    control.send_halt(bus, bus.keys.halt(), False)
    assert _wait(lambda: (t := truth()) and _speed(t) > 30, 5.0), "the robot did not drive on after resume"
    latencies = [latency_s]
    for robot_ids in ([], [1]):        # a halt of every robot, then of this one again
        assert _wait(lambda: (t := truth()) and _speed(t) > 40, 10.0)
        sent = time.monotonic()
        control.send_halt(bus, bus.keys.halt(), True, robot_ids)
        assert _wait(lambda: (t := truth()) and abs(t.vl_mm_s) < STILL_MM_S and abs(t.vr_mm_s) < STILL_MM_S, 5.0)
        latencies.append(time.monotonic() - sent)
        control.send_halt(bus, bus.keys.halt(), False, robot_ids)
    print(f"halt latencies (request -> wheels < {STILL_MM_S:g} mm/s): "
          f"{', '.join(f'{x * 1e3:.0f}' for x in latencies)} ms")
    assert max(latencies) < HALT_BOUND_S


def test_a_goal_request_redirects_the_robot(demo):
    launcher, bus, endpoint, truth, commands = demo
    start = truth()
    target = (start.x_mm, start.y_mm + 450.0)        # to the robot's left, off its path to the vision goal
    control.send_goal(bus, bus.keys.goal(1), 1, 20_000.0, 0.0)          # refused, counted
    control.send_goal(bus, bus.keys.goal(1), 1, *target)
    distance = lambda t: math.hypot(t.x_mm - target[0], t.y_mm - target[1])
    assert _wait(lambda: distance(truth()) < distance(start) - 200, 15.0), \
        f"the robot did not head for {target}: {truth()}"
    # Refused on arrival by the ranges declared beside the message (±10 m), named by its field.
    assert _wait(lambda: "undecodable GoalRequest" in _planner_log(launcher)
                 and "$.x_mm" in _planner_log(launcher), 5.0)


def test_vision_set_changes_thresholds(demo):
    launcher, bus, endpoint, truth, commands = demo
    good = _set("vision", endpoint, "goal.sat_min=80")
    print(f"\nvision set goal.sat_min=80 -> exit {good.returncode}\n{good.stdout.splitlines()[0]}")
    assert good.returncode == 0 and "goal.sat_min = 80" in good.stdout, good.stderr
    bad = _set("vision", endpoint, "goal.hue_min=400")
    assert bad.returncode == 1 and "goal.hue_min: must be <= 179" in bad.stderr, bad.stderr
    answer = control.ask_params(bus, bus.keys.vision_params(), {}, 5.0)
    assert answer.applied and answer.values["goal.sat_min"] == 80 and answer.values["goal.hue_min"] == 9
    # The thresholds are the ones in use: a hue band with no orange in it loses the goal.
    poses = Latest()
    bus.subscribe(bus.keys.poses(), poses.put)
    goal_seen = lambda: (p := poses.take_fresh().get("field/poses")) and p.goal is not None
    assert _wait(goal_seen, 5.0)
    assert control.ask_params(bus, bus.keys.vision_params(), {"goal.hue_min": 100, "goal.hue_max": 101}, 5.0).applied
    assert _wait(lambda: (p := poses.take_fresh().get("field/poses")) and p.goal is None, 5.0)
    assert control.ask_params(bus, bus.keys.vision_params(), {"goal.hue_min": 9, "goal.hue_max": 26}, 5.0).applied
    assert _wait(goal_seen, 5.0)
    assert launcher.check() == []


def test_planner_set_without_a_planner_says_so(free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    none = _set("planner", f"tcp/127.0.0.1:{free_port()}", "max_speed_mm_s=50")
    assert none.returncode == 2 and "Traceback" not in none.stderr and len(none.stderr.splitlines()) == 1
    unconnected = subprocess.run(FIELDNAV + ["planner", "set", "max_speed_mm_s=50"],
                                 capture_output=True, text=True, timeout=30)
    assert unconnected.returncode == 2 and "no --connect" in unconnected.stderr
    router = subprocess.Popen(FIELDNAV + ["router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    try:
        assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=10)
        silent = _set("planner", endpoint, "max_speed_mm_s=50", "--timeout", "1")
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
    print(f"\nno planner -> exit {silent.returncode}: {silent.stderr.strip()}")
    assert silent.returncode == 1 and "no planner answered on params/planner" in silent.stderr


def test_the_radio_stops_a_halted_robot_and_refuses_its_drive_commands(tmp_path, free_port):
    """Defence in depth: with no planner at all, a halt still reaches the air at once."""
    import os
    import pty
    import tty

    from fieldnav.services.radio.packet import CTRL_MODES, FIRST_ENTRY_AT as entry_at

    ctrl_of = lambda tx: next(name for name, code in CTRL_MODES.items() if tx.data[entry_at + 1] & 0x03 == code)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    master, slave = pty.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    link = tmp_path / "radio0.pty"
    link.symlink_to(os.ttyname(slave))
    router = subprocess.Popen(FIELDNAV + ["router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    radio = subprocess.Popen(FIELDNAV + ["radio", "--connect", endpoint, "--port", str(link), "--robots", "1"],
                             stderr=subprocess.PIPE, text=True)
    frames: list[tuple[float, str]] = []
    try:
        assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=10)
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            bus.subscribe(bus.keys.radio_tx("radio0"), lambda k, tx: frames.append((time.monotonic(), ctrl_of(tx))))
            pub = bus.publisher(bus.keys.cmd(1))

            def drive_for(seconds):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    pub.put(WheelCommand(seq=pub.next_seq(), stamp_ns=time.time_ns(), robot_id=1,
                                         vl_mm_s=80, vr_mm_s=80))
                    try:
                        os.read(master, 65536)       # drain the pty, as a robot would
                    except BlockingIOError:
                        pass
                    time.sleep(0.05)

            drive_for(1.5)
            assert frames and frames[-1][1] == "drive"
            halted = time.monotonic()
            control.send_halt(bus, bus.keys.halt(), True, [1])
            drive_for(1.5)
            after = [ctrl for t, ctrl in frames if t > halted + 0.1]   # a frame may already have been under way
            first_stop = next((t for t, ctrl in frames if t > halted and ctrl == "stop"), None)
            print(f"\nradio: stop on the air {(first_stop - halted) * 1e3:.0f} ms after the halt")
            assert first_stop is not None and first_stop - halted < HALT_BOUND_S
            assert "drive" not in after, after
            resumed = time.monotonic()
            control.send_halt(bus, bus.keys.halt(), False)
            drive_for(1.0)
            assert "drive" in [ctrl for t, ctrl in frames if t > resumed]
            ending = time.monotonic()          # the operator's "Exit robot program": the firmware's pair
            control.send_halt(bus, bus.keys.halt(), True, [1], exit_program=True)
            drive_for(0.5)
            sent = [ctrl for t, ctrl in frames if t > ending]     # a stop may still have been under way
            assert any(sent[i:i + 2] == ["exit", "exit"] for i in range(len(sent))), sent
    finally:
        radio.send_signal(signal.SIGTERM)
        log = radio.communicate(timeout=10)[1]
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
        os.close(master)
        os.close(slave)
    assert radio.returncode == 0
    assert "robot 1 is halted: drive refused" in log
