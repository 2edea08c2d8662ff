"""The stages that take a shortcut for the orthographic view (plain floats, comparisons,
fewer places looked at) give the same numbers, bit for bit, as the general code they
stand in for: pair_detections against pairing.confidences and field_mapping.pair_poses,
split_cut against edge_cut.patch_cut on each patch, pair_patches against every rear
tried with every front (also fronts at the longest spacing the tolerance admits, and a
float either side of it), predicted_robot_rects against the Projective path's arrays."""
from __future__ import annotations

import math

import msgspec
import numpy as np

from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.field_mapping import Orthographic, pair_poses
from fieldnav.services.vision.stages.blobs import Blob
from fieldnav.services.vision.stages.candidates import predicted_robot_rects
from fieldnav.services.vision.stages.detections import pair_detections
from fieldnav.services.vision.stages.edge_cut import patch_cut, split_cut
from fieldnav.services.vision.stages.pairing import PatchPair, confidences, pair_patches
from fieldnav.services.vision.tracker import Detection
from helpers import every_rear_with_every_front

CONFIG = load_vision_config()
MARKER = CONFIG.marker
TOLERANCE = CONFIG.search.spacing_tolerance
ID_OF = {"id_3": 3, "pattern 5": 7}


def patch(rng, u: float, v: float, width: int, height: int) -> Blob:
    half = int(rng.integers(1, 9))
    return Blob(int(rng.integers(5, 400)), u, v,
                (max(0, int(u) - half), max(0, int(v) - half), min(width, int(u) + half + 1), min(height, int(v) + half + 1)))


def random_pairs(rng, width: int, height: int) -> list[PatchPair]:
    pairs = []
    for _ in range(int(rng.integers(0, 12))):
        u, v = float(rng.uniform(-2, width + 1)), float(rng.uniform(-2, height + 1))   # some at and past the edge
        theta, spacing = float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(2, 40))
        du, dv = spacing / 2 * math.cos(theta), spacing / 2 * math.sin(theta)
        pairs.append(PatchPair(patch(rng, u - du, v - dv, width, height), patch(rng, u + du, v + dv, width, height),
                               str(rng.choice(["id_3", "pattern 5", "id_9", None]))))
    return pairs


def random_mapping(rng) -> Orthographic:
    width, height = (640, 480) if rng.random() < 0.5 else (int(rng.integers(50, 1400)), int(rng.integers(50, 1000)))
    return Orthographic(width, height, float(rng.uniform(0.5, 8.0)))


def test_pair_detections_are_confidences_and_pair_poses_bit_for_bit():
    rng = np.random.default_rng(12)
    for trial in range(500):
        mapping = random_mapping(rng)
        pairs = random_pairs(rng, mapping.width, mapping.height)
        if rng.random() < 0.1:   # equal areas: confidence's ties
            expected_area = math.pi * (MARKER.patch_radius_mm / mapping.mm_per_px) ** 2
            for p in pairs:
                p.rear.area = p.front.area = max(1, round(expected_area))
        reference = [Detection(x, y, theta, c, ID_OF.get(p.id_name))
                     for p, c, (x, y, theta) in zip(pairs, confidences(pairs, mapping, MARKER, TOLERANCE),
                                                     pair_poses(pairs, mapping) if pairs else [])]
        got = pair_detections(pairs, mapping, MARKER, TOLERANCE, ID_OF)
        assert msgspec.msgpack.encode(got) == msgspec.msgpack.encode(reference), trial


