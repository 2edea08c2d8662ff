"""Stage 4, pairing: patch blobs → robots in pixels (thesis 3.3.1).

``pair_patches``: each rear (green) patch with the front (blue) patch in the window
around it; with a known scale the pair's spacing must also match the marker's.
``name_pairs``: each pair takes the nearest id patch lying on its body.
``confidence``: how much a pair looks like the marker.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fieldnav.services.vision.config import MarkerConfig
from fieldnav.services.vision.stages.blobs import Blob


@dataclass
class PatchPair:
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
    spacing_tolerance of the marker's, closest to it first; without, nearest first.
    Each patch is used once."""
    candidates = []
    for ri, r in enumerate(rears):
        nominal_px = None if mapping is None else marker.patch_spacing_mm / mapping.mm_per_px_at(r.u, r.v)
        for fi, f in enumerate(fronts):
            du, dv = f.u - r.u, f.v - r.v
            if abs(du) > half_window_px or abs(dv) > half_window_px:
                continue
            d = math.hypot(du, dv)
            if nominal_px is None:
                candidates.append((d, ri, fi))
            elif abs(d - nominal_px) <= spacing_tolerance * nominal_px:
                candidates.append((abs(d - nominal_px), ri, fi))
    candidates.sort()
    pairs, used_r, used_f = [], set(), set()
    for _, ri, fi in candidates:
        if ri not in used_r and fi not in used_f:
            pairs.append(PatchPair(rears[ri], fronts[fi]))
            used_r.add(ri)
            used_f.add(fi)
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
    if mapping is None:
        a, b = pair.rear.area, pair.front.area
        return min(a, b) / max(a, b)
    s = mapping.mm_per_px_at(*pair.centre)
    expected = math.pi * (marker.patch_radius_mm / s) ** 2
    terms = [min(b.area, expected) / max(b.area, expected) for b in (pair.rear, pair.front)]
    nominal = marker.patch_spacing_mm / s
    terms.append(max(0.0, 1.0 - abs(pair.spacing_px - nominal) / (spacing_tolerance * nominal)))
    return float(min(terms))
