"""The ball among the orange blobs: the goal and the ball share a colour, and are told apart by size.

An orange blob whose area-equivalent radius is at most ``max_radius_mm`` (vision config
``[ball]``, set between the ball's radius and the goal's) is the ball; the largest such
blob is reported, the others stay goal candidates. Off (no ball) when the limit is 0 or
the scale is not known yet.
"""
from __future__ import annotations

import math

from fieldnav.core.messages import Ball


def ball_in_field(blobs, mapping, max_radius_mm: float) -> tuple[list, Ball | None]:
    """(the blobs left for the goal, the ball or None)."""
    if not blobs or max_radius_mm <= 0.0 or mapping is None:
        return blobs, None
    radii = [math.sqrt(b.area / math.pi) * mapping.mm_per_px_at(b.u, b.v) for b in blobs]
    small = [i for i, r in enumerate(radii) if r <= max_radius_mm]
    if not small:
        return blobs, None
    k = max(small, key=lambda i: blobs[i].area)
    x, y = mapping.point_to_field(blobs[k].u, blobs[k].v)
    return [b for i, b in enumerate(blobs) if i != k], Ball(x_mm=x, y_mm=y, radius_mm=radii[k])
