"""One bad number never ends a service: each value that once killed one, sent to the real
service process over a real router, is dropped with a counted reason, and the service
keeps doing its job with the next good message. The ranges themselves (messages.py)
are checked at their edges, and the drop log keeps a flood to one line per reason class.
"""
from __future__ import annotations

import functools
import logging
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgspec
import pytest

from fieldnav.apps.launcher import endpoint_host_port, wait_for_port
from fieldnav.core import messages as m
from fieldnav.core.bus import Bus, BusOptions, DropLog, Latest, reason_class
from fieldnav.core.messages import (CameraFrame, FieldPoses, Goal, Obstacle, RobotPose, RobotTruth, WheelCommand,
                                    decoder, encode)
from fieldnav.services.radio.packet import CTRL_CM_PER_S, CTRL_MODES, SPEED_LIMIT_MM_S, encode_frame
from helpers import wait_until

_wait = functools.partial(wait_until, period_s=0.05)   # each try may publish once (step=)

REPO = Path(__file__).resolve().parents[1]
FIELDNAV = [sys.executable, "-m", "fieldnav"]


# --- the ranges, at their edges (unit) ---

def _decodes(message) -> bool:
    try:
        decoder(type(message)).decode(encode(message))
        return True
    except msgspec.ValidationError:
        return False


def _cmd(**kw) -> WheelCommand:
    return WheelCommand(**{"seq": 1, "stamp_ns": 1, "robot_id": 1, "vl_mm_s": 0.0, "vr_mm_s": 0.0, **kw})


@pytest.mark.parametrize("value, ok", [(0.0, True), (1270.0, True), (-1270.0, True), (1270.5, False),
                                       (math.nan, False), (math.inf, False), (1e300, False)])
def test_wheel_command_speeds_are_bounded_by_the_link(value, ok):
    assert _decodes(_cmd(vl_mm_s=value)) is ok
    assert _decodes(_cmd(vr_mm_s=value)) is ok


def test_the_message_bound_is_the_radio_s_largest_speed():
    assert SPEED_LIMIT_MM_S == m.WHEEL_SPEED_LIMIT_MM_S


@pytest.mark.parametrize("robot_id, ok", [(0, False), (1, True), (255, True), (256, False), (-1, False)])
def test_robot_ids_are_1_to_255(robot_id, ok):
    assert _decodes(_cmd(robot_id=robot_id)) is ok


def _poses(x=0.0, radius=100.0, goal_radius=30.0) -> FieldPoses:
    return FieldPoses(seq=1, stamp_ns=1, robots=[RobotPose(id=1, x_mm=x, y_mm=0.0, theta_rad=0.0)],
                      goal=Goal(x_mm=500.0, y_mm=0.0, radius_mm=goal_radius),
                      obstacles=[Obstacle(x_mm=0.0, y_mm=300.0, radius_mm=radius)])


@pytest.mark.parametrize("poses, ok", [
    (_poses(), True), (_poses(x=10_000.0), True), (_poses(x=10_001.0), False), (_poses(x=1e300), False),
    (_poses(x=math.nan), False), (_poses(radius=0.0), False), (_poses(radius=5000.0), True),
    (_poses(radius=5001.0), False), (_poses(goal_radius=-1.0), False)])
def test_positions_within_10_m_and_radii_within_5_m(poses, ok):
    assert _decodes(poses) is ok


def test_a_contour_point_is_two_finite_coordinates():
    bad = _poses()
    bad.obstacles[0].contour_mm = [[1.0, math.nan]]
    assert not _decodes(bad)
    bad.obstacles[0].contour_mm = [[1.0, 2.0, 3.0]]
    assert not _decodes(bad)


def test_a_frame_s_pixels_must_match_its_size():
    frame = CameraFrame(seq=1, stamp_ns=1, cam="c", width=2, height=2, data=bytes(12))
    assert _decodes(frame)
    frame.data = bytes(11)
    assert not _decodes(frame)


