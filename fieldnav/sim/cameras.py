"""Several cameras in the lockstep runner: one renderer, vision and calibration per
camera of a scene's ``[[cameras]]``, merged by the fusion service's own step.

The live system runs a field-emu, a vision and a fusion process for this
(deploy/two-cameras.toml); here the same pure parts run in one process: each
camera's ``Renderer`` view draws what moved, each camera's ``VisionPipeline`` sees
its frame through that camera's calibration (the emulated camera's exact homography,
as in deploy/configs/two-cameras-cam*.toml) and reports its view's outline, and
``PoseFusion`` merges them. The cameras capture together on the runner's clock, so
latency compensation has nothing to move; what fusion does at the seams (weights,
identities, obstacles) is the live service's. Vision runs inline (not on the second
core): the frames of several cameras are not what the pipelined worker takes.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from fieldnav.core.messages import FieldPoses
from fieldnav.core.scene import Scene
from fieldnav.runfolder.mosaic import mosaic
from fieldnav.services.field_emu.render import FramePatches, Renderer
from fieldnav.services.fusion.merge import PoseFusion
from fieldnav.services.vision.config import Geometry, VisionConfig
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.view import view_outline_mm


def exact_calibration(renderer: Renderer) -> Geometry:
    """The homography pixel → field mm of an emulated orthographic camera's view:
    x = (u - u_0)·s, y = (v_0 - v)·s, (u_0, v_0) the pixel under the field origin."""
    s = renderer.mm_per_px
    u0, v0 = renderer.to_pixel(0.0, 0.0)
    return Geometry(homography=((s, 0.0, -u0 * s), (0.0, -s, v0 * s), (0.0, 0.0, 1.0)))


class SeveralCameras:
    """Draws every camera's frame, as Renderer does one (draw_moving, compose)."""

    def __init__(self, scene: Scene, marker, seed: int) -> None:
        self.scene = scene
        # Each camera its own noise, as each field-emu of a topology has its own seed.
        self.renderers = {view.name: Renderer(scene, marker, seed=seed + i, view=view)
                          for i, view in enumerate(scene.cameras)}

    def draw_moving(self, robots, t_s: float, ball=None) -> dict[str, FramePatches]:
        robots = list(robots)
        return {cam: r.draw_moving(robots, t_s, ball) for cam, r in self.renderers.items()}

    def compose(self, patches: dict[str, FramePatches]) -> np.ndarray:
        """The cameras' frames put together into the whole field (fieldnav/runfolder/mosaic.py)."""
        return mosaic(self.scene, {cam: self.renderers[cam].compose(p) for cam, p in patches.items()})


class FusedVision:
    """Each camera's vision, then fusion; the interface of vision_worker.InlineVision."""

    def __init__(self, cameras: SeveralCameras, config: VisionConfig, robot_ids: list[int]) -> None:
        self._cameras = cameras
        self._pipelines, self._outlines = {}, {}
        for cam, renderer in cameras.renderers.items():
            geometry = exact_calibration(renderer)
            pipeline = VisionPipeline(replace(config, geometry=geometry), robot_ids=robot_ids, cam=cam)
            for start in cameras.scene.robots:   # thesis 3.3.1: the robots' known starts bind their ids
                if start.id in robot_ids:
                    pipeline.tracker.seed(start.id, start.x_mm, start.y_mm, start.theta_rad, stamp_ns=0)
            self._pipelines[cam] = pipeline
            self._outlines[cam] = view_outline_mm(geometry, renderer.width, renderer.height, 0.0)
        self._fusion = PoseFusion(list(robot_ids))
        for start in cameras.scene.robots:
            if start.id in robot_ids:
                self._fusion.seed(start.id, start.x_mm, start.y_mm, start.theta_rad, stamp_ns=0)
        self._answers: dict[int, FieldPoses] = {}

    def submit(self, patches: dict[str, FramePatches], stamp_ns: int, seq: int) -> int:
        fused = None
        for cam, frame_patches in patches.items():
            image = self._cameras.renderers[cam].compose(frame_patches)
            poses = self._pipelines[cam].process(image, stamp_ns=stamp_ns, seq=seq)
            poses.view_mm = self._outlines[cam]
            fused = self._fusion.update(poses, seq)
        self._answers[seq] = fused
        return seq

    def submit_moment(self, robots, t_s: float, ball, stamp_ns: int, seq: int) -> int:
        return self.submit(self._cameras.draw_moving(robots, t_s, ball), stamp_ns, seq)

    def result(self, ticket: int) -> FieldPoses:
        return self._answers.pop(ticket)

    def close(self) -> None:
        self._answers.clear()
