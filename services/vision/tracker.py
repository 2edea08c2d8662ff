"""Robot identity and velocity across frames: gated association and an α-β filter.

Thesis 3.3.1: "Knowing the initial positions of all robots and maximum velocities
they can attain, a robot will be searched in a circle with center at the previous
position and radius proportional to their maximum velocity". Here the circle is
centred on the α-β filter's prediction and its radius is

    gate = max_speed · (t - t_last_seen) + gate_margin.

The α-β filter (Kalata 1984; also Bar-Shalom, "Estimation with Applications to
Tracking", §5.3) estimates velocities for downstream use:

    predicted = x + v·dt,  r = z - predicted,  x ← predicted + α·r,  v ← v + (β/dt)·r

Reported poses are the measurements themselves (the thesis controller used raw
positions and filtering would add lag); the filter contributes the velocities and the
prediction that gates association. A robot not matched this frame is reported
missing, with NaN coordinates, never a stale pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fieldnav.messages import RobotPose
from fieldnav.services.vision.config import TrackerConfig

NS_PER_S = 1_000_000_000


def wrap_angle(a: float) -> float:
    """a in (-π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class Detection:
    """A robot seen in one frame, field frame."""

    x_mm: float
    y_mm: float
    theta_rad: float


@dataclass
class _Track:
    x_mm: float
    y_mm: float
    theta_rad: float
    last_seen_ns: int
    vx_mm_s: float = 0.0
    vy_mm_s: float = 0.0
    omega_rad_s: float = 0.0

    def predicted(self, stamp_ns: int) -> tuple[float, float, float]:
        dt = (stamp_ns - self.last_seen_ns) / NS_PER_S
        return (self.x_mm + self.vx_mm_s * dt, self.y_mm + self.vy_mm_s * dt,
                wrap_angle(self.theta_rad + self.omega_rad_s * dt))


def missing_pose(robot_id: int) -> RobotPose:
    nan = math.nan
    return RobotPose(id=robot_id, x_mm=nan, y_mm=nan, theta_rad=nan, confidence=0.0, missing=True)


class RobotTracker:
    """Assigns detections to robot ids and estimates their velocities."""

    def __init__(self, robot_ids: list[int], config: TrackerConfig):
        if len(set(robot_ids)) != len(robot_ids):
            raise ValueError(f"robot ids must be unique, got {robot_ids}")
        self.robot_ids = list(robot_ids)
        self.config = config
        self._tracks: dict[int, _Track] = {}

    def predictions(self, stamp_ns: int) -> dict[int, tuple[float, float, float, float]]:
        """Live tracks: id → (x_mm, y_mm, theta_rad, gate_mm) at stamp_ns."""
        out = {}
        for rid, track in self._tracks.items():
            dt = max(0.0, (stamp_ns - track.last_seen_ns) / NS_PER_S)
            x, y, th = track.predicted(stamp_ns)
            out[rid] = (x, y, th, self.config.max_speed_mm_s * dt + self.config.gate_margin_mm)
        return out

    def update(self, detections: list[Detection], stamp_ns: int) -> list[RobotPose]:
        """One pose per robot id, in robot_ids order; unmatched ids are missing."""
        self._drop_lost(stamp_ns)
        assigned = self._associate(detections, stamp_ns)
        poses = []
        for rid in self.robot_ids:
            if rid not in assigned:
                poses.append(missing_pose(rid))
                continue
            det = detections[assigned[rid]]
            track = self._filter(rid, det, stamp_ns)
            poses.append(RobotPose(id=rid, x_mm=det.x_mm, y_mm=det.y_mm, theta_rad=det.theta_rad,
                                   vx_mm_s=track.vx_mm_s, vy_mm_s=track.vy_mm_s, omega_rad_s=track.omega_rad_s))
        return poses

    def _drop_lost(self, stamp_ns: int) -> None:
        lost_ns = self.config.lost_after_s * NS_PER_S
        for rid in [r for r, t in self._tracks.items() if stamp_ns - t.last_seen_ns > lost_ns]:
            del self._tracks[rid]

    def _associate(self, detections: list[Detection], stamp_ns: int) -> dict[int, int]:
        """robot id → detection index. Tracked robots take the nearest detection inside
        their gate (closest pairs first); untracked ids take what is left, in id order."""
        pairs = []
        for rid, (x, y, _, gate) in self.predictions(stamp_ns).items():
            for i, d in enumerate(detections):
                dist = math.hypot(d.x_mm - x, d.y_mm - y)
                if dist <= gate:
                    pairs.append((dist, rid, i))
        assigned: dict[int, int] = {}
        used: set[int] = set()
        for _, rid, i in sorted(pairs):
            if rid not in assigned and i not in used:
                assigned[rid] = i
                used.add(i)
        free = [i for i in range(len(detections)) if i not in used]
        for rid in self.robot_ids:
            if rid not in assigned and rid not in self._tracks and free:
                assigned[rid] = free.pop(0)
        return assigned

    def _filter(self, rid: int, det: Detection, stamp_ns: int) -> _Track:
        track = self._tracks.get(rid)
        if track is None:
            track = _Track(det.x_mm, det.y_mm, det.theta_rad, stamp_ns)
            self._tracks[rid] = track
            return track
        dt = (stamp_ns - track.last_seen_ns) / NS_PER_S
        if dt <= 0:
            return track
        a, b = self.config.alpha, self.config.beta
        px, py, pth = track.predicted(stamp_ns)
        rx, ry, rth = det.x_mm - px, det.y_mm - py, wrap_angle(det.theta_rad - pth)
        track.x_mm, track.y_mm, track.theta_rad = px + a * rx, py + a * ry, wrap_angle(pth + a * rth)
        track.vx_mm_s += b / dt * rx
        track.vy_mm_s += b / dt * ry
        track.omega_rad_s += b / dt * rth
        track.last_seen_ns = stamp_ns
        return track
