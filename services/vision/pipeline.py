"""The thesis vision pipeline (3.3): find robots, goal and obstacles in one frame.

Per colour (thesis 3.3, fig. 3.6): convert to HSV (OpenCV's HSV stands in for the
thesis's HSI: both separate hue and saturation from brightness, which is what the
segmentation relies on), threshold hue and saturation (and a value floor, so that
near-black pixels with noise-driven hue are rejected), take 8-connected components,
drop those below an area threshold, and take centroids from the moments.

- Robot (3.3.1): a rear (green) patch, and a front (blue) patch within a window
  around it. Centre = midpoint of the two, heading = vector rear → front. When the
  scale is unknown (no calibration, mm_per_px = 0) it is the nominal patch spacing
  divided by the measured spacing, averaged over recent frames. An optional id
  patch beside them names the robot.
- Goal (3.3.2): the largest orange component.
- Obstacles (3.3.3): every red component, with centroid, area-equivalent radius and
  outer contour (simplified to ~1 px).

Pixels become field millimetres through ``field_mapping`` (orthographic by default,
a calibrated homography when the configuration has one).

Two strategies give the same answer:

- ``full_frame``: the straightforward pipeline: HSV of the whole image, one
  ``inRange`` mask per colour, connected components on each (the benchmark's
  baseline).
- ``windowed`` (default): a candidate pass over every f-th pixel of every f-th row
  finds where each colour is; each candidate is then measured at full resolution in
  a window around it: every class's connected components in all of a frame's
  windows in one C call (``window_components``), the pixels' classes from one
  lookup table (``colour_classes``). A window whose object runs off its edge grows until the
  object fits, so thin or partly seen shapes are measured whole. Goal and obstacles
  are re-detected everywhere every frame, so moving ones are never stale. A tracked
  robot that the candidate pass did not find is sought in a window around its
  predicted position (thesis 3.3.1: a circle whose radius follows from top speed).
  The cost follows the area of the coloured things, not the image or the number of
  tracked robots.

The stages are in ``stages/`` (each a function or a small class with plain inputs
and outputs, read top to bottom), the last one in ``field_mapping``; this class only
composes them and keeps what lasts between frames (the tracker, the learned scale,
last frame's finds):

  candidates → windows → components → pairing → rescue → detections → tracker
  (goal and obstacles: → field mapping)
  (full_frame: components over the whole frame → pairing → ...)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fieldnav.core.messages import FieldPoses
from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.config import VisionConfig
from fieldnav.services.vision.field_mapping import FieldOutlines, goal_in_field, mapping_for, obstacles_in_field
from fieldnav.services.vision.floor_model import FloorModel
from fieldnav.services.vision.scale import RobustScale, ScaleEstimate
from fieldnav.services.vision.stages.blob_checks import PATCH_CLASSES, checked
from fieldnav.services.vision.stages.edge_cut import split_cut
from fieldnav.services.vision.stages.highlights import BridgeMemo, join_split_obstacles, recentre_patches
from fieldnav.services.vision.stages.blobs import WINDOW_PAD_PX, Blob, Found, Rect  # noqa: F401 (re-exported)
from fieldnav.services.vision.stages.candidates import (CandidateGrid, coarse_factor, predicted_robot_rects,
                                                        tracked_rects)
from fieldnav.services.vision.stages.components import (WindowComponents, colour_mask,  # noqa: F401 (re-exported)
                                                        full_frame_blobs, min_areas)
from fieldnav.services.vision.id_patterns import PATTERN_CLASSES
from fieldnav.services.vision.stages.identity import pattern_name, read_patterns
from fieldnav.services.vision.stages.detections import pair_detections
from fieldnav.services.vision.stages.pairing import PatchPair, name_pairs, pair_patches
from fieldnav.services.vision.stages.rescue import rescue_washed_out_patches
from fieldnav.services.vision.stages.windows import measure_windows
from fieldnav.services.vision.tracker import RobotTracker
from fieldnav.services.vision.ball import ball_in_field

STRATEGIES = ("windowed", "full_frame")


@dataclass
class PixelReport:
    """What a frame showed, in image pixels, whether or not the scale is known; and
    where the scale came from: "calibration", "given", "patches" (with its estimate)
    or "none"."""

    robots_px: list[tuple[float, float]] = field(default_factory=list)      # whole robots' centres
    edge_cut_px: list[tuple[float, float]] = field(default_factory=list)    # robots cut by the image edge
    goal_px: list[tuple[float, float]] = field(default_factory=list)
    obstacles_px: list[tuple[float, float]] = field(default_factory=list)
    scale_source: str = "none"
    scale: ScaleEstimate | None = None


class VisionPipeline:
    """Frame → FieldPoses. Keeps only the tracker, the learned scale and last frame's
    finds between frames."""

    def __init__(self, config: VisionConfig, robot_ids: list[int] | None = None, strategy: str = "windowed",
                 cam: str = "cam0"):
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}; got {strategy!r}")
        self.strategy = strategy
        self.cam = cam
        self.tracker = RobotTracker(list(robot_ids) if robot_ids is not None else [1], config.tracker)
        self._scale = RobustScale(config.search.scale_average_frames)
        self._floor = FloorModel()
        self.report = PixelReport()            # what the last frame showed, in pixels
        self._previous: Found | None = None    # what the last frame found, for its windows
        self._frames_since_full_pass = 0
        self._all_robots_seen = False          # every tracked robot was in the last frame
        self._candidates = CandidateGrid()
        self._outlines_mm = FieldOutlines()
        self.set_config(config)

    def set_config(self, config: VisionConfig) -> None:
        """Use a new configuration from the next frame on; tracks and learned scale stay."""
        self.config = config
        self.tracker.config = config.tracker
        self._set_classifier()
        self._id_of = {f"id_{p.robot_id}": p.robot_id for p in config.id_patches}
        self._patterns = config.marker.id_pattern
        if self._patterns is not None:
            self._id_of.update({pattern_name(k + 1): rid for k, rid in enumerate(self._patterns.robots)})

    def process(self, image: np.ndarray, stamp_ns: int, seq: int, mm_per_px: float = 0.0,
                latency_s: float = 0.0) -> FieldPoses:
        """One frame captured at stamp_ns. mm_per_px: the orthographic scale if known
        (ignored when the configuration holds a calibration). latency_s: measured time
        from capture until now, added to tracker.predict_latency_s for the prediction.

        With no scale (none given, no calibration, none measured yet) the result has
        valid = False, mm_per_px = 0 and no robot, goal or obstacle: there are no
        millimetres to give. What was seen in pixels is in ``self.report``."""
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an HxWx3 uint8 BGR image, got shape {image.shape} {image.dtype}")
        if image.strides[1:] != (3, 1):
            image = np.ascontiguousarray(image)   # the C kernels read rows of adjacent pixels
        if self._floor.observe(image):
            self._set_classifier()
        height, width = image.shape[:2]
        geometry = self.config.geometry
        calibrated = geometry.homography is not None
        given = mm_per_px if mm_per_px > 0 else None
        reach_px = math.hypot(width - 1, height - 1) / 2.0   # the view's corner from its centre
        mapping = mapping_for(geometry, width, height, given or self._learned_scale(reach_px))
        if self.strategy == "full_frame":
            found = full_frame_blobs(image, self.config.colour_classes(), self._min_area, self.classifier.floor_bgr)
            pairs = None
        else:
            found, pairs = self._detect_windowed(image, mapping, stamp_ns)
        marker = self.config.marker
        patches_found = sum(len(found.of(name)) for name in PATCH_CLASSES)
        found = checked(found, mapping, marker, width, height)
        recentre_patches(image, found, self.classifier, mapping, marker.patch_radius_mm)   # moves blobs in place
        join_split_obstacles(image, found, self.classifier, memo=self._bridges)
        if pairs is None:
            pairs = self._pairs(found, width, mapping)
        elif sum(len(found.of(name)) for name in PATCH_CLASSES) < patches_found:
            # Paired on the way, and the checks dropped patches: keep the pairs whose patches passed.
            kept = {id(b) for name in PATCH_CLASSES for b in found.of(name)}
            pairs = [p for p in pairs if id(p.rear) in kept and id(p.front) in kept]
        pairs, cut = split_cut(pairs, width, height, mapping, marker.patch_radius_mm)

        if not calibrated and given is None:
            self._scale.add([p.spacing_px for p in pairs], marker.patch_spacing_mm)
            unchecked, mapping = mapping is None, mapping_for(geometry, width, height, self._learned_scale(reach_px))
            if unchecked and mapping is not None:   # the first scale: now sizes in mm can be checked
                found = checked(found, mapping, marker, width, height)
        valid = mapping is not None
        if valid:   # patches whose partner a highlight washed out; after the scale, which they do not feed
            pairs = pairs + rescue_washed_out_patches(image, found, pairs + cut, self.classifier, mapping, marker,
                                                      self.config.search.spacing_tolerance)
        source = "calibration" if calibrated else "given" if given is not None else "patches" if valid else "none"
        self.report = PixelReport(robots_px=[p.centre for p in pairs], edge_cut_px=[p.centre for p in cut],
                                  goal_px=[(b.u, b.v) for b in found.of("goal")],
                                  obstacles_px=[(b.u, b.v) for b in found.of("obstacle")],
                                  scale_source=source,
                                  scale=self._scale.settled(reach_px) if source == "patches" else None)
        if not valid:
            pairs, found = [], Found()

        detections = pair_detections(pairs, mapping, marker, self.config.search.spacing_tolerance, self._id_of)
        predict_s = self.config.tracker.predict_latency_s + max(0.0, latency_s)
        robots = self.tracker.update(detections, stamp_ns, predict_s)
        self._all_robots_seen = not any([r.missing for r in robots])
        if not valid:
            return FieldPoses(seq=seq, stamp_ns=stamp_ns, cam=self.cam, robots=robots, mm_per_px=0.0, valid=False,
                              scale_source="none")
        goal_blobs, ball = ball_in_field(found.of("goal"), mapping, self.config.ball_max_radius_mm)
        return FieldPoses(seq=seq, stamp_ns=stamp_ns, cam=self.cam, robots=robots, ball=ball,
                          goal=goal_in_field(goal_blobs, mapping),
                          obstacles=obstacles_in_field(found.of("obstacle"), mapping, self._outlines_mm),
                          mm_per_px=mapping.mm_per_px, valid=True, scale_source=source,
                          mm_per_px_sigma=self.report.scale.sigma_mm_per_px if self.report.scale else 0.0)

    def _learned_scale(self, reach_px: float) -> float | None:
        """mm per px from the patches, once the estimates agree (``scale.py``), else None."""
        e = self._scale.settled(reach_px)
        return None if e is None else e.mm_per_px

    def _set_classifier(self) -> None:
        """The classifier for the configuration's classes and the floor as now known."""
        self.classifier = ColourClassifier(self.config.colour_classes(), self._floor.floor_bgr)
        self._min_area = min_areas(self.config.area, self.classifier.names)
        self._components = WindowComponents(self.classifier, self._min_area)
        self._bridges = BridgeMemo()   # its answers hold for this classifier only

    def _pairs(self, found: Found, width: int, mapping) -> list[PatchPair]:
        """The frame's robots in pixels (pairing stage), named by their id patches."""
        s, marker = self.config.search, self.config.marker
        pairs = pair_patches(found.of("rear_patch"), found.of("front_patch"), s.front_window_frac * width,
                             mapping, marker, s.spacing_tolerance)
        if self.config.id_patches and pairs:
            name_pairs(pairs, [(f"id_{p.robot_id}", found.of(f"id_{p.robot_id}")) for p in self.config.id_patches],
                       mapping, marker)
        if self._patterns is not None and pairs:
            read_patterns(pairs, tuple(found.of(name) for name in PATTERN_CLASSES), self._patterns,
                          marker.patch_spacing_mm, mapping)
        return pairs

    def _detect_windowed(self, image: np.ndarray, mapping, stamp_ns: int) -> tuple[Found, list[PatchPair] | None]:
        """Windows around last frame's finds where that suffices, else the whole-image
        pass. Gives the finds, and their pairs if they were needed on the way (else None)."""
        s = self.config.search
        height, width = image.shape[:2]
        f = coarse_factor(s, self.config.marker, mapping)

        def measured(rects: list[Rect]) -> Found:
            return measure_windows(lambda windows: self._components.measure_reaching(image, windows), rects, width,
                                   height, f)

        previous = self._previous
        # A robot that is missing is searched for in the whole image, every frame.
        if (previous is not None and self._all_robots_seen
                and self._frames_since_full_pass + 1 < s.full_pass_every):
            found = measured(tracked_rects(previous, s.track_pad_px + WINDOW_PAD_PX))
            if all(len(found.of(name)) >= len(blobs) for name, blobs in previous.blobs.items()):
                self._frames_since_full_pass += 1
                self._previous = found
                return found, None
        rects = self._candidates.rects(self.classifier, image, f)
        found = measured(rects)
        pairs = None
        # Tracked robots the candidate pass did not find: search around the prediction.
        predictions = self.tracker.predictions(stamp_ns) if mapping is not None else None
        if predictions:
            pairs = self._pairs(found, width, mapping)
            missed = predicted_robot_rects(predictions, pairs, mapping, self.config.marker.body_radius_mm, width)
            if missed:
                found, pairs = measured(rects + missed), None
        self._frames_since_full_pass = 0
        self._previous = found
        return found, pairs