def test_split_cut_is_patch_cut_on_both_patches():
    rng = np.random.default_rng(13)
    for trial in range(500):
        mapping = random_mapping(rng)
        width, height = mapping.width, mapping.height
        pairs = random_pairs(rng, width, height)
        radius = MARKER.patch_radius_mm / mapping.mm_per_px
        cut = [p for p in pairs if patch_cut(p.rear, width, height, radius) or patch_cut(p.front, width, height, radius)]
        whole = [p for p in pairs if not any(p is c for c in cut)]
        got_whole, got_cut = split_cut(pairs, width, height, mapping, MARKER.patch_radius_mm)
        assert [id(p) for p in got_whole] == [id(p) for p in whole], trial
        assert [id(p) for p in got_cut] == [id(p) for p in cut], trial
    # Without a scale the radius is each patch's own (half its longer side).
    pairs = random_pairs(np.random.default_rng(14), 640, 480)
    cut = [p for p in pairs if patch_cut(p.rear, 640, 480, None) or patch_cut(p.front, 640, 480, None)]
    assert [id(p) for p in split_cut(pairs, 640, 480, None, MARKER.patch_radius_mm)[1]] == [id(p) for p in cut]


def index_of(blob: Blob, blobs: list[Blob]) -> int:
    """Its index by identity (equal blobs compare equal)."""
    return next(i for i, b in enumerate(blobs) if b is blob)


def test_pairing_reaches_the_longest_spacing_the_tolerance_admits_and_no_further():
    rng = np.random.default_rng(15)
    for trial in range(400):
        mapping = random_mapping(rng)
        nominal = MARKER.patch_spacing_mm / mapping.mm_per_px
        longest = nominal + TOLERANCE * nominal
        half = float(rng.choice([longest * 0.5, longest, longest * 3.0]))
        rears = [Blob(40, float(rng.uniform(0, 300)), float(rng.uniform(0, 300)), (0, 0, 1, 1), 1)
                 for _ in range(int(rng.integers(1, 12)))]
        fronts = []
        for _ in range(int(rng.integers(1, 12))):
            rear = rears[int(rng.integers(len(rears)))]
            du = float(rng.choice([longest, np.nextafter(longest, 0), np.nextafter(longest, 1e9), longest + 0.999,
                                   rng.uniform(-1.5, 1.5) * longest]))
            dv = 0.0 if rng.random() < 0.5 else float(rng.uniform(-1, 1) * longest)
            fronts.append(Blob(40, rear.u + (du if rng.random() < 0.5 else -du), rear.v + dv, (0, 0, 1, 1), 1))
        pairs = pair_patches(rears, fronts, half, mapping, MARKER, TOLERANCE)
        assert ([(index_of(p.rear, rears), index_of(p.front, fronts)) for p in pairs]
                == every_rear_with_every_front(rears, fronts, half, mapping, MARKER.patch_spacing_mm, TOLERANCE)), trial


class ArraysOnly:
    """An orthographic mapping seen only through its arrays (as a calibrated view is):
    predicted_robot_rects's general path."""

    def __init__(self, mapping: Orthographic):
        self._mapping = mapping
        self.mm_per_px, self.uniform_mm_per_px = mapping.mm_per_px, None

    def to_field(self, uv):
        return self._mapping.to_field(uv)

    def to_image(self, xy):
        return self._mapping.to_image(xy)

    def mm_per_px_at(self, u, v):
        return self._mapping.mm_per_px


def test_predicted_windows_on_plain_floats_are_those_of_the_arrays():
    rng = np.random.default_rng(16)
    for trial in range(300):
        mapping = random_mapping(rng)
        pairs = random_pairs(rng, mapping.width, mapping.height)
        predictions = {}
        for rid in range(1, int(rng.integers(1, 12)) + 1):
            if pairs and rng.random() < 0.6:   # on or near the gate of a pair's centre
                x, y = mapping.point_to_field(*pairs[int(rng.integers(len(pairs)))].centre)
                gate = float(rng.uniform(30, 90))
                x += gate * float(rng.choice([1.0, -1.0, np.nextafter(1.0, 0), np.nextafter(1.0, 2)]))
            else:
                x, y, gate = float(rng.uniform(-900, 900)), float(rng.uniform(-700, 700)), float(rng.uniform(30, 90))
            predictions[rid] = (x, y, 0.0, gate)
        assert (predicted_robot_rects(predictions, pairs, mapping, MARKER.body_radius_mm, mapping.width)
                == predicted_robot_rects(predictions, pairs, ArraysOnly(mapping), MARKER.body_radius_mm,
                                         mapping.width)), trial
