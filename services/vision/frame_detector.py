"""Vision's work on one frame around the pipeline, pure (clocks passed in).

Shared by the vision service (frames it receives over the bus) and a capture process
that runs vision inline (frames it captures or renders itself, docs/latency.md), so
that both give the same poses for the same pixels. Around ``VisionPipeline.process``
it binds the robots to their start poses at the first frame (thesis 3.3.1: the first
frame tells which patch pair is which robot), feeds the tracker's prediction the
latency measured so far, and stamps the poses with when the frame was in hand and
when they were done, for the loop's per-hop latency.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from fieldnav.core.messages import FieldPoses
from fieldnav.services.vision.pipeline import VisionPipeline

StartPose = tuple[int, float, float, float]   # robot id, x_mm, y_mm, theta_rad


class FrameDetector:
    """Frame pixels and their stamps → FieldPoses; keeps the pipeline and the last
    frame's processing time (part of the latency the tracker predicts over)."""

    def __init__(self, pipeline: VisionPipeline, starts: list[StartPose] = (),
                 clock_ns: Callable[[], int] = time.time_ns, perf_ns: Callable[[], int] = time.perf_counter_ns):
        self.pipeline = pipeline
        self._starts = list(starts)    # seeded at the first frame, with its stamp
        self._clock_ns = clock_ns      # wall clock, the frames' stamps' clock
        self._perf_ns = perf_ns        # for the processing time
        self.last_process_s = 0.0

    def detect(self, image: np.ndarray, *, stamp_ns: int, seq: int, cam: str, mm_per_px: float,
               received_ns: int) -> FieldPoses:
        """The poses in one frame captured at stamp_ns and in hand at received_ns (wall
        clock). Raises what the pipeline raises; the caller reports it downstream."""
        for rid, x_mm, y_mm, theta_rad in self._starts:
            self.pipeline.tracker.seed(rid, x_mm, y_mm, theta_rad, stamp_ns=stamp_ns)
        self._starts = []
        started = self._perf_ns()
        latency_s = 0.0
        if self.pipeline.config.tracker.predict_latency_s > 0:
            latency_s = (self._clock_ns() - stamp_ns) / 1e9 + self.last_process_s
        result = self.pipeline.process(image, stamp_ns=stamp_ns, seq=seq, mm_per_px=mm_per_px,
                                       latency_s=latency_s)
        result.cam = cam
        result.process_ns = self._perf_ns() - started
        self.last_process_s = result.process_ns / 1e9
        result.vision_in_ns = received_ns
        result.published_ns = self._clock_ns()
        return result
