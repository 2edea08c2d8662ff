"""Stage 6, detections: the frame's robots (patch pairs) → the tracker's detections
in field millimetres: pose (``field_mapping.pair_poses``: centre = midpoint of the
mapped patches, heading = rear → front, thesis 3.3.1), confidence
(``pairing.confidences``) and the robot id its id patch or pattern names.

Where the scale is the same everywhere (the orthographic camera) this is one loop
over the pairs on plain floats, the same arithmetic as those two functions (and
``Orthographic.to_field``'s), so the same numbers bit for bit: a team's robots cost
a few operations each instead of a pass per stage and an array. Elsewhere (a
calibrated view) it composes the two functions.
"""
from __future__ import annotations

import math

from fieldnav.services.vision.config import MarkerConfig
from fieldnav.services.vision.field_mapping import Orthographic, pair_poses
from fieldnav.services.vision.stages.pairing import PatchPair, confidences
from fieldnav.services.vision.tracker import Detection


def pair_detections(pairs: list[PatchPair], mapping, marker: MarkerConfig, spacing_tolerance: float,
                    id_of: dict[str, int]) -> list[Detection]:
    """One Detection per pair, in order; id_of: id_name → robot id (a pair whose name
    is not in it, or that has none, gets robot_id None)."""
    if not pairs:
        return []
    if not isinstance(mapping, Orthographic):
        return [Detection(x, y, theta, c, id_of.get(p.id_name))
                for p, c, (x, y, theta) in zip(pairs, confidences(pairs, mapping, marker, spacing_tolerance),
                                                pair_poses(pairs, mapping))]
    # confidences' painted area and spacing in px; to_field's centre and scale (y flipped).
    s = mapping.mm_per_px
    expected = math.pi * (marker.patch_radius_mm / s) ** 2
    nominal = marker.patch_spacing_mm / s
    spread = spacing_tolerance * nominal
    centre_u, centre_v = mapping.centre_px
    flip = -s
    hypot, atan2 = math.hypot, math.atan2
    out = []
    for p in pairs:
        rear, front = p.rear, p.front
        ru, rv, fu, fv = rear.u, rear.v, front.u, front.v
        # confidence's min(min(a, e) / max(a, e) per patch, the spacing's term) with
        # comparisons for the builtins' calls (the same value: min keeps the first least).
        ra, fa = rear.area, front.area
        sure = ra / expected if ra < expected else expected / ra
        term = fa / expected if fa < expected else expected / fa
        if term < sure:
            sure = term
        term = 1.0 - abs(hypot(fu - ru, fv - rv) - nominal) / spread
        if term < sure:
            sure = term if term > 0.0 else 0.0
        rx, ry, fx, fy = (ru - centre_u) * s, (rv - centre_v) * flip, (fu - centre_u) * s, (fv - centre_v) * flip
        out.append(Detection((rx + fx) / 2.0, (ry + fy) / 2.0, atan2(fy - ry, fx - rx), sure, id_of.get(p.id_name)))
    return out
