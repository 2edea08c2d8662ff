"""Robots cut by the image edge: flagged, given no pose, and kept out of the scale.

A patch the border cuts has its centroid pulled inwards (issue #15: 9 mm off, and a
scale of 3.78 instead of 3.0 mm/px from one such robot). A pair is cut when either
patch's blob reaches the image border, or its disc (centroid ± the patch radius)
comes within EDGE_MARGIN_PX of it. The patch radius is the painted one when the
scale is known, else half the blob's longer side.
"""
from __future__ import annotations

from fieldnav.services.vision.stages.blobs import Blob
from fieldnav.services.vision.stages.pairing import PatchPair

EDGE_MARGIN_PX = 2.0     # blur spreads a patch this far past its disc


def patch_cut(b: Blob, width: int, height: int, radius_px: float | None) -> bool:
    u0, v0, u1, v1 = b.rect
    if u0 <= 0 or v0 <= 0 or u1 >= width or v1 >= height:
        return True
    r = radius_px if radius_px is not None else max(u1 - u0, v1 - v0) / 2.0
    reach = r + EDGE_MARGIN_PX
    return b.u - reach < -0.5 or b.v - reach < -0.5 or b.u + reach > width - 0.5 or b.v + reach > height - 0.5


def split_cut(pairs: list[PatchPair], width: int, height: int, mapping,
              patch_radius_mm: float) -> tuple[list[PatchPair], list[PatchPair]]:
    """(whole pairs, pairs cut by the image edge)."""
    whole, cut = [], []
    uniform = None if mapping is None else mapping.uniform_mm_per_px
    if uniform is not None:
        # patch_cut's test on both patches, inline (it runs per robot and frame), with
        # the radius the same for every patch.
        reach = patch_radius_mm / uniform + EDGE_MARGIN_PX
        right, bottom = width - 0.5, height - 0.5
        for p in pairs:
            rear, front = p.rear, p.front
            ru0, rv0, ru1, rv1 = rear.rect
            fu0, fv0, fu1, fv1 = front.rect
            (cut if (ru0 <= 0 or rv0 <= 0 or ru1 >= width or rv1 >= height
                     or rear.u - reach < -0.5 or rear.v - reach < -0.5 or rear.u + reach > right
                     or rear.v + reach > bottom
                     or fu0 <= 0 or fv0 <= 0 or fu1 >= width or fv1 >= height
                     or front.u - reach < -0.5 or front.v - reach < -0.5 or front.u + reach > right
                     or front.v + reach > bottom) else whole).append(p)
        return whole, cut
    scale_at = None if mapping is None else mapping.mm_per_px_at
    for p in pairs:
        radius = None if scale_at is None else patch_radius_mm / scale_at(*p.centre)
        (cut if patch_cut(p.rear, width, height, radius) or patch_cut(p.front, width, height, radius)
         else whole).append(p)
    return whole, cut
