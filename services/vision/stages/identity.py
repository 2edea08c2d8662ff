"""Stage 4b, identity: each robot's id pattern (id_patterns.py) → its id.

Every dot blob of the two pattern colours is placed in each pair's own frame: mm
ahead along rear → front and to the left of that, from the pair's centre, with the
pair's own patch spacing as the scale (so it reads before the scale is learned,
and where a calibrated view's scale varies across the image). A dot within the dot
radius of a slot's place, along both axes, fills that slot. A pair whose four slots
hold exactly one dot each reads its pattern; any other pair is left unnamed, and
the tracker names it by association (a hidden or washed-out dot never reads as
another robot's pattern). All pairs and dots at once, in numpy.
"""
from __future__ import annotations

import numpy as np

from fieldnav.services.vision.id_patterns import SLOT_SIGNS, IdPatterns
from fieldnav.services.vision.stages.blobs import Blob
from fieldnav.services.vision.stages.pairing import PatchPair


def pattern_name(pattern: int) -> str:
    """The id_name a pair that wears the pattern is given."""
    return f"pattern {pattern}"


def read_patterns(pairs: list[PatchPair], dots: tuple[list[Blob], list[Blob]], patterns: IdPatterns,
                  spacing_mm: float, mapping) -> list[int | None]:
    """The pattern (1 … 16) each pair wears, None where it cannot be read; names those
    pairs (id_name = pattern_name). dots: the blobs of colour 0 and of colour 1.
    mapping: pixels → field mm, or None (then the image is taken as a view from above,
    v pointing down the field's y axis)."""
    n, m = len(pairs), len(dots[0]) + len(dots[1])
    if not n or not m:
        return [None] * n
    points = np.array([(b.u, b.v) for p in pairs for b in (p.rear, p.front)]
                      + [(b.u, b.v) for b in dots[0] + dots[1]], dtype=float)
    points = mapping.to_field(points) if mapping is not None else points * (1.0, -1.0)
    rear, front = points[0:2 * n:2], points[1:2 * n:2]
    colour = np.zeros(m, np.int64)
    colour[len(dots[0]):] = 1
    axis = front - rear                                              # pair × 2, along the heading
    length = np.hypot(axis[:, 0], axis[:, 1])
    to_mm = spacing_mm / length                                      # per pair: its own scale
    hx, hy = axis[:, 0] / length, axis[:, 1] / length               # the unit vector ahead
    centre = (rear + front) / 2.0
    ox = points[None, 2 * n:, 0] - centre[:, 0:1]                    # pair × dot
    oy = points[None, 2 * n:, 1] - centre[:, 1:2]
    ahead = (ox * hx[:, None] + oy * hy[:, None]) * to_mm[:, None]   # mm ahead of the pair's centre
    left = (oy * hx[:, None] - ox * hy[:, None]) * to_mm[:, None]    # mm to its left
    r = patterns.radius_mm
    near = (np.abs(np.abs(ahead) - patterns.forward_mm) <= r) & (np.abs(np.abs(left) - patterns.side_mm) <= r)
    slot = np.where(ahead > 0, 0, 2) + np.where(left > 0, 0, 1)   # the order of SLOT_SIGNS
    p, d = np.nonzero(near)
    cell = p * len(SLOT_SIGNS) + slot[p, d]
    filled = np.bincount(cell, minlength=n * len(SLOT_SIGNS)).reshape(n, len(SLOT_SIGNS))
    code = np.bincount(p, weights=colour[d] << slot[p, d], minlength=n)
    read = (filled == 1).all(axis=1)
    out: list[int | None] = [None] * n
    for k in np.flatnonzero(read).tolist():
        out[k] = int(code[k]) + 1
        pairs[k].id_name = pattern_name(out[k])
    return out
