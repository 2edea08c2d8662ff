"""How a run ends and how well it went, judged from ground truth alone.

The trap detector answers the thesis's experiment 12 (4.3.4): a purely reactive
robot inside a U loops for ever; we say so as soon as the loop is evident instead
of waiting for a time-out.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

TRAP_WINDOW_S = 20.0        # look at this much recent motion
TRAP_PROGRESS_MM = 60.0     # the window must bring the robot this much nearer its best goal distance
TRAP_MIN_PATH_MM = 600.0    # ... while it travelled at least this far (a robot standing still is not looping)
OSCILLATION_MIN_RATE = 0.15  # rad/s: smaller turn rates do not count as a turn direction


@dataclass
class TrapDetector:
    """Trapped: moving a lot for TRAP_WINDOW_S without getting nearer the goal than before."""

    history: deque = field(default_factory=deque)   # (t_s, goal_gap_mm, path_mm)
    best_before_window_mm: float = math.inf

    def update(self, t_s: float, goal_gap_mm: float, path_mm: float) -> bool:
        self.history.append((t_s, goal_gap_mm, path_mm))
        while self.history and self.history[0][0] < t_s - TRAP_WINDOW_S:
            _, gap, _ = self.history.popleft()
            self.best_before_window_mm = min(self.best_before_window_mm, gap)
        if not math.isfinite(self.best_before_window_mm):
            return False  # not a full window yet
        best_in_window = min(gap for _, gap, _ in self.history)
        travelled = path_mm - self.history[0][2]
        return (best_in_window > self.best_before_window_mm - TRAP_PROGRESS_MM
                and travelled >= TRAP_MIN_PATH_MM)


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
