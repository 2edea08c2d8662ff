"""What the radio sends, and when: pure scheduling of several robots on one channel.

The channel is half duplex at 9600 baud (thesis 3.4), so one frame carries every
robot that has something to say, and frames are spaced by their air time. Only the
newest command per robot is kept (a command that is replaced before the channel
was free is counted as dropped, never queued), a command stale by its camera stamp
is never sent, and a command is repeated against loss only for a short window
after it arrived, so that a dead planner is not kept alive by the radio.

An exit goes out as a pair: in two back-to-back frames (consecutive SEQ), because the
firmware obeys an exit only when the same exit entry comes twice like that within
FW_EXIT_CONFIRM_MS (PROTOCOL.md, "Exit needs two frames"); its repeats are pairs too.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from fieldnav._firmware import lib as _firmware
from fieldnav.core.messages import WheelCommand
from fieldnav.services.radio.packet import BITS_PER_SERIAL_BYTE, encode_frame, frame_bytes

CMD_STALE_S = 0.35        # a command older than this (from its camera frame) is never sent
REPEAT_PERIOD_S = 0.1     # a fresh command is re-sent this often, against loss on the air ...
REPEAT_WINDOW_S = 0.15    # ... but only this long after it arrived
EXIT_CONFIRM_S = _firmware.FW_EXIT_CONFIRM_MS / 1000   # the two frames of an exit pair, at most this apart
# A repeat holds the channel for min_interval_s; one sent just before the planner's next
# command would delay that command by as much (the loop's p99, docs/latency.md). So with
# the commands' period known, a repeat goes out half-way between commands, and none when
# the next command is due within the channel's interval plus this guard for jitter
# (or is late by less than half a period).
REPEAT_GUARD_S = 0.005
# The planner sends one command per robot for each poses, one after the other (same
# stamp_ns). A frame sent at the first would carry that robot alone, and the others would
# wait for the channel's next frame (20 ms at 9600 baud). So a frame waits for the rest
# of one poses' drive commands, at most this long after the first of them arrived.
GATHER_S = 0.002
# quiet_until_s's bounds are this much early, s: far above float rounding, far below a 10 ms tick.
QUIET_MARGIN_S = 1e-6


def air_time_s(n_bytes: int, baud: int) -> float:
    """Seconds a frame occupies the channel (8N1: 10 bits per byte)."""
    return n_bytes * BITS_PER_SERIAL_BYTE / baud


@functools.lru_cache(maxsize=64)
def frame_air_time_s(n_robots: int, baud: int) -> float:
    """Seconds a frame for n_robots occupies the channel (asked on every 10 ms tick of the lockstep runner)."""
    return air_time_s(frame_bytes(n_robots), baud)


@dataclass
class Pending:
    command: WheelCommand
    arrived_s: float
    sent_s: float | None = None      # last time this command went out
    pair_second_due: bool = False    # an exit whose first frame went out: the next frame carries it again
    after: Pending | None = None     # a newer command, held until the exit pair is complete
    period_s: float | None = None    # time since the robot's previous command, if any


@dataclass
class Frame:
    data: bytes
    commands: list[WheelCommand]
    new: list[bool]                  # first transmission of each command?


@dataclass
class LinkScheduler:
    robot_ids: list[int]
    baud: int = 9600
    max_hz: float = 50.0
    pending: dict[int, Pending] = field(default_factory=dict)
    dropped: int = 0
    seq: int = 0
    last_frame_s: float = -1e9
    # False: repeats every REPEAT_PERIOD_S whatever the planner's period, and no waiting
    # for the rest of one poses' commands (the loop before docs/latency.md; `fieldnav bench
    # loop` compares the two).
    repeats_between_commands: bool = True
    gathers_commands_of_a_frame: bool = True

    def __post_init__(self) -> None:
        pair_gap_s = air_time_s(frame_bytes(len(self.robot_ids)), self.baud)
        if pair_gap_s >= EXIT_CONFIRM_S:
            raise ValueError(f"radio link: a frame for {len(self.robot_ids)} robots takes {pair_gap_s * 1e3:.0f} ms "
                             f"at {self.baud} baud, too long for an exit pair ({EXIT_CONFIRM_S * 1e3:.0f} ms)")

    @property
    def min_interval_s(self) -> float:
        rate_s, air_s = 1.0 / self.max_hz, frame_air_time_s(len(self.robot_ids), self.baud)
        return air_s if air_s > rate_s else rate_s   # max(), without its call: asked several times a frame

    def offer(self, command: WheelCommand, now_s: float) -> None:
        """A new command from the planner; only robots of this link are taken."""
        if command.robot_id not in self.robot_ids:
            return
        previous = self.pending.get(command.robot_id)
        if previous is not None and previous.pair_second_due:
            # Never split an exit pair: the newer command waits for the second frame.
            if previous.after is not None:
                self.dropped += 1
            previous.after = Pending(command, now_s)
            return
        if previous is not None and previous.sent_s is None:
            self.dropped += 1        # replaced before it ever went on the air
        period_s = None if previous is None else now_s - previous.arrived_s
        self.pending[command.robot_id] = Pending(command, now_s, period_s=period_s)

    def _repeat_due(self, p: Pending, now_s: float) -> bool:
        if (not self.repeats_between_commands or p.period_s is None or p.period_s <= 0
                or p.period_s > REPEAT_WINDOW_S):
            return now_s - p.sent_s >= REPEAT_PERIOD_S
        next_command_in_s = p.arrived_s + p.period_s - now_s
        # A command a little late (up to half a period) is still more likely than a lost one.
        if -p.period_s / 2 <= next_command_in_s < self.min_interval_s + REPEAT_GUARD_S:
            return False
        return now_s - p.sent_s >= min(REPEAT_PERIOD_S, p.period_s / 2)

    def holdoff_s(self, now_s: float) -> float:
        """How long the channel is still busy with the previous frame (the second frame of
        an exit pair follows at the air time, whatever max_hz says), or the next frame
        still waits for the rest of one poses' commands."""
        interval_s = self.min_interval_s
        for p in self.pending.values():
            if p.pair_second_due:
                interval_s = frame_air_time_s(len(self.robot_ids), self.baud)
                break
        return max(0.0, interval_s - (now_s - self.last_frame_s), self._gathering_s(now_s))

    def _gathering_s(self, now_s: float) -> float:
        """How much longer to wait for the drive commands planned from the same poses as
        the newest unsent one: robots driven lately whose command is older still."""
        if not self.gathers_commands_of_a_frame or len(self.pending) < 2:
            return 0.0     # a command alone awaits no other (one robot, or one that spoke lately)
        fresh = [p for p in self.pending.values()
                 if p.sent_s is None and p.command.ctrl == "drive" and not p.pair_second_due]
        if not fresh:
            return 0.0
        newest = max(p.command.stamp_ns for p in fresh)
        awaited = [p for p in self.pending.values() if p.command.stamp_ns < newest
                   and p.command.ctrl == "drive" and now_s - p.arrived_s <= REPEAT_WINDOW_S]
        if not awaited:
            return 0.0
        first_s = min(p.arrived_s for p in fresh if p.command.stamp_ns == newest)
        return max(0.0, GATHER_S - (now_s - first_s))

    def quiet_until_s(self) -> float:
        """An instant before which next_frame returns None and changes nothing, as long as no
        command is offered and no frame sent meanwhile: a caller that asks on a clock (the
        lockstep runner, every 10 ms) may skip asking until then.

        A lower bound, never late: the channel must be free; then an exit's second frame or a
        command never sent goes out, and otherwise the earliest a command can be repeated
        (now - sent_s >= its repeat period, in either branch of _repeat_due) or turns stale
        (and is dropped from pending). QUIET_MARGIN_S below each bound keeps float rounding of
        the comparisons on the early side.
        """
        earliest_s = math.inf      # nothing pending: nothing to send, ever
        for p in self.pending.values():
            if p.pair_second_due:
                return self.last_frame_s + frame_air_time_s(len(self.robot_ids), self.baud) - QUIET_MARGIN_S
            if p.sent_s is None:
                earliest_s = -math.inf
            else:
                earliest_s = min(earliest_s, p.sent_s + self._least_repeat_period_s(p),
                                 p.command.stamp_ns / 1e9 + CMD_STALE_S, p.arrived_s + REPEAT_WINDOW_S)
        return max(self.last_frame_s + self.min_interval_s, earliest_s) - QUIET_MARGIN_S

    def _least_repeat_period_s(self, p: Pending) -> float:
        """The time since its last sending after which _repeat_due may first say yes."""
        if (not self.repeats_between_commands or p.period_s is None or p.period_s <= 0
                or p.period_s > REPEAT_WINDOW_S):
            return REPEAT_PERIOD_S
        return min(REPEAT_PERIOD_S, p.period_s / 2)

    def next_frame(self, now_s: float, now_ns: int) -> Frame | None:
        """The frame to send now, or None (channel busy, or nothing fresh to say)."""
        # Asked on every 10 ms tick in the lockstep runner: a channel still busy with the last
        # frame's air time (the least any holdoff is) needs no closer look.
        if now_s - self.last_frame_s < frame_air_time_s(len(self.robot_ids), self.baud):
            return None
        if self.holdoff_s(now_s) > 0:
            return None
        chosen, new = [], []
        for robot_id in self.robot_ids:
            p = self.pending.get(robot_id)
            if p is None:
                continue
            if p.pair_second_due:      # was fresh when its first frame went out
                chosen.append(p.command)
                new.append(False)
                continue
            stale = now_ns - p.command.stamp_ns > CMD_STALE_S * 1e9 or now_s - p.arrived_s > REPEAT_WINDOW_S
            if stale:
                if p.sent_s is None:
                    self.dropped += 1
                del self.pending[robot_id]
                continue
            if p.sent_s is None or self._repeat_due(p, now_s):
                chosen.append(p.command)
                new.append(p.sent_s is None)
        if not chosen:
            return None
        self.seq = (self.seq + 1) & 0xFF
        data = encode_frame([(c.robot_id, c.vl_mm_s, c.vr_mm_s, c.ctrl) for c in chosen], self.seq)
        return Frame(data, chosen, new)

    def sent(self, frame: Frame, now_s: float) -> None:
        self.last_frame_s = now_s
        for command in frame.commands:
            p = self.pending.get(command.robot_id)
            if p is None or p.command is not command:
                continue
            p.sent_s = now_s
            if command.ctrl == "exit" and not p.pair_second_due:
                p.pair_second_due = True
            elif p.pair_second_due:
                p.pair_second_due = False
                if p.after is not None:
                    self.pending[command.robot_id] = p.after

    def failed(self, frame: Frame) -> None:
        """The port could not take the frame: its new commands are lost."""
        self.dropped += sum(frame.new)
        for command in frame.commands:
            self.pending.pop(command.robot_id, None)
