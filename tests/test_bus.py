"""The bus drops bad input with a counted reason and delivers good messages."""
from __future__ import annotations

import threading
import time

from fieldnav.core.bus import Bus, Latest
from fieldnav.core.keys import Keys
from fieldnav.core.messages import WheelCommand, encode


def wait_until(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_keys_under_namespace():
    keys = Keys("teamA")
    assert keys.poses() == "teamA/field/poses"
    assert keys.cmd(3) == "teamA/robot/3/cmd"
    assert Keys().truth(1) == "robot/1/truth"
    assert Keys.robot_id_of("teamA/robot/7/cmd") == 7


def test_good_messages_arrive_and_bad_ones_are_counted(router_options, client_options):
    received: Latest[WheelCommand] = Latest()
    with Bus("router", router_options), Bus("rx", client_options) as rx, Bus("tx", client_options) as tx:
        key = rx.keys.cmd(1)
        rx.subscribe(key, received.put, max_age_s=1.0)
        time.sleep(0.3)  # let the subscription propagate through the router
        raw = tx.session.declare_publisher(key)
        now = time.time_ns()
        raw.put(b"\x93not a command")                                          # undecodable
        raw.put(encode(WheelCommand(seq=1, stamp_ns=now - 5_000_000_000, robot_id=1,
                                    vl_mm_s=10, vr_mm_s=10)))                  # stale by 5 s
        raw.put(encode(WheelCommand(seq=2, stamp_ns=now, robot_id=1, vl_mm_s=1, vr_mm_s=1,
                                    valid=False)))                             # flagged invalid
        raw.put(encode(WheelCommand(seq=3, stamp_ns=now, robot_id=1, vl_mm_s=50, vr_mm_s=60)))
        assert wait_until(lambda: received.snapshot())
        assert wait_until(lambda: rx.drops.total() == 3)
        command = received.snapshot()[key]
        assert (command.seq, command.vl_mm_s, command.vr_mm_s) == (3, 50, 60)
        reasons = sorted(reason.split(":")[0] for (_, reason) in rx.drops.counts)
        assert reasons == ["flagged invalid by its sender", "stale", "undecodable WheelCommand"]


def test_latest_keeps_only_the_newest_value():
    latest: Latest[int] = Latest()
    for i in range(5):
        latest.put("k", i)
    assert latest.take_fresh() == {"k": 4}
    assert latest.take_fresh() == {}
    assert not latest.updated.is_set()


def test_session_closes_without_hanging(client_options, router_options):
    done = threading.Event()

    def open_and_close():
        with Bus("router", router_options), Bus("c", client_options):
            pass
        done.set()

    t = threading.Thread(target=open_and_close, daemon=True)
    t.start()
    assert done.wait(10.0)


def test_numpy_values_encode_as_plain_msgpack():
    import msgspec
    import numpy as np

    from fieldnav.core.messages import Obstacle
    data = encode(Obstacle(x_mm=np.float64(1.5), y_mm=np.float32(2.0), radius_mm=3.0,
                           contour_mm=np.array([[0.0, 1.0], [2.0, 3.0]])))
    plain = msgspec.msgpack.decode(data)          # any msgpack client reads it by field name
    assert plain["x_mm"] == 1.5 and plain["contour_mm"] == [[0.0, 1.0], [2.0, 3.0]]


def test_every_topic_names_a_zenoh_priority_and_the_loop_s_keys_go_first():
    import zenoh

    from fieldnav.core.topics import BY_NAME, TOPICS
    priorities = {t.name: getattr(zenoh.Priority, t.priority.upper()) for t in TOPICS}
    assert priorities["poses"] == priorities["cmd"] == zenoh.Priority.REAL_TIME
    assert BY_NAME["poses"].express and BY_NAME["cmd"].express
    # Zenoh's priorities run from REAL_TIME (1) down to BACKGROUND (7): frames after the poses.
    assert int(priorities["frame"]) > int(priorities["truth"]) > int(priorities["poses"])


def test_frames_decode_in_place_as_views_and_publishers_know_their_audience(router_options, client_options):
    import numpy as np

    from fieldnav.core.messages import CameraFrame, CameraFrameView
    heard: Latest[CameraFrame] = Latest()
    pixels = np.arange(4 * 3 * 3, dtype=np.uint8)
    with Bus("router", router_options), Bus("rx", client_options) as rx, Bus("tx", client_options) as tx:
        key = rx.keys.frame("cam0")
        frames = tx.publisher(key)
        assert not frames.has_subscribers()
        with Bus("rx2", client_options) as passing:   # a subscriber that comes and goes: the answer follows
            passing.subscribe(key, heard.put)
            assert wait_until(frames.has_subscribers)
        assert wait_until(lambda: not frames.has_subscribers())
        rx.subscribe(key, heard.put, decode_as=CameraFrameView)
        assert wait_until(frames.has_subscribers)
        frames.put(CameraFrame(seq=1, stamp_ns=time.time_ns(), cam="cam0", width=4, height=3,
                               data=memoryview(pixels).cast("B")))
        assert wait_until(lambda: heard.snapshot())
        frame = heard.snapshot()[key]
        assert type(frame) is CameraFrameView and isinstance(frame.data, memoryview)
        assert frame.data.readonly and bytes(frame.data) == pixels.tobytes()
        try:
            rx.subscribe(rx.keys.cmd(1), heard.put, decode_as=CameraFrameView)
        except TypeError as exc:
            assert "robot/1/cmd carries WheelCommand" in str(exc)
        else:
            raise AssertionError("a view of another type was accepted")


def test_a_session_whose_close_stalls_is_left_behind_and_said(router_options, client_options, monkeypatch, caplog):
    """Zenoh's close has stalled behind a blocked transport: Bus.close waits CLOSE_TIMEOUT_S
    at most, says so, and marks the process to exit without waiting for it."""
    import threading

    from fieldnav.core import bus as bus_module
    monkeypatch.setattr(bus_module, "CLOSE_TIMEOUT_S", 0.2)
    monkeypatch.setattr(bus_module, "_SESSIONS_LEFT_OPEN", threading.Event())
    release = threading.Event()
    with Bus("router", router_options):
        stalling = Bus("stalling", client_options).__enter__()
        real_session = stalling._session

        class StallingClose:   # the real session, whose close first waits as a stalled one does
            def __getattr__(self, name):
                return getattr(real_session, name)

            def close(self):
                release.wait(10.0)
                real_session.close()

        stalling._session = StallingClose()
        started = time.monotonic()
        stalling.close()
        assert time.monotonic() - started < 2.0
        assert bus_module.sessions_left_open()
        assert "still closing after 0.2 s" in caplog.text
        release.set()
        monkeypatch.setattr(bus_module, "_SESSIONS_LEFT_OPEN", threading.Event())
        with Bus("quick", client_options) as quick:   # an ordinary close is waited for, and leaves nothing
            pass
        assert quick._session is None and not bus_module.sessions_left_open()
