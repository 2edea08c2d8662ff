"""The radio's scheduling under a fake clock: latest value only, budget, no stale commands."""
from __future__ import annotations

from fieldnav.core.messages import WheelCommand
from fieldnav.services.radio.packet import frame_bytes
from fieldnav.services.radio.scheduler import (CMD_STALE_S, EXIT_CONFIRM_S, GATHER_S, REPEAT_PERIOD_S, REPEAT_WINDOW_S,
                                               LinkScheduler, air_time_s)

NS = 1_000_000_000


def cmd(robot_id: int, seq: int, stamp_s: float, v: float = 50.0) -> WheelCommand:
    return WheelCommand(seq=seq, stamp_ns=int(stamp_s * NS), robot_id=robot_id, vl_mm_s=v, vr_mm_s=v)


def test_one_frame_carries_every_robot_with_news():
    s = LinkScheduler([1, 2, 3])
    for rid in (1, 2, 3):
        s.offer(cmd(rid, 1, 10.0), 10.0)
    frame = s.next_frame(10.0, 10 * NS)
    assert [c.robot_id for c in frame.commands] == [1, 2, 3]
    assert len(frame.data) == frame_bytes(3)


def test_newest_command_replaces_the_unsent_one_and_counts_a_drop():
    s = LinkScheduler([1])
    s.offer(cmd(1, 1, 10.0, v=10), 10.0)
    s.offer(cmd(1, 2, 10.1, v=20), 10.1)
    frame = s.next_frame(10.1, int(10.1 * NS))
    assert [c.seq for c in frame.commands] == [2]
    assert s.dropped == 1


def test_frames_are_spaced_by_air_time_at_9600_baud():
    s = LinkScheduler(list(range(1, 12)), baud=9600, max_hz=1000)
    assert s.min_interval_s == air_time_s(frame_bytes(11), 9600)
    for rid in range(1, 12):
        s.offer(cmd(rid, 1, 0.0), 0.0)
    first = s.next_frame(0.0, 0)
    s.sent(first, 0.0)
    s.offer(cmd(1, 2, 0.001), 0.001)
    assert s.next_frame(0.001, 1_000_000) is None           # the channel is still busy
    assert s.next_frame(s.min_interval_s, int(s.min_interval_s * NS)) is not None


def test_stale_command_is_never_sent():
    s = LinkScheduler([1])
    s.offer(cmd(1, 1, stamp_s=0.0), now_s=CMD_STALE_S + 0.01)  # arrived late: its frame is too old
    assert s.next_frame(CMD_STALE_S + 0.01, int((CMD_STALE_S + 0.01) * NS)) is None
    assert s.dropped == 1


def test_repeats_stop_soon_after_the_planner_goes_quiet():
    s = LinkScheduler([1])
    s.offer(cmd(1, 1, 0.0), 0.0)
    sends = []
    t = 0.0
    while t < 1.0:
        frame = s.next_frame(t, int(t * NS))
        if frame is not None:
            s.sent(frame, t)
            sends.append(round(t, 3))
        t += 0.01
    assert sends[0] == 0.0
    assert len(sends) >= 2                                   # repeated against loss ...
    assert max(sends) <= REPEAT_WINDOW_S + 1e-9              # ... but not after the window
    assert all(b - a >= REPEAT_PERIOD_S - 1e-9 for a, b in zip(sends, sends[1:]))


def test_commands_for_other_links_are_ignored():
    s = LinkScheduler([1])
    s.offer(cmd(7, 1, 0.0), 0.0)
    assert s.next_frame(0.0, 0) is None and s.dropped == 0


def exit_cmd(robot_id: int, seq: int, stamp_s: float) -> WheelCommand:
    return WheelCommand(seq=seq, stamp_ns=int(stamp_s * NS), robot_id=robot_id, vl_mm_s=0.0, vr_mm_s=0.0,
                        ctrl="exit")


