"""Stage 4, pairing: patch blobs → robots in pixels (thesis 3.3.1).

``pair_patches``: each rear (green) patch with the front (blue) patch in the window
around it; with a known scale the pair's spacing must also match the marker's.
``name_pairs``: each pair takes the nearest id patch lying on its body.
``confidence``: how much a pair looks like the marker.
"""
from __future__ import annotations

import bisect
import math

import msgspec

from fieldnav.services.vision.config import MarkerConfig
from fieldnav.services.vision.stages.blobs import Blob


class PatchPair(msgspec.Struct, gc=False):
    """A robot in pixels: rear and front patch centroids, and its id patch if any."""

    rear: Blob
    front: Blob
    id_name: str | None = None

    @property
    def spacing_px(self) -> float:
        return math.hypot(self.front.u - self.rear.u, self.front.v - self.rear.v)

    @property
    def centre(self) -> tuple[float, float]:
        return (self.rear.u + self.front.u) / 2.0, (self.rear.v + self.front.v) / 2.0


def pair_patches(rears: list[Blob], fronts: list[Blob], half_window_px: float, mapping,
                 marker: MarkerConfig, spacing_tolerance: float) -> list[PatchPair]:
    """Pairs of a rear and a front patch at most half_window_px apart along u and v;
    with a mapping (the scale known), only those whose spacing is within
    spacing_tolerance of the marker's, closest to it first; without, nearest first
    (ties: lower rear, then front index first). Each patch is used once.

    Plain floats, not numpy: numpy's cost per call exceeds a robot's pairs. The fronts
    are sorted by u, so each rear looks only at those within reach along u: the
    window, or with a mapping the longest spacing the tolerance admits if that is
    shorter (a pixel more each side, where the exact test decides): a team's patches
    cost little more than one robot's."""
    if not rears or not fronts:
        return []
    # (u, index, v) sorted: by u, ties in index order (a stable sort by u).
    by_u = sorted([(b.u, f, b.v) for f, b in enumerate(fronts)])
    front_us = [u for u, _, _ in by_u]
    uniform = None if mapping is None else mapping.uniform_mm_per_px
    spacing_mm = marker.patch_spacing_mm
    reach = half_window_px + 1.0
    if uniform is not None:   # the nominal spacing in px, the same for every rear
        nominal_px = spacing_mm / uniform
        limit = spacing_tolerance * nominal_px
        reach = min(half_window_px, nominal_px + limit) + 1.0
    hypot = math.hypot
    candidates = []   # (key, rear index, front index): sorted, the order pairs are made in
    for r, rear in enumerate(rears):
        ru, rv = rear.u, rear.v
        if mapping is not None and uniform is None:
            nominal_px = spacing_mm / mapping.mm_per_px_at(ru, rv)
            limit = spacing_tolerance * nominal_px
            reach = min(half_window_px, nominal_px + limit) + 1.0
        for fu, f, fv in by_u[bisect.bisect_left(front_us, ru - reach):bisect.bisect_right(front_us, ru + reach)]:
            du, dv = fu - ru, fv - rv
            if abs(du) > half_window_px or abs(dv) > half_window_px:
                continue
            key = hypot(du, dv)
            if mapping is not None:
                key = abs(key - nominal_px)
                if not key <= limit:
                    continue
            candidates.append((key, r, f))
    if len(candidates) > 1:
        candidates.sort()
    pairs, used_r, used_f = [], set(), set()
    for _, r, f in candidates:
        if r not in used_r and f not in used_f:
            pairs.append(PatchPair(rears[r], fronts[f]))
            used_r.add(r)
            used_f.add(f)
    return pairs


def name_pairs(pairs: list[PatchPair], id_blobs: list[tuple[str, list[Blob]]], mapping,
               marker: MarkerConfig) -> None:
    """Sets each pair's id_name: per id class in order, each of its blobs names the
    nearest pair whose body it lies on (within the body radius; without a mapping,
    2.5 patch spacings) unless that pair is named already."""
    for name, blobs in id_blobs:
        for blob in blobs:
            best, best_d = None, math.inf
            for p in pairs:
                cu, cv = p.centre
                reach = marker.body_radius_mm / mapping.mm_per_px_at(cu, cv) if mapping else 2.5 * p.spacing_px
                d = math.hypot(blob.u - cu, blob.v - cv)
                if d < reach and d < best_d:
                    best, best_d = p, d
            if best is not None and best.id_name is None:
                best.id_name = name


def confidence(pair: PatchPair, mapping, marker: MarkerConfig, spacing_tolerance: float) -> float:
    """How much the pair looks like the marker, 0-1: each patch's area against the
    painted patch's, and the spacing against the nominal one (the worst term).
    With the scale unknown (mapping None), the two patches' areas against each other."""
    return confidences([pair], mapping, marker, spacing_tolerance)[0]


def confidences(pairs: list[PatchPair], mapping, marker: MarkerConfig, spacing_tolerance: float) -> list[float]:
    """confidence of every pair (plain floats: numpy's cost per call exceeds a team's)."""
    if mapping is None:
        return [min(p.rear.area, p.front.area) / max(p.rear.area, p.front.area) for p in pairs]
    radius_mm, spacing_mm, uniform = marker.patch_radius_mm, marker.patch_spacing_mm, mapping.uniform_mm_per_px
    if uniform is not None:   # the painted patch's area and spacing in px, the same for every pair
        expected, nominal = math.pi * (radius_mm / uniform) ** 2, spacing_mm / uniform
    out = []
    for p in pairs:
        if uniform is None:
            scale = mapping.mm_per_px_at(*p.centre)
            expected, nominal = math.pi * (radius_mm / scale) ** 2, spacing_mm / scale
        rear, front = float(p.rear.area), float(p.front.area)
        out.append(min(min(rear, expected) / max(rear, expected),
                       min(front, expected) / max(front, expected),
                       max(0.0, 1.0 - abs(p.spacing_px - nominal) / (spacing_tolerance * nominal))))
    return out
