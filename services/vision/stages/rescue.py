"""Stage 5, rescue: a robot one of whose patches a specular spot washed out (issue
#15: over 1000 frames of every held-out effect at once, seven robots missed).

A spot on a small patch (4-4.5 mm/px: a radius of 6 px) can push nearly all of it
below the saturation its class needs, or leave only a broken ring of it, each piece
smaller than a patch: no blob is left, and pairing (stage 4) leaves the other patch
alone. For each rear or front patch that no pair holds,
``rescue_washed_out_patches`` looks at the patch spacing around it for what is left
of its partner, in a window reaching the spacing and WINDOW_REACH patch radii round
the lonely patch: pixels of the partner's class, highlights (``highlights``: bright
and washed out) and washed-out pixels of that class's hue (brighter than its own
pixels there and than the floor; with none of its own in the window, there is
nothing to rescue). Their
8-connected components are candidates; one is taken for the partner when it looks
like a patch:

- its area is MIN_AREA_FRACTION to MAX_AREA_FRACTION of the painted patch's,
- it fills at least MIN_FILL of its bounding ellipse (a white line does not),
- it does not reach the window's edge (a bluish floor, a line running on),
- at least MIN_HUE_PIXELS of it carry the class's hue (a spot on the dark body or
  the floor is white, not green or blue),
- its centre, re-measured as ``highlights.recentre`` does for a bitten patch, lies
  within the pairing's spacing tolerance of the nominal spacing,
- no blob of its class lies within a patch radius of it (that one was pairing's to
  take),
- and it is not cut by the image edge (``edge_cut``).

The nearest to the nominal spacing wins. Nothing happens, at the cost of one set of
ids, when every patch is paired: the usual frame. Rescued pairs give poses but
are kept out of the learned scale (the caller adds them after it) and get no id
patch's name.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from fieldnav.services.vision.colour_classes import ColourClassifier, hue_accepts
from fieldnav.services.vision.config import MarkerConfig
from fieldnav.services.vision.stages.blobs import Blob, Found
from fieldnav.services.vision.stages.edge_cut import patch_cut
from fieldnav.services.vision.stages.highlights import highlight_pixels, recentre, washed_out_pixels
from fieldnav.services.vision.stages.pairing import PatchPair

WINDOW_REACH = 2.5          # × patch radius beyond the spacing: the window searched round a lonely patch
MIN_AREA_FRACTION = 0.35    # of the painted patch's area (px): a washed-out patch may shrink this far
MAX_AREA_FRACTION = 1.8     # blur and the spot's halo spread it up to this
MIN_FILL = 0.5              # area / (π/4 · bounding box w · h)
MIN_HUE_PIXELS = 3          # pixels of the class or, washed out, of its hue
REAR, FRONT = "rear_patch", "front_patch"


def _candidate(image: np.ndarray, other: Blob, same: list[Blob], classifier: ColourClassifier, name: str,
               spacing_px: float, radius_px: float, tolerance: float) -> Blob | None:
    """The washed-out patch of class name at the spacing round the other patch, if one
    fits (see the module's text); same: that class's blobs."""
    height, width = image.shape[:2]
    reach = spacing_px + WINDOW_REACH * radius_px
    u0, v0 = max(0, int(math.floor(other.u - reach))), max(0, int(math.floor(other.v - reach)))
    u1, v1 = min(width, int(math.ceil(other.u + reach)) + 1), min(height, int(math.ceil(other.v + reach)) + 1)
    if u0 >= u1 or v0 >= v1:
        return None
    window = np.ascontiguousarray(image[v0:v1, u0:u1])
    threshold = classifier.thresholds[classifier.names.index(name)]
    bits = classifier.classify(window)
    ours = (bits & classifier.bit[name]) > 0
    if not ours.any():   # nothing of the class's colour left: a white spot is no patch of it
        return None
    hsv = cv2.cvtColor(window, cv2.COLOR_BGR2HSV)
    # Washed out: of the class's hue, brighter than its own pixels here and than the floor
    # (light added to them; a floor whose hue comes near the class's is no brighter than itself).
    level = float(np.median(hsv[:, :, 2][ours]))
    if classifier.floor_bgr is not None:
        level = max(level, float(max(classifier.floor_bgr)))
    washed = (washed_out_pixels(window, hsv, bits, level, threshold.sat_min, classifier.floor_bgr)
              & hue_accepts(threshold, hsv[:, :, 0]))
    hued = ours | washed
    member = hued | highlight_pixels(window, threshold.sat_min, classifier.floor_bgr)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(member.astype(np.uint8), connectivity=8)
    expected = math.pi * radius_px * radius_px
    best, best_off = None, math.inf
    for k in range(1, n):
        x, y, w, h, area = (int(s) for s in stats[k])
        if not MIN_AREA_FRACTION * expected <= area <= MAX_AREA_FRACTION * expected:
            continue
        if area / (math.pi / 4.0 * w * h) < MIN_FILL:
            continue
        # Reaching the window's edge (not the image's), it is part of something larger.
        if (x == 0 and u0 > 0) or (y == 0 and v0 > 0) or (x + w == u1 - u0 and u1 < width) or \
                (y + h == v1 - v0 and v1 < height):
            continue
        one = labels[y:y + h, x:x + w] == k
        if int((one & hued[y:y + h, x:x + w]).sum()) < MIN_HUE_PIXELS:
            continue
        vv, uu = np.nonzero(one)
        blob = Blob(area, float(uu.mean()) + u0 + x, float(vv.mean()) + v0 + y,
                    (u0 + x, v0 + y, u0 + x + w, v0 + y + h))
        recentre(image, blob, classifier, name, radius_px)
        off = abs(math.hypot(blob.u - other.u, blob.v - other.v) - spacing_px)
        if off > tolerance * spacing_px or off >= best_off:
            continue
        if any(math.hypot(b.u - blob.u, b.v - blob.v) < radius_px for b in same):
            continue
        if patch_cut(blob, width, height, radius_px):
            continue
        best, best_off = blob, off
    return best


def rescue_washed_out_patches(image: np.ndarray, found: Found, pairs: list[PatchPair], classifier: ColourClassifier,
                              mapping, marker: MarkerConfig, spacing_tolerance: float) -> list[PatchPair]:
    """New pairs for the patches that no pair holds, whose partner a highlight washed
    out (see the module's text). pairs: every pair of the frame, whole or cut."""
    rears, fronts = found.of(REAR), found.of(FRONT)
    paired_rears, paired_fronts = {id(p.rear) for p in pairs}, {id(p.front) for p in pairs}
    lonely = ([(b, FRONT) for b in rears if id(b) not in paired_rears]
              + [(b, REAR) for b in fronts if id(b) not in paired_fronts])
    if not lonely:
        return []
    height, width = image.shape[:2]
    taken = {REAR: list(rears), FRONT: list(fronts)}   # a rescued partner is no one else's
    rescued = []
    for patch, wanted in lonely:
        if patch_cut(patch, width, height, None):
            continue
        scale = mapping.mm_per_px_at(patch.u, patch.v)
        partner = _candidate(image, patch, taken[wanted], classifier, wanted, marker.patch_spacing_mm / scale,
                             marker.patch_radius_mm / scale, spacing_tolerance)
        if partner is not None:
            taken[wanted].append(partner)
            rescued.append(PatchPair(partner, patch) if wanted == REAR else PatchPair(patch, partner))
    return rescued
