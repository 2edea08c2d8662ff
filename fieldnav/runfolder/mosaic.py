"""Several emulated cameras' frames put together into one picture of the whole field.

A scene with ``[[cameras]]`` has each camera look straight down at its own centre at
the scene's one scale (services/field_emu/render.py), so its frame is a window of the
field at a known pixel offset: the window whose centre is pixel
(W/2 + c_x/mm_per_px, H/2 - c_y/mm_per_px) of the W x H whole-field picture. Where
cameras overlap the later camera in the scene's list is on top; what no camera sees
stays black. The run folder (movie, motion history) is drawn on this picture as on a
single camera's frame.
"""
from __future__ import annotations

import numpy as np

from fieldnav.core.scene import Scene


def view_offset_px(scene: Scene, cam: str) -> tuple[int, int]:
    """Top-left pixel of a camera's frame in the whole-field picture."""
    view, c = scene.view(cam), scene.camera
    return (round(c.width_px / 2 + view.centre_mm[0] / c.mm_per_px - view.width_px / 2),
            round(c.height_px / 2 - view.centre_mm[1] / c.mm_per_px - view.height_px / 2))


def mosaic(scene: Scene, frames: dict[str, np.ndarray]) -> np.ndarray:
    """The whole field, HxWx3 uint8, from the newest frame of each camera (by name)."""
    out = np.zeros((scene.camera.height_px, scene.camera.width_px, 3), np.uint8)
    order = [v.name for v in scene.cameras] or list(frames)
    for cam in (name for name in order if name in frames):
        image = frames[cam]
        u0, v0 = view_offset_px(scene, cam)
        a0, b0 = max(0, u0), max(0, v0)
        a1, b1 = min(out.shape[1], u0 + image.shape[1]), min(out.shape[0], v0 + image.shape[0])
        if a0 < a1 and b0 < b1:
            out[b0:b1, a0:a1] = image[b0 - v0:b1 - v0, a0 - u0:a1 - u0]
    return out
