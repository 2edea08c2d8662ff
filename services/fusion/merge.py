"""Several cameras' poses merged into one view of the field.

Each vision process publishes what its camera saw on ``field/poses/<cam>``, in the
field frame from its own calibration, with its capture stamp and the outline of its
view (``view_mm``). ``PoseFusion.update`` takes one such message and gives the fused
``field/poses`` at the newest capture time seen so far, T:

- **Latency compensation.** Cameras capture at different times and vision needs
  different times per frame, so each camera's last sighting of a robot is moved to T
  along the robot's velocity (the vision trackers' α-β estimates, merged as below):
  p_c(T) = p_c + v·(T - t_c), θ_c(T) = θ_c + ω·(T - t_c). A sighting older than
  ``max_age_s`` is not used.
- **Overlap averaged by confidence.** A robot two cameras see is the weighted mean of
  their sightings, weight w_c = confidence_c · e_c, where e_c rises linearly from 0 at
  ``edge_margin_mm`` inside the camera's view outline to 1 another ``blend_mm`` further
  in (a robot near an image edge may have its patches cut, and vision may lose it
  there). A robot crossing the seam thus passes from one camera to the other without
  a jump. Headings are averaged as unit vectors; a floor ``min_weight`` keeps a robot
  that only one camera sees, at that camera's edge, in the picture.
- **Identities kept across the seam.** Each camera's tracker numbers robots by itself;
  a robot entering a camera takes that camera's first free id, which need not be its
  own. Fusion therefore keeps its own tracks and associates every camera's sightings
  with them by position, as the vision tracker does (thesis 3.3.1: a gate of
  ``max_speed_mm_s`` · time since last seen + ``gate_margin_mm`` around the
  prediction): first the fused id a camera's track was given before, if it is still
  inside the gate, then nearest pairs inside the gate. A sighting no track takes starts
  a track: under the free id last seen nearest to it (a robot whose track was lost in a
  stall or out of view), else under what the camera's id meant before, the camera's id,
  or the first free id.
- Goal and ball: the cameras' sightings weighted by the same edge weight (with the
  object's radius added to the margin), else the largest. Obstacles: the union of
  what the cameras saw (``obstacles.merge_obstacles``).
- The view: the outline of the fresh cameras' views joined (``view_mm``,
  ``view.views_union_mm``), from which a planner given no field size takes its field.

Pure: the caller passes each message and its seq; time is the messages' stamps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from fieldnav.core.geometry import wrap_angle
from fieldnav.core.messages import Ball, FieldPoses, Goal, RobotPose
from fieldnav.services.fusion.obstacles import merge_obstacles
from fieldnav.services.vision.view import views_union_mm

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class FusionParams:
    # The robot marker reaches 65 mm from its centre (patch offset 40 + radius 25 mm) and the
    # camera's blur a few pixels more: inside 90 mm of an image edge a patch may be cut.
    edge_margin_mm: float = 90.0
    blend_mm: float = 120.0        # beyond the margin, the distance over which a camera's weight rises to 1
    max_age_s: float = 0.25        # a camera's sighting older than this is not used (2.5 frames at 10 fps)
    max_speed_mm_s: float = 300.0  # association gate, as vision's tracker
    gate_margin_mm: float = 40.0   # mm
    lost_after_s: float = 1.0      # a fused track unseen this long is dropped; its id is free again
    min_weight: float = 1e-3       # floor of a sighting's weight (dimensionless)


@dataclass
class Sighting:
    """One camera's view of one robot, field frame, at the camera's capture time."""

    x_mm: float
    y_mm: float
    theta_rad: float
    vx_mm_s: float
    vy_mm_s: float
    omega_rad_s: float
    confidence: float
    weight: float
    stamp_ns: int


@dataclass
class CameraState:
    """The last message of one camera, its robots by fused id."""

    poses: FieldPoses
    sightings: dict[int, Sighting]
    fused_of: dict[int, int]          # the camera's robot id -> the fused id it was given


@dataclass
class Track:
    x_mm: float
    y_mm: float
    theta_rad: float
    stamp_ns: int                     # time of the estimate above
    last_seen_ns: int                 # newest sighting that fed it
    vx_mm_s: float = 0.0
    vy_mm_s: float = 0.0
    omega_rad_s: float = 0.0

    def predicted(self, stamp_ns: int) -> tuple[float, float]:
        dt = (stamp_ns - self.stamp_ns) / NS_PER_S
        return self.x_mm + self.vx_mm_s * dt, self.y_mm + self.vy_mm_s * dt


def inside_distance_mm(outline: np.ndarray | None, x_mm: float, y_mm: float) -> float:
    """Signed distance from a point to a view's outline: > 0 inside; +inf without an outline."""
    if outline is None:
        return math.inf
    return cv2.pointPolygonTest(outline, (float(x_mm), float(y_mm)), True)


