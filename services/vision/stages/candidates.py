"""Stage 1, candidates: where to look. Rectangles (full-image pixels, not yet clipped
to the image) around what may be an object, from three sources:

- ``CandidateGrid.rects`` (``candidate_rects`` for one frame): the whole-image pass
  on a sparse grid (every f-th pixel of every f-th row, ``coarse_factor``), one
  rectangle per region of any class (the regions in C: candidate_regions.c);
- ``tracked_rects``: around each blob found in the last frame;
- ``predicted_robot_rects``: around tracked robots' predicted positions that no
  pair found this frame lies near (thesis 3.3.1: a circle whose radius follows
  from top speed).
"""
from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

from fieldnav._vision_kernels import ffi, lib
from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.config import MarkerConfig, SearchConfig
from fieldnav.services.vision.field_mapping import Orthographic
from fieldnav.services.vision.stages.blobs import WINDOW_PAD_PX, Found, Rect
from fieldnav.services.vision.stages.pairing import PatchPair
from fieldnav.services.vision.window_components import classify_grid


def coarse_factor(search: SearchConfig, marker: MarkerConfig, mapping) -> int:
    """The candidate grid's step f: as coarse as the configuration allows while a
    patch (and an id pattern's dot) still covers a grid pixel (mapping None: the
    scale is not known yet)."""
    if mapping is None:
        return min(search.coarse_factor, search.coarse_factor_unknown_scale)
    smallest_mm = marker.patch_radius_mm if marker.id_pattern is None else min(marker.patch_radius_mm,
                                                                                 marker.id_pattern.radius_mm)
    patch_radius_px = smallest_mm / mapping.mm_per_px
    return max(1, min(search.coarse_factor, int(patch_radius_px / search.coarse_min_patch_radius_px)))


ROUNDING_MARGIN_MM = 1.0   # predicted_robot_rects: widens the search along x far beyond any rounding
INITIAL_RECTS = 64         # rectangles there is room for at first; a frame with more makes room


class CandidateGrid:
    """The candidate pass, with room for its rectangles kept between frames (its
    answer is a pure function of the frame)."""

    def __init__(self) -> None:
        self._rects = np.empty((INITIAL_RECTS, 4), np.int32)

    def rects(self, classifier: ColourClassifier, image: np.ndarray, f: int) -> list[Rect]:
        """One rectangle per region of grid pixels of any class (regions less than two
        grid steps apart taken as one: a robot's patches and dots, whose padded
        rectangles would overlap and be merged anyway), padded to hold everything of the
        object that the grid pixels between them may have missed."""
        offset = f // 2
        # Candidate pass on a sparse grid: pixel j·f + f//2 of each row and column
        # (a strided view, read in place through the colour table's summary).
        bits = classify_grid(classifier, image, offset, f)
        rows, cols = bits.shape
        # The regions of the grid grown by one pixel (nearby regions join: one rectangle
        # for a robot, not one per patch and dot, makes a team cheap), each box taken
        # back in by that pixel except at the grid's border where it could not grow;
        # sparse pixel j is full pixel offset + j·f, and the object may reach up to f - 1
        # pixels beyond the outermost sparse pixels that saw it (candidate_regions.c).
        pad = f + WINDOW_PAD_PX
        while True:
            n = lib.candidate_regions(ffi.from_buffer("uint8_t[]", bits), cols, rows, f, offset, pad,
                                      ffi.from_buffer("int32_t[]", self._rects), len(self._rects))
            if n < 0:
                raise MemoryError(f"candidate_regions: no scratch memory for a {cols}x{rows} grid")
            if n <= len(self._rects):
                return list(map(tuple, self._rects[:n].tolist()))
            self._rects = np.empty((n, 4), np.int32)


def candidate_rects(classifier: ColourClassifier, image: np.ndarray, f: int) -> list[Rect]:
    """CandidateGrid.rects for a single frame."""
    return CandidateGrid().rects(classifier, image, f)


def tracked_rects(previous: Found, pad_px: int) -> list[Rect]:
    """Each blob of the last frame's finds, pad_px larger on every side."""
    return [(b.rect[0] - pad_px, b.rect[1] - pad_px, b.rect[2] + pad_px, b.rect[3] + pad_px)
            for blobs in previous.blobs.values() for b in blobs]


def predicted_robot_rects(predictions: dict[int, tuple[float, float, float, float]], pairs: list[PatchPair],
                          mapping, body_radius_mm: float, width: int) -> list[Rect]:
    """Squares around each prediction (x_mm, y_mm, theta, gate_mm) with no pair's
    centre inside its gate, reaching the gate plus a robot's body (at most the image
    width)."""
    # The pairs' centres sorted along x: each prediction tests only those within its
    # gate along x (widened by ROUNDING_MARGIN_MM, so that rounding at the bounds cannot
    # leave out a centre that the exact test keeps): a team costs ~linear, not N².
    # (A centre off the field's plane, not finite, is near no prediction.)
    if isinstance(mapping, Orthographic):   # to_field's arithmetic on plain floats (finite pixels stay finite)
        s, (centre_u, centre_v) = mapping.mm_per_px, mapping.centre_px
        flip = -s
        centres = sorted([(((p.rear.u + p.front.u) / 2.0 - centre_u) * s,
                           ((p.rear.v + p.front.v) / 2.0 - centre_v) * flip) for p in pairs])
    else:
        in_field = mapping.to_field(np.array([c for p in pairs for c in p.centre])).tolist() if pairs else []
        centres = sorted(c for c in in_field if math.isfinite(c[0]) and math.isfinite(c[1]))
    xs = [cx for cx, _ in centres]
    rects = []
    for x, y, _, gate_mm in predictions.values():
        gate_sq = gate_mm * gate_mm
        near = False
        for cx, cy in centres[bisect_left(xs, x - gate_mm - ROUNDING_MARGIN_MM):
                              bisect_right(xs, x + gate_mm + ROUNDING_MARGIN_MM)]:
            if (cx - x) * (cx - x) + (cy - y) * (cy - y) <= gate_sq:
                near = True
                break
        if near:
            continue
        (u, v), = mapping.to_image(np.array([[x, y]]))
        if not (math.isfinite(u) and math.isfinite(v)):
            continue
        reach = int(math.ceil((gate_mm + body_radius_mm) / mapping.mm_per_px_at(u, v)))
        reach = min(reach, width)
        rects.append((int(u) - reach, int(v) - reach, int(u) + reach + 1, int(v) + reach + 1))
    return rects