def test_params_values_must_be_finite():
    raw = msgspec.msgpack.encode({"seq": 1, "stamp_ns": 1, "values": {"max_speed_mm_s": math.nan}})
    with pytest.raises(msgspec.ValidationError, match="max_speed_mm_s"):
        decoder(m.ParamsChange).decode(raw)
    assert _decodes(m.ParamsChange(seq=1, stamp_ns=1, values={"max_speed_mm_s": 100.0, "navigator": "layered"}))


def test_the_encoder_refuses_what_it_once_saturated_to_full_speed():
    for vl, vr in ((1e300, 1e300), (math.nan, 0.0), (0.0, -math.inf), (2000.0, 2000.0)):
        with pytest.raises(ValueError):
            encode_frame([(1, vl, vr, "drive")], seq=1)


def test_a_flood_of_drops_is_one_log_line_per_reason_class(caplog):
    drops = DropLog("test")
    with caplog.at_level(logging.WARNING, logger="fieldnav.core.bus"):
        for age_ms in range(500, 1500):
            drops.drop("robot/1/cmd", f"stale: {age_ms} ms old (limit 250 ms)")
        drops.drop("robot/1/cmd", "robot_id 2 does not match the key")
    assert len(caplog.records) == 2
    assert drops.counts[("robot/1/cmd", reason_class("stale: 1 ms old (limit 250 ms)"))] == 1000
    assert drops.total() == 1001


# --- the services, as real processes (integration) ---

class Service:
    """A fieldnav service process whose log goes to a file the test reads."""

    def __init__(self, tmp_path: Path, name: str, argv: list[str]) -> None:
        self.log_path = tmp_path / f"{name}.log"
        self._log = self.log_path.open("wb")
        self.popen = subprocess.Popen(FIELDNAV + argv, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self) -> int:
        if self.alive():
            self.popen.send_signal(signal.SIGTERM)
        try:
            code = self.popen.wait(timeout=15)
        except subprocess.TimeoutExpired:   # it hangs: its log gets every thread's stack first
            self.popen.send_signal(signal.SIGUSR1)
            time.sleep(1.0)
            self.popen.kill()
            code = self.popen.wait()
        self._log.close()
        return code




@pytest.fixture
def router(tmp_path, loopback_endpoint):
    service = Service(tmp_path, "router", ["router", "--listen", loopback_endpoint])
    assert wait_for_port(*endpoint_host_port(loopback_endpoint), timeout_s=10)
    yield loopback_endpoint
    service.stop()


def _raw(bus: Bus, key: str, message) -> None:
    """Bytes as any Zenoh client could send them: encoding does not check ranges."""
    bus.session.put(key, encode(message))


def test_radio_drops_nan_and_huge_commands_and_keeps_sending_good_ones(tmp_path, router):
    master, slave = os.openpty()
    radio = Service(tmp_path, "radio", ["radio", "--connect", router, "--port", os.ttyname(slave),
                                        "--robots", "1", "--link", "radio0"])
    heard = bytearray()
    try:
        with Bus("attacker", BusOptions(connect=[router], mode="client")) as bus:
            txs: Latest[m.RadioTx] = Latest()
            bus.subscribe(bus.keys.radio_tx("radio0"), txs.put)
            assert _wait(lambda: "link radio0" in radio.log())
            time.sleep(0.5)
            for bad in (dict(vl_mm_s=math.nan, vr_mm_s=0.0), dict(vl_mm_s=1e300, vr_mm_s=1e300),
                        dict(vl_mm_s=-math.inf, vr_mm_s=5.0)):
                _raw(bus, "robot/1/cmd", _cmd(stamp_ns=time.time_ns(), **bad))
            assert _wait(lambda: radio.log().count("dropped input on robot/1/cmd") >= 2)
            assert radio.alive()
            good = lambda: _raw(bus, "robot/1/cmd", _cmd(stamp_ns=time.time_ns(), vl_mm_s=50.0, vr_mm_s=-60.0))
            assert _wait(lambda: txs.snapshot(), step=good)
            os.set_blocking(master, False)
            time.sleep(0.2)
            try:
                heard += os.read(master, 4096)
            except BlockingIOError:
                pass
    finally:
        code = radio.stop()
        os.close(master)
        os.close(slave)
    assert code == 0, radio.log()[-2000:]
    # Every frame on the air carries the good command, none a full-speed one.
    assert encode_frame([(1, 50.0, -60.0, "drive")], seq=1)[-6:-2] in bytes(heard)   # its ADDR CTRL VL VR
    full_speed = bytes((1, CTRL_MODES["drive"] | CTRL_CM_PER_S, 127, 127))
    assert full_speed not in bytes(heard)
    assert "undecodable WheelCommand" in radio.log()


