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
positions and filtering would add lag), moved forward along the filter's velocity by
the latency to compensate (``predict_latency_s`` plus what the caller measured):

    reported = z + v·latency

The filter contributes the velocities and the prediction that gates association. A
robot not matched this frame is reported missing, with NaN coordinates, never a
stale pose.

Association, in this order: a detection wearing a robot's id colour is that robot;
each tracked robot takes the nearest detection inside its gate (closest pairs
first); robots without a track take what is left, in id order. A detection that no
robot takes is dropped (it is not one of ours).
"""
from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import msgspec

from fieldnav.core.geometry import wrap_angle
from fieldnav.core.messages import RobotPose
from fieldnav.services.vision.config import TrackerConfig

NS_PER_S = 1_000_000_000
PI, TAU = math.pi, 2.0 * math.pi   # wrap_angle's constants, for its arithmetic inline in the per-track loops


class Detection(msgspec.Struct, gc=False):
    """A robot seen in one frame, field frame."""

    x_mm: float
    y_mm: float
    theta_rad: float
    confidence: float = 1.0
    robot_id: int | None = None   # from an id colour patch, when the robot wears one


class _Track(msgspec.Struct, gc=False):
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
    """A robot the frame did not show: flagged missing, its numbers zero (finite, so the
    message stays valid for the robots that were seen; no receiver reads them)."""
    return RobotPose(id=robot_id, x_mm=0.0, y_mm=0.0, theta_rad=0.0, confidence=0.0, missing=True)


class RobotTracker:
    """Assigns detections to robot ids and estimates their velocities."""

    def __init__(self, robot_ids: list[int], config: TrackerConfig):
        if len(set(robot_ids)) != len(robot_ids):
            raise ValueError(f"robot ids must be unique, got {robot_ids}")
        self.robot_ids = list(robot_ids)
        self._known_ids = frozenset(robot_ids)
        self.config = config
        self._tracks: dict[int, _Track] = {}
        self._predicted: tuple[int, dict] | None = None   # predictions' last answer, until a track changes

    def seed(self, robot_id: int, x_mm: float, y_mm: float, theta_rad: float, stamp_ns: int) -> None:
        """Start a track at a known position (thesis 3.3.1: "knowing the initial
        positions of all robots"), so the first frame binds ids to the right robots."""
        if robot_id not in self.robot_ids:
            raise ValueError(f"robot {robot_id} is not tracked (ids: {self.robot_ids})")
        self._tracks[robot_id] = _Track(x_mm, y_mm, theta_rad, stamp_ns)
        self._predicted = None

    def predictions(self, stamp_ns: int) -> dict[int, tuple[float, float, float, float]]:
        """Live tracks: id → (x_mm, y_mm, theta_rad, gate_mm) at stamp_ns. (The
        pipeline asks before the frame's update and the update asks again: the same
        answer is kept until the tracks change.)"""
        if self._predicted is not None and self._predicted[0] == stamp_ns:
            return self._predicted[1]
        out = {}
        speed, margin = self.config.max_speed_mm_s, self.config.gate_margin_mm
        for rid, t in self._tracks.items():
            # _Track.predicted and wrap_angle, inline: this runs per track and frame.
            dt = (stamp_ns - t.last_seen_ns) / NS_PER_S
            out[rid] = (t.x_mm + t.vx_mm_s * dt, t.y_mm + t.vy_mm_s * dt,
                        PI - (PI - (t.theta_rad + t.omega_rad_s * dt)) % TAU, speed * (dt if dt > 0.0 else 0.0) + margin)
        self._predicted = (stamp_ns, out)
        return out

    def update(self, detections: list[Detection], stamp_ns: int, predict_s: float = 0.0) -> list[RobotPose]:
        """One pose per robot id, in robot_ids order; unmatched ids are missing.
        Poses are predicted predict_s seconds past stamp_ns."""
        self._drop_lost(stamp_ns)
        predicted = self.predictions(stamp_ns)
        assigned = self._associate(detections, predicted)
        self._predicted = None
        poses = []
        tracks = self._tracks
        a, b = self.config.alpha, self.config.beta
        for rid in self.robot_ids:
            i = assigned.get(rid)
            if i is None:
                poses.append(missing_pose(rid))
                continue
            det = detections[i]
            x, y, theta = det.x_mm, det.y_mm, det.theta_rad
            track = tracks.get(rid)
            if track is None:
                tracks[rid] = _Track(x, y, theta, stamp_ns)
                vx = vy = omega = 0.0
            else:
                # The α-β step (module docstring), inline: this runs per robot and frame.
                dt = (stamp_ns - track.last_seen_ns) / NS_PER_S
                if dt > 0:
                    guess = predicted.get(rid)
                    px, py, pth = guess[:3] if guess is not None else track.predicted(stamp_ns)
                    rx, ry, rth = x - px, y - py, PI - (PI - (theta - pth)) % TAU   # wrap_angle, inline
                    track.x_mm, track.y_mm, track.theta_rad = px + a * rx, py + a * ry, PI - (PI - (pth + a * rth)) % TAU
                    rate_gain = b / dt
                    track.vx_mm_s = vx = track.vx_mm_s + rate_gain * rx
                    track.vy_mm_s = vy = track.vy_mm_s + rate_gain * ry
                    track.omega_rad_s = omega = track.omega_rad_s + rate_gain * rth
                    track.last_seen_ns = stamp_ns
                else:
                    vx, vy, omega = track.vx_mm_s, track.vy_mm_s, track.omega_rad_s
            poses.append(RobotPose(id=rid, x_mm=x + vx * predict_s, y_mm=y + vy * predict_s,
                                   theta_rad=PI - (PI - (theta + omega * predict_s)) % TAU,   # wrap_angle
                                   confidence=det.confidence, vx_mm_s=vx, vy_mm_s=vy, omega_rad_s=omega))
        return poses

    def _drop_lost(self, stamp_ns: int) -> None:
        lost_ns = self.config.lost_after_s * NS_PER_S
        for rid in [r for r, t in self._tracks.items() if stamp_ns - t.last_seen_ns > lost_ns]:
            del self._tracks[rid]
            self._predicted = None

    def _associate(self, detections: list[Detection],
                   predicted: dict[int, tuple[float, float, float, float]]) -> dict[int, int]:
        """robot id → detection index (the order in the module docstring); predicted:
        predictions() at the frame's stamp."""
        assigned: dict[int, int] = {}
        used: set[int] = set()
        known = self._known_ids
        # The open detections sorted along x: each track looks only at those within its
        # gate along x (a team's gates hold one robot each, so this is ~linear, not N²).
        open_detections = []
        for i, d in enumerate(detections):
            named = d.robot_id
            if named is not None and named in known and named not in assigned:
                assigned[named] = i
                used.add(i)
            else:
                open_detections.append((d.x_mm, d.y_mm, i, named))
        open_detections.sort()
        xs = [o[0] for o in open_detections]
        pairs = []
        for rid, (x, y, _, gate) in predicted.items():
            if rid in assigned:
                continue
            gate_sq = gate * gate
            for dx, dy, i, named in open_detections[bisect_left(xs, x - gate):bisect_right(xs, x + gate)]:
                dist_sq = (dx - x) * (dx - x) + (dy - y) * (dy - y)   # squared: the same order, no roots
                if dist_sq <= gate_sq and (named is None or named == rid):
                    pairs.append((dist_sq, rid, i))
        pairs.sort()
        for _, rid, i in pairs:
            if rid not in assigned and i not in used:
                assigned[rid] = i
                used.add(i)
        if len(assigned) < len(self.robot_ids):
            free = [i for i, d in enumerate(detections) if i not in used and d.robot_id is None]
            for rid in self.robot_ids:
                if rid not in assigned and rid not in self._tracks and free:
                    assigned[rid] = free.pop(0)
        return assigned
