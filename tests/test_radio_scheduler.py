"""The radio's scheduling under a fake clock: latest value only, budget, no stale commands."""
from __future__ import annotations

from fieldnav.core.messages import WheelCommand
from fieldnav.services.radio.packet import frame_bytes
from fieldnav.services.radio.scheduler import (CMD_STALE_S, REPEAT_PERIOD_S, REPEAT_WINDOW_S,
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