def run_link(s: LinkScheduler, until_s: float, offers=(), step_s: float = 0.001):
    """Frames the scheduler sends from t = 0 to until_s, as (t, frame), each sent at once;
    offers: (t, command) given to the scheduler at their time."""
    out, t, offers = [], 0.0, sorted(offers, key=lambda o: o[0])
    while t < until_s:
        while offers and offers[0][0] <= t:
            s.offer(offers.pop(0)[1], t)
        frame = s.next_frame(t, int(t * NS))
        if frame is not None:
            s.sent(frame, t)
            out.append((t, frame))
        t += step_s
    return out


def test_exit_goes_out_as_a_pair_of_consecutive_frames_within_the_confirm_window():
    s = LinkScheduler([1, 2], max_hz=2.0)                  # max_hz alone would space frames by 500 ms
    s.offer(exit_cmd(1, 1, 0.0), 0.0)
    s.offer(cmd(2, 1, 0.0), 0.0)
    frames = run_link(s, 0.3)
    carrying = [(t, f.data[8]) for t, f in frames if any(c.robot_id == 1 for c in f.commands)]
    (t1, seq1), (t2, seq2) = carrying[:2]
    assert seq2 == (seq1 + 1) & 0xFF
    assert 0 < t2 - t1 < EXIT_CONFIRM_S
    assert t2 - t1 <= air_time_s(frame_bytes(2), 9600) + 0.002


def test_a_command_between_the_two_exit_frames_waits_for_the_second():
    s = LinkScheduler([1])
    s.offer(exit_cmd(1, 1, 0.0), 0.0)
    first = s.next_frame(0.0, 0)
    s.sent(first, 0.0)
    s.offer(cmd(1, 2, 0.001, v=80), 0.001)                  # the planner does not know about the exit
    t = air_time_s(frame_bytes(1), 9600)
    second = s.next_frame(t, int(t * NS))
    assert [c.ctrl for c in second.commands] == ["exit"]
    s.sent(second, t)
    t += s.min_interval_s
    third = s.next_frame(t, int(t * NS))
    assert [(c.ctrl, c.vl_mm_s) for c in third.commands] == [("drive", 80)]


def test_a_baud_rate_too_slow_for_an_exit_pair_is_refused():
    import pytest
    with pytest.raises(ValueError, match="too long for an exit pair"):
        LinkScheduler(list(range(1, 12)), baud=2400)


def emulate(frames, robot):
    """Feed (t, bytes) to the emulated robot at their times, ticking its firmware in between."""
    t = 0.0
    for at, data in frames:
        robot.step(at - t)
        t = at
        robot.feed(data)
    robot.step(0.2)
    return robot


def test_one_exit_frame_does_not_end_the_robot_program_the_pair_does():
    """End to end through the emulated robot (the firmware's C code via cffi)."""
    from fieldnav.services.robot_emu.robot import EmulatedRobot

    s = LinkScheduler([1])
    frames = [(t, f.data) for t, f in run_link(s, 0.3, [(0.0, cmd(1, 1, 0.0, v=100)),
                                                           (0.1, exit_cmd(1, 2, 0.1))])]
    exits = [(t, data) for t, data in frames if data[10] & 0x03 == 2]    # CTRL of the first entry
    assert len(exits) >= 2

    lone = emulate([(t, d) for t, d in frames if (t, d) not in exits[1:]], EmulatedRobot(1))
    assert lone.running                                      # a single exit only holds the wheels
    assert lone.ref_vl_mm_s == 0.0

    paired = emulate(frames, EmulatedRobot(1))
    assert not paired.running


