"""How a run ends and how well it went, judged from ground truth alone.

The trap detector answers the thesis's experiment 12 (4.3.4): a purely reactive
robot inside a U loops for ever; we say so as soon as the loop is evident instead
of waiting for a time-out.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.world import CollisionCounter

REACH_TOLERANCE_MM = 40.0   # the robot has reached its goal when its body is this close to the goal disc
TRAP_WINDOW_S = 20.0        # look at this much recent motion
TRAP_TRACK_S = 40.0         # ... and at this much of the track for the going-round test: two laps of
                            # a slow loop (~15 s a lap in the U of trap-escape)
TRAP_RECENT_S = 10.0        # the going-round test asks this last part of the window whether it is on that track
TRAP_PROGRESS_MM = 60.0     # the window must bring the robot this much nearer its best goal distance
TRAP_MIN_PATH_MM = 600.0    # ... while it travelled at least this far (a robot standing still is not looping)
TRAP_REVISIT_FRACTION = 0.5  # ... and at least this share of the window's positions lie on its own
                            # earlier track: it went round in circles (a robot going round an
                            # obstacle's outside, away from the goal for a while, is not trapped)
REVISIT_RADIUS_MM = 80.0    # a position this near an earlier one is on the earlier track ...
REVISIT_AGE_S = 3.0         # ... if that one is at least this much older
OSCILLATION_MIN_RATE = 0.15  # rad/s: smaller turn rates do not count as a turn direction


def field_edge_clearance_mm(field_size_mm: tuple[float, float], x_mm: float, y_mm: float,
                            robot_radius_mm: float = ROBOT_RADIUS_MM) -> float:
    """Gap between the robot's body and the nearest edge of the field (centred on the origin).

    The field's edge is a wall: a robot that crosses it leaves the camera's view, and
    the judge counts that as a collision (negative: the body sticks out).
    """
    across_mm, along_mm = field_size_mm[0] / 2 - abs(x_mm), field_size_mm[1] / 2 - abs(y_mm)
    return (along_mm if along_mm < across_mm else across_mm) - robot_radius_mm   # min(), asked every tick


@dataclass
class TrapDetector:
    """Trapped: going round in circles for TRAP_WINDOW_S without getting nearer the goal than before."""

    window_s: float = TRAP_WINDOW_S
    progress_mm: float = TRAP_PROGRESS_MM
    min_path_mm: float = TRAP_MIN_PATH_MM
    revisit_fraction: float = TRAP_REVISIT_FRACTION
    track_s: float = TRAP_TRACK_S
    recent_s: float = TRAP_RECENT_S
    history: deque = field(default_factory=deque)   # (t_s, goal_gap_mm, path_mm) within the window
    track: "_Track" = field(default_factory=lambda: _Track())   # positions within track_s
    best_before_window_mm: float = math.inf
    # The window's goal gaps as a sliding minimum: (index in history, gap), gaps increasing.
    _least_gaps: deque = field(default_factory=deque, repr=False)
    _added: int = field(default=0, repr=False)
    _dropped: int = field(default=0, repr=False)

    def update(self, t_s: float, goal_gap_mm: float, path_mm: float,
               x_mm: float = math.nan, y_mm: float = math.nan) -> bool:
        """Whether the robot is trapped now; without a position the going-round test is left out.
        Ask at increasing times."""
        self.history.append((t_s, goal_gap_mm, path_mm))
        while self._least_gaps and self._least_gaps[-1][1] >= goal_gap_mm:
            self._least_gaps.pop()
        self._least_gaps.append((self._added, goal_gap_mm))
        self._added += 1
        self.track.append(t_s, x_mm, y_mm)
        while self.history and self.history[0][0] < t_s - self.window_s:
            gap = self.history.popleft()[1]
            if self._least_gaps[0][0] == self._dropped:
                self._least_gaps.popleft()
            self._dropped += 1
            self.best_before_window_mm = min(self.best_before_window_mm, gap)
        self.track.drop_before(t_s - max(self.track_s, self.window_s))
        if not math.isfinite(self.best_before_window_mm):
            return False  # not a full window yet
        best_in_window = self._least_gaps[0][1]
        travelled = path_mm - self.history[0][2]
        if best_in_window <= self.best_before_window_mm - self.progress_mm or travelled < self.min_path_mm:
            return False
        return self.revisit_fraction <= 0.0 or self._revisited(t_s) >= self.revisit_fraction

    def _revisited(self, t_s: float) -> float:
        """Share of the last recent_s of positions that lie on the track before them.

        The recent part only: a robot that looped and is now getting out is not trapped.
        """
        track = self.track
        if track.unknown_positions:
            return 1.0  # no positions given: judge by progress alone
        t, x, y, latest = track.columns()
        recent = np.flatnonzero(t >= t[-1] - self.recent_s)
        unasked = recent[np.isnan(latest[recent])]
        if len(unasked):
            # For each position, the newest earlier one (REVISIT_AGE_S older at least) that it
            # lies near: worked out once, since the track only gains newer positions and loses
            # its oldest ones.
            gaps_x = x[unasked][:, None] - x[None, :]
            gaps_y = y[unasked][:, None] - y[None, :]
            on_track = (np.hypot(gaps_x, gaps_y) < REVISIT_RADIUS_MM) & \
                (t[None, :] < t[unasked][:, None] - REVISIT_AGE_S)
            latest[unasked] = np.where(on_track, t[None, :], -np.inf).max(axis=1)
        # On the track as it is now: that earlier position is still on it.
        return float(np.mean(latest[recent] >= t_s - max(self.track_s, self.window_s)))


class _Track:
    """Positions in time order, with the oldest dropped as time goes on; for each, once asked,
    the time of the newest earlier position it lies near (NaN: not asked yet)."""

    def __init__(self, capacity: int = 512) -> None:
        self._data = np.empty((capacity, 4))
        self._head = self._tail = 0
        self.unknown_positions = 0      # positions not given (NaN) still on the track

    def __len__(self) -> int:
        return self._tail - self._head

    def append(self, t_s: float, x_mm: float, y_mm: float) -> None:
        if self._tail == len(self._data):
            live = self._data[self._head:self._tail]
            grown = np.empty((max(len(self._data), 2 * len(live)), 4))
            grown[:len(live)] = live
            self._data, self._head, self._tail = grown, 0, len(live)
        self._data[self._tail] = (t_s, x_mm, y_mm, math.nan)
        self._tail += 1
        if not (math.isfinite(x_mm) and math.isfinite(y_mm)):
            self.unknown_positions += 1

    def drop_before(self, t_s: float) -> None:
        data = self._data
        while self._head < self._tail and data[self._head, 0] < t_s:
            if not (math.isfinite(data[self._head, 1]) and math.isfinite(data[self._head, 2])):
                self.unknown_positions -= 1
            self._head += 1

    def columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, x, y, newest-near-earlier) views of the positions on the track; the last is writable."""
        live = self._data[self._head:self._tail]
        return live[:, 0], live[:, 1], live[:, 2], live[:, 3]


