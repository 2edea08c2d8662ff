"""Small helpers the integration tests share (importable as ``helpers``: pytest puts tests/ on the path)."""
from __future__ import annotations

import contextlib
import math
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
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


@dataclass
class PlannerRun:
    """A planner process on a router of its own: ``endpoint`` to connect to; ``log`` and
    ``returncode`` once it has been stopped."""
    endpoint: str
    process: subprocess.Popen
    log: str = ""
    returncode: int | None = None


@contextlib.contextmanager
def planner_on_a_router(free_port, *planner_args: str):
    """Starts a router and ``fieldnav planner --connect ... PLANNER_ARGS``; stops both on the way out."""
    from fieldnav.apps.launcher import endpoint_host_port, wait_for_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    fieldnav = [sys.executable, "-m", "fieldnav"]
    router = subprocess.Popen(fieldnav + ["router", "--listen", endpoint], stderr=subprocess.DEVNULL)
    assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=10)
    run = PlannerRun(endpoint, subprocess.Popen(fieldnav + ["planner", "--connect", endpoint, *planner_args],
                                                stderr=subprocess.PIPE, text=True))
    try:
        yield run
    finally:
        run.process.send_signal(signal.SIGTERM)
        run.log = run.process.communicate(timeout=10)[1]
        run.returncode = run.process.returncode
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)


def every_rear_with_every_front(rears, fronts, half, mapping, spacing_mm: float,
                                tolerance: float) -> list[tuple[int, int]]:
    """pair_patches's pairs as indices (rear, front), found the slow way (its docstring's
    rules): every rear against every front within ``half`` pixels each way, nearest to the
    patch spacing first (nearest first without a mapping), each patch used once."""
    candidates = []
    for r, rear in enumerate(rears):
        for f, front in enumerate(fronts):
            du, dv = front.u - rear.u, front.v - rear.v
            if abs(du) > half or abs(dv) > half:
                continue
            key = math.hypot(du, dv)
            if mapping is not None:
                nominal = spacing_mm / mapping.mm_per_px
                key = abs(key - nominal)
                if not key <= tolerance * nominal:
                    continue
            candidates.append((key, r, f))
    pairs, used_r, used_f = [], set(), set()
    for _, r, f in sorted(candidates):
        if r not in used_r and f not in used_f:
            pairs.append((r, f))
            used_r.add(r)
            used_f.add(f)
    return pairs