def edge_weight(distance_mm: float, margin_mm: float, blend_mm: float) -> float:
    """0 up to margin_mm inside the view's edge, rising linearly to 1 over blend_mm."""
    if math.isinf(distance_mm):
        return 1.0
    return min(1.0, max(0.0, (distance_mm - margin_mm) / blend_mm))


def _outline(poses: FieldPoses) -> np.ndarray | None:
    if len(poses.view_mm) < 3:
        return None
    return np.asarray(poses.view_mm, dtype=np.float32).reshape(-1, 1, 2)


def missing_pose(robot_id: int) -> RobotPose:
    return RobotPose(id=robot_id, x_mm=0.0, y_mm=0.0, theta_rad=0.0, confidence=0.0, missing=True)


@dataclass
class PoseFusion:
    """Merges per-camera FieldPoses into one; keeps the fused tracks between messages."""

    robot_ids: list[int]
    params: FusionParams = field(default_factory=FusionParams)
    cameras: dict[str, CameraState] = field(default_factory=dict)
    tracks: dict[int, Track] = field(default_factory=dict)
    stamp_ns: int = 0                 # the newest capture time seen: every output is at this time
    last_seen_at: dict[int, tuple[float, float]] = field(default_factory=dict)   # id -> where it was last, mm
    unassigned: int = 0               # sightings no robot id was free for
    _views: tuple[list, list] = ([], [])   # the cameras' outlines last joined, and their union

    def seed(self, robot_id: int, x_mm: float, y_mm: float, theta_rad: float, stamp_ns: int) -> None:
        """A robot's known start (thesis 3.3.1), so the first sighting binds its id."""
        if robot_id not in self.robot_ids:
            raise ValueError(f"robot {robot_id} is not tracked (ids: {self.robot_ids})")
        self.tracks[robot_id] = Track(x_mm, y_mm, theta_rad, stamp_ns, stamp_ns)
        self.last_seen_at[robot_id] = (x_mm, y_mm)

    def update(self, poses: FieldPoses, seq: int) -> FieldPoses:
        """Take one camera's message; the fused poses at the newest capture time."""
        self.stamp_ns = max(self.stamp_ns, poses.stamp_ns)
        lost_ns = self.params.lost_after_s * NS_PER_S
        for rid in [r for r, t in self.tracks.items() if self.stamp_ns - t.last_seen_ns > lost_ns]:
            del self.tracks[rid]
        previous = self.cameras.get(poses.cam)
        self.cameras[poses.cam] = self._sightings(poses, previous.fused_of if previous else {})
        fresh = [c for c in self.cameras.values()
                 if self.stamp_ns - c.poses.stamp_ns <= self.params.max_age_s * NS_PER_S and c.poses.valid]
        robots = [self._fuse(rid, [c.sightings[rid] for c in fresh if rid in c.sightings]) for rid in self.robot_ids]
        # The coarsest camera's scale stands for the merged poses, with where it came from.
        coarsest = max((c.poses for c in fresh), key=lambda p: p.mm_per_px, default=None)
        return FieldPoses(
            seq=seq, stamp_ns=self.stamp_ns, cam="+".join(sorted(c.poses.cam for c in fresh))[:64] or poses.cam,
            robots=robots, goal=self._goal([c.poses for c in fresh]), ball=self._ball([c.poses for c in fresh]),
            obstacles=merge_obstacles([c.poses.obstacles for c in fresh]),
            mm_per_px=coarsest.mm_per_px if coarsest else 0.0, valid=bool(fresh),
            scale_source=coarsest.scale_source if coarsest else "none",
            mm_per_px_sigma=coarsest.mm_per_px_sigma if coarsest else 0.0,
            process_ns=poses.process_ns, vision_in_ns=poses.vision_in_ns,
            view_mm=self._views_union([c.poses.view_mm for c in fresh]))

    def _views_union(self, outlines: list[list]) -> list:
        """The fresh cameras' views joined (the planner's field when no size is given)."""
        if outlines != self._views[0]:
            self._views = (outlines, views_union_mm(outlines))
        return self._views[1]

    # --- robots -----------------------------------------------------------------------

    def _sightings(self, poses: FieldPoses, fused_before: dict[int, int]) -> CameraState:
        """The message's robots, each under the fused id association gives it."""
        p = self.params
        seen = [r for r in poses.robots if not r.missing] if poses.valid else []
        t = poses.stamp_ns
        gates = {rid: (track.predicted(t), p.max_speed_mm_s * abs(t - track.last_seen_ns) / NS_PER_S
                       + p.gate_margin_mm) for rid, track in self.tracks.items()}

        def distance(rid: int, r: RobotPose) -> float:
            (px, py), _ = gates[rid]
            return math.hypot(r.x_mm - px, r.y_mm - py)

        assigned: dict[int, int] = {}          # sighting index -> fused id
        for i, r in enumerate(seen):           # the id this camera's track was given before
            rid = fused_before.get(r.id)
            if rid in gates and rid not in assigned.values() and distance(rid, r) <= gates[rid][1]:
                assigned[i] = rid
        pairs = sorted((distance(rid, r), rid, i) for i, r in enumerate(seen) if i not in assigned
                       for rid in gates if rid not in assigned.values() and distance(rid, r) <= gates[rid][1])
        for _, rid, i in pairs:
            if i not in assigned and rid not in assigned.values():
                assigned[i] = rid
        # Sightings no track expects start tracks. A robot whose track was lost (a stall, a
        # spell out of every camera's view) is most likely the sighting nearest to where it
        # was last; an id never seen takes what this camera's id meant before, else the
        # camera's id itself, else the first free one.
        free = [rid for rid in self.robot_ids if rid not in self.tracks]
        pairs = sorted((math.hypot(r.x_mm - self.last_seen_at[rid][0], r.y_mm - self.last_seen_at[rid][1]), rid, i)
                       for i, r in enumerate(seen) if i not in assigned for rid in free if rid in self.last_seen_at)
        for _, rid, i in pairs:
            if i not in assigned and rid not in assigned.values():
                assigned[i] = rid
        for i, r in enumerate(seen):
            if i in assigned:
                continue
            left = [rid for rid in free if rid not in assigned.values()]
            rid = next((c for c in (fused_before.get(r.id), r.id) if c in left), left[0] if left else None)
            if rid is None:
                self.unassigned += 1
                continue
            assigned[i] = rid
        for i, rid in assigned.items():
            if rid not in self.tracks:
                r = seen[i]
                self.tracks[rid] = Track(r.x_mm, r.y_mm, r.theta_rad, t, t, r.vx_mm_s, r.vy_mm_s, r.omega_rad_s)
        outline = _outline(poses)
        sightings = {}
        for i, rid in assigned.items():
            r = seen[i]
            e = edge_weight(inside_distance_mm(outline, r.x_mm, r.y_mm), p.edge_margin_mm, p.blend_mm)
            sightings[rid] = Sighting(r.x_mm, r.y_mm, r.theta_rad, r.vx_mm_s, r.vy_mm_s, r.omega_rad_s,
                                      r.confidence, max(p.min_weight, r.confidence * e), t)
        return CameraState(poses, sightings, {seen[i].id: rid for i, rid in assigned.items()})

    def _fuse(self, rid: int, sightings: list[Sighting]) -> RobotPose:
        """The weighted mean of the sightings, each moved to the output time."""
        if not sightings:
            return missing_pose(rid)
        total = sum(s.weight for s in sightings)
        w = [s.weight / total for s in sightings]   # plain floats: one to three sightings, numpy would cost more
        vx = sum(wi * s.vx_mm_s for wi, s in zip(w, sightings))
        vy = sum(wi * s.vy_mm_s for wi, s in zip(w, sightings))
        omega = sum(wi * s.omega_rad_s for wi, s in zip(w, sightings))
        dt = [(self.stamp_ns - s.stamp_ns) / NS_PER_S for s in sightings]
        x = sum(wi * (s.x_mm + vx * d) for wi, s, d in zip(w, sightings, dt))
        y = sum(wi * (s.y_mm + vy * d) for wi, s, d in zip(w, sightings, dt))
        headings = [s.theta_rad + omega * d for s, d in zip(sightings, dt)]
        theta = wrap_angle(math.atan2(sum(wi * math.sin(h) for wi, h in zip(w, headings)),
                                      sum(wi * math.cos(h) for wi, h in zip(w, headings))))
        confidence = sum(wi * s.confidence for wi, s in zip(w, sightings))
        track = self.tracks.get(rid)
        last_seen = max(s.stamp_ns for s in sightings)
        if track is None:
            track = self.tracks[rid] = Track(x, y, theta, self.stamp_ns, last_seen)
        track.x_mm, track.y_mm, track.theta_rad, track.stamp_ns = x, y, theta, self.stamp_ns
        track.last_seen_ns = max(track.last_seen_ns, last_seen)
        track.vx_mm_s, track.vy_mm_s, track.omega_rad_s = vx, vy, omega
        self.last_seen_at[rid] = (x, y)
        return RobotPose(id=rid, x_mm=x, y_mm=y, theta_rad=theta, confidence=min(1.0, max(0.0, confidence)),
                         vx_mm_s=vx, vy_mm_s=vy, omega_rad_s=omega)

    # --- goal and ball ----------------------------------------------------------------

    def _weighted_disc(self, found: list[tuple[FieldPoses, Goal | Ball]]):
        """(x, y, radius) of one disc several cameras saw: weighted by how far inside each
        camera's view it lies (its radius added to the margin), else the largest."""
        if not found:
            return None
        p = self.params
        weights = [edge_weight(inside_distance_mm(_outline(poses), d.x_mm, d.y_mm), p.edge_margin_mm + d.radius_mm,
                               p.blend_mm) for poses, d in found]
        total = sum(weights)
        if total <= 0:
            d = max((d for _, d in found), key=lambda d: d.radius_mm)
            return d.x_mm, d.y_mm, d.radius_mm
        return tuple(sum(w * getattr(d, a) for w, (_, d) in zip(weights, found)) / total
                     for a in ("x_mm", "y_mm", "radius_mm"))

    def _goal(self, fresh: list[FieldPoses]) -> Goal | None:
        disc = self._weighted_disc([(c, c.goal) for c in fresh if c.goal is not None])
        return None if disc is None else Goal(x_mm=disc[0], y_mm=disc[1], radius_mm=disc[2])

    def _ball(self, fresh: list[FieldPoses]) -> Ball | None:
        disc = self._weighted_disc([(c, c.ball) for c in fresh if c.ball is not None])
        return None if disc is None else Ball(x_mm=disc[0], y_mm=disc[1], radius_mm=disc[2])