def test_live_radio_sends_exit_as_a_pair_that_ends_the_emulated_robot(tmp_path, free_port):
    """Real processes: router, robot-emu (the firmware via cffi, on a pty) and radio (pyserial).
    A lone exit frame written onto the line holds the robot but leaves its program
    running; an exit command through the radio ends it."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from fieldnav.apps.launcher import endpoint_host_port, wait_for_port
    from fieldnav.core.bus import Bus, BusOptions, Latest
    from fieldnav.core.messages import RobotTruth
    from fieldnav.services.radio.packet import encode_frame

    def wait(predicate, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if value := predicate():
                return value
            time.sleep(0.01)
        return None

    repo = Path(__file__).resolve().parents[1]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    link = tmp_path / "radio0.pty"
    fieldnav = [sys.executable, "-m", "fieldnav"]
    router = subprocess.Popen(fieldnav + ["router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=10)
    emu = subprocess.Popen(fieldnav + ["robot-emu", "--connect", endpoint, "--scene", str(repo / "scenes" / "demo.toml"),
                                       "--robots", "1", "--pty", str(link)], stderr=subprocess.DEVNULL)
    assert wait(link.exists, 20.0), "robot-emu made no pty"
    radio = subprocess.Popen(fieldnav + ["radio", "--connect", endpoint, "--port", str(link), "--robots", "1"],
                             stderr=subprocess.DEVNULL)
    truths: Latest[RobotTruth] = Latest()
    latest = lambda: truths.snapshot().get("robot/1/truth")
    try:
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            bus.subscribe(bus.keys.truth(1), truths.put)
            pub = bus.publisher(bus.keys.cmd(1))

            def send(ctrl: str, v: float, seconds: float):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    pub.put(WheelCommand(seq=pub.next_seq(), stamp_ns=time.time_ns(), robot_id=1,
                                         vl_mm_s=v, vr_mm_s=v, ctrl=ctrl))
                    time.sleep(0.1)

            deadline = time.monotonic() + 30.0
            while not ((t := latest()) and t.ref_vl_mm_s == 80) and time.monotonic() < deadline:
                send("drive", 80, 0.5)
            assert latest() and latest().ref_vl_mm_s == 80, "the robot never took a drive command"
            time.sleep(0.5)                                    # the radio has gone quiet
            frames_before = latest().link_frames_ok
            fd = os.open(link, os.O_WRONLY | os.O_NOCTTY)
            try:
                os.write(fd, encode_frame([(1, 0, 0, "exit")], seq=77))
            finally:
                os.close(fd)
            assert wait(lambda: latest().link_frames_ok == frames_before + 1, 5.0), "the lone exit frame was lost"
            time.sleep(0.3)
            assert latest().running, "one exit frame ended the robot program"
            send("exit", 0, 0.1)
            assert wait(lambda: (t := latest()) and not t.running, 5.0), "the radio's exit did not end the program"
    finally:
        for p in (radio, emu, router):
            p.send_signal(signal.SIGTERM)
        for p in (radio, emu, router):
            p.wait(timeout=10)


def test_a_repeat_never_holds_off_the_next_command_of_a_steady_planner():
    """Commands every 100 ms with a few ms of jitter: the repeat goes out between them,
    and each new command is sent the moment it arrives (no repeat holds the channel)."""
    s = LinkScheduler([1])
    arrivals = {100 * n + n % 3: n for n in range(40)}     # ms -> command number
    delays, repeats, arrived = [], 0, 0.0
    for ms in range(4000):
        t = ms / 1000
        if ms in arrivals:
            s.offer(cmd(1, arrivals[ms] + 1, t), t)
            arrived = t
        frame = s.next_frame(t, int(t * NS))
        if frame is not None:
            s.sent(frame, t)
            if frame.new[0]:
                delays.append(t - arrived)
            else:
                repeats += 1
    assert len(delays) == 40 and max(delays[2:]) < 1e-9     # the first command has no period to go by
    assert repeats >= 30                      # still repeated against loss, half-way between commands


def test_a_frame_waits_briefly_for_the_rest_of_one_poses_commands():
    """The planner sends robot 1's, 2's and 3's commands for one frame a fraction of a
    millisecond apart: one radio frame carries all three, not robot 1 alone."""
    s = LinkScheduler([1, 2, 3])
    for rid in (1, 2, 3):                       # a frame earlier: every robot is being driven
        s.offer(cmd(rid, 1, 9.9), 9.9)
    s.sent(s.next_frame(9.9, int(9.9 * NS)), 9.9)
    t = 10.0
    s.offer(cmd(1, 2, t), t)
    assert s.next_frame(t, int(t * NS)) is None and 0 < s.holdoff_s(t) <= GATHER_S
    s.offer(cmd(2, 2, t), t + 0.0003)
    assert s.next_frame(t + 0.0003, int(t * NS)) is None
    s.offer(cmd(3, 2, t), t + 0.0006)
    frame = s.next_frame(t + 0.0006, int(t * NS))      # the last one came: at once
    assert [c.robot_id for c in frame.commands] == [1, 2, 3] and all(frame.new)
    s.sent(frame, t + 0.0006)
    # Robot 3's command of the next frame never comes: the others go after GATHER_S, no later.
    t = 10.1
    s.offer(cmd(1, 3, t), t)
    s.offer(cmd(2, 3, t), t)
    assert s.next_frame(t + GATHER_S / 2, int(t * NS)) is None
    frame = s.next_frame(t + GATHER_S, int(t * NS))
    assert [c.robot_id for c in frame.commands] == [1, 2]
    # The loop before (FIELDNAV_LOOP=plain): robot 1 alone, at once.
    plain = LinkScheduler([1, 2, 3], gathers_commands_of_a_frame=False)
    for rid in (1, 2, 3):
        plain.offer(cmd(rid, 1, 9.9), 9.9)
    plain.sent(plain.next_frame(9.9, int(9.9 * NS)), 9.9)
    plain.offer(cmd(1, 2, 10.0), 10.0)
    assert [c.robot_id for c in plain.next_frame(10.0, 10 * NS).commands] == [1]


def test_quiet_until_is_never_late():
    """The lockstep runner skips asking for a frame until quiet_until_s: at every instant
    before it, next_frame must say None and leave the scheduler as it was. Random histories
    of several robots, drive and exit commands, periods of 20-200 ms, asked every millisecond."""
    import copy
    import random

    rng = random.Random(7)
    for history in range(30):
        s = LinkScheduler([1, 2, 3], repeats_between_commands=history % 3 != 0)
        seq, t_ms, skipped, sent = 0, 0, 0, 0
        next_offer_ms = {rid: rng.randrange(0, 50) for rid in (1, 2, 3)}
        period_ms = {rid: rng.choice((20, 50, 100, 100, 200)) for rid in (1, 2, 3)}
        while t_ms < 3000:
            now_s = t_ms / 1000
            for rid, due_ms in next_offer_ms.items():
                if due_ms == t_ms and rng.random() < 0.9:     # now and then the planner skips one
                    seq += 1
                    late_s = rng.choice((0.0, 0.0, 0.1, 0.3, 0.4))     # the stamp of an older frame
                    make = exit_cmd if rng.random() < 0.03 else cmd
                    s.offer(make(rid, seq, max(0.0, now_s - late_s)), now_s)
                if due_ms == t_ms:
                    next_offer_ms[rid] = t_ms + period_ms[rid] + rng.randrange(-5, 6)
            quiet_s = s.quiet_until_s()
            if now_s < quiet_s:
                before = copy.deepcopy(s)
                assert s.next_frame(now_s, t_ms * 1_000_000) is None, (history, t_ms)
                assert s == before, (history, t_ms)
                skipped += 1
            else:
                frame = s.next_frame(now_s, t_ms * 1_000_000)
                if frame is not None:
                    s.sent(frame, now_s)
                    sent += 1
            t_ms += 1
        assert skipped > 1000 and sent > 20        # the bound is tight enough to be of use