def test_planner_survives_a_pose_at_1e300_and_plans_the_next_one(tmp_path, router):
    planner = Service(tmp_path, "planner", ["planner", "--connect", router, "--robots", "1"])
    try:
        with Bus("attacker", BusOptions(connect=[router], mode="client")) as bus:
            commands: Latest[WheelCommand] = Latest()
            bus.subscribe(bus.keys.cmd(1), commands.put)
            assert _wait(lambda: "driving robots" in planner.log())
            time.sleep(0.5)
            for x in (1e300, math.nan, -math.inf):
                poses = _poses(x=x)
                poses.stamp_ns = time.time_ns()
                _raw(bus, "field/poses", poses)
            assert _wait(lambda: "dropped input on field/poses" in planner.log())
            assert planner.alive()

            def good():
                poses = _poses()
                poses.stamp_ns = time.time_ns()
                _raw(bus, "field/poses", poses)
            assert _wait(lambda: any(c.ctrl == "drive" for c in commands.snapshot().values()), step=good)
    finally:
        code = planner.stop()
    assert code == 0, planner.log()[-2000:]
    assert "undecodable FieldPoses" in planner.log()


def test_field_emu_survives_a_nan_truth_and_ignores_one_from_the_future(tmp_path, router):
    field = Service(tmp_path, "field-emu", ["field-emu", "--connect", router,
                                            "--scene", str(REPO / "scenes" / "demo.toml"), "--fps", "20"])
    try:
        with Bus("attacker", BusOptions(connect=[router], mode="client")) as bus:
            frames: Latest[CameraFrame] = Latest()
            bus.subscribe(bus.keys.frame("cam0"), frames.put)
            assert _wait(lambda: frames.snapshot(), timeout_s=20)
            truth = lambda **kw: RobotTruth(**{"seq": 1, "stamp_ns": time.time_ns(), "robot_id": 1, "x_mm": 0.0,
                                               "y_mm": 0.0, "theta_rad": 0.0, "vl_mm_s": 0.0, "vr_mm_s": 0.0, **kw})
            _raw(bus, "robot/1/truth", truth(x_mm=math.nan))
            _raw(bus, "robot/2/truth", truth(robot_id=2, y_mm=math.inf))
            _raw(bus, "robot/3/truth", truth(robot_id=3, stamp_ns=time.time_ns() + 3600 * 10**9))   # an hour ahead
            assert _wait(lambda: "from the future" in field.log() and "undecodable RobotTruth" in field.log())
            frames.take_fresh()
            assert _wait(lambda: frames.take_fresh(), timeout_s=5), "field-emu stopped rendering"
            assert field.alive()
    finally:
        code = field.stop()
    assert code == 0, field.log()[-2000:]


def test_future_stamps_are_dropped_by_the_receiver_s_clock(router):
    clock_ns = lambda: 1_000 * 10**9
    got: list[WheelCommand] = []
    with Bus("rx", BusOptions(connect=[router], mode="client")) as rx, \
            Bus("tx", BusOptions(connect=[router], mode="client")) as tx:
        rx.subscribe("robot/1/cmd", lambda k, c: got.append(c), clock_ns=clock_ns)
        time.sleep(0.3)
        _raw(tx, "robot/1/cmd", _cmd(seq=1, stamp_ns=clock_ns() + 2 * 10**9))      # 2 s ahead: dropped
        _raw(tx, "robot/1/cmd", _cmd(seq=2, stamp_ns=clock_ns() + 5 * 10**8))      # 0.5 s ahead: skew allowed
        assert _wait(lambda: got and rx.drops.total() == 1, timeout_s=5)
    assert [c.seq for c in got] == [2]
    assert any("from the future" in reason for _, reason in rx.drops.counts)