@dataclass
class OscillationCounter:
    """Sign changes of the turn rate (BARN's oscillation metric), per metre travelled."""

    last_sign: int = 0
    changes: int = 0

    def update(self, turn_rate_rad_s: float) -> None:
        if abs(turn_rate_rad_s) < OSCILLATION_MIN_RATE:
            return
        sign = 1 if turn_rate_rad_s > 0 else -1
        if self.last_sign and sign != self.last_sign:
            self.changes += 1
        self.last_sign = sign

    def per_metre(self, path_mm: float) -> float:
        return self.changes / (path_mm / 1000.0) if path_mm > 1.0 else 0.0


@dataclass
class RobotJudge:
    """One robot's run as its ground truth shows it: path, clearance, collisions, arrival, traps.

    The lockstep runner and ``fieldnav demo`` judge with this one class. The goal gap
    is measured between the robot's body and the goal disc (thesis 3.3.2: radii
    subtracted).
    """

    robot_id: int
    goal_mm: tuple[float, float]
    goal_radius_mm: float
    last_xy: tuple[float, float] | None = None     # the start, when known before the first update
    collisions: CollisionCounter = field(default_factory=CollisionCounter)
    trap: TrapDetector = field(default_factory=TrapDetector)
    path_mm: float = 0.0
    gap_now_mm: float = math.inf
    reached_s: float | None = None

    def __post_init__(self) -> None:
        self._reach_mm = ROBOT_RADIUS_MM + self.goal_radius_mm

    def gap_mm(self, x_mm: float, y_mm: float) -> float:
        return math.hypot(self.goal_mm[0] - x_mm, self.goal_mm[1] - y_mm) - self._reach_mm

    def update(self, t_s: float, x_mm: float, y_mm: float, clearance_mm: float) -> bool:
        """Takes one true position and its clearance; whether the robot touches an obstacle now."""
        if self.last_xy is not None:
            self.path_mm += math.hypot(x_mm - self.last_xy[0], y_mm - self.last_xy[1])
        self.last_xy = (x_mm, y_mm)
        touching = self.collisions.update(clearance_mm)
        self.gap_now_mm = self.gap_mm(x_mm, y_mm)
        if self.reached_s is None and self.gap_now_mm <= REACH_TOLERANCE_MM:
            self.reached_s = t_s
        return touching

    def trapped(self, t_s: float) -> bool:
        """The trap detector's verdict at t_s (ask at a steady pace, e.g. every 100 ms)."""
        x, y = self.last_xy if self.last_xy is not None else (math.nan, math.nan)
        return self.trap.update(t_s, self.gap_now_mm, self.path_mm, x, y)

    def summary(self) -> dict:
        clearance = self.collisions.min_clearance_mm
        return {"id": self.robot_id, "reached": self.reached_s is not None,
                "time_s": None if self.reached_s is None else round(self.reached_s, 3),
                "path_mm": round(self.path_mm, 1),
                "min_clearance_mm": round(clearance, 1) if math.isfinite(clearance) else None,
                "collisions": self.collisions.collisions}
