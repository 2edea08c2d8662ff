"""Small helpers the integration tests share (importable as ``helpers``: pytest puts tests/ on the path)."""
from __future__ import annotations

import threading
import time
from typing import Callable, TypeVar

T = TypeVar("T")


def wait_until(predicate: Callable[[], T], timeout_s: float = 10.0, period_s: float = 0.005,
               step: Callable[[], object] | None = None) -> T | None:
    """The first truthy value of predicate() within timeout_s, else None; ``step`` runs before each try
    (e.g. to keep publishing while waiting)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if step is not None:
            step()
        value = predicate()
        if value:
            return value
        time.sleep(period_s)
    return None


class SampleCounter:
    """Counts the samples on a key without decoding them (frames are only counted)."""

    def __init__(self, session, key: str) -> None:
        self.count = 0
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample) -> None:
        with self._lock:
            self.count += 1

    def during(self, seconds: float) -> int:
        before = self.count
        time.sleep(seconds)
        return self.count - before

    def close(self) -> None:
        self._sub.undeclare()


# --- radio frames for the parser's fuzz tests ---------------------------------------------

def radio_commands(max_size: int = 11):
    """Hypothesis strategy: 1..max_size (robot_id, vl_mm_s, vr_mm_s, ctrl) for distinct robots."""
    from hypothesis import strategies as st
    command = st.tuples(st.integers(0, 255), st.integers(-1270, 1270), st.integers(-1270, 1270),
                        st.sampled_from(["drive", "stop", "exit"]))
    return st.lists(command, min_size=1, max_size=max_size, unique_by=lambda c: c[0])


def decoded(cmds, seq):
    """What the firmware's parser must report for an intact frame of these commands."""
    from fieldnav.services.radio.packet import encode_velocities
    out = []
    for robot_id, vl, vr, ctrl in cmds:
        unit, vl_byte, vr_byte = encode_velocities(vl, vr)
        scale = 10 if unit else 1
        out.append((robot_id, seq, vl_byte * scale, vr_byte * scale, ctrl))
    return out
