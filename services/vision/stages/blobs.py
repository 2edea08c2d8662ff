"""What the vision stages hand each other: rectangles, blobs and a frame's finds.

Blobs and finds (and the pairs, detections and tracks made of them, one of each per
robot and frame) are msgspec Structs, built in C at half a dataclass's cost; none
holds anything that could refer back to it, so they are kept out of the garbage
collector's cycle search (gc=False)."""
from __future__ import annotations

import msgspec
import numpy as np

Rect = tuple[int, int, int, int]  # u0, v0, u1, v1: columns u0..u1-1, rows v0..v1-1

WINDOW_PAD_PX = 2   # around a candidate's extent, for blurred edges


class Blob(msgspec.Struct, gc=False):
    """A connected component: area (px), centroid and extent in full-image pixels."""

    area: int
    u: float
    v: float
    rect: Rect
    label: int = 0
    contour: np.ndarray | None = None  # obstacles: simplified outer outline, full-image px


class Found(msgspec.Struct, gc=False):
    """Everything measured in one frame (or window), in pixels, by class name."""

    blobs: dict[str, list[Blob]] = msgspec.field(default_factory=dict)

    def add(self, name: str, blobs: list[Blob]) -> None:
        self.blobs.setdefault(name, []).extend(blobs)

    def of(self, name: str) -> list[Blob]:
        return self.blobs.get(name, [])


def clip(rect: Rect, width: int, height: int) -> Rect:
    """The part of rect inside a width × height image (may be empty: u0 >= u1 or v0 >= v1)."""
    return max(0, rect[0]), max(0, rect[1]), min(width, rect[2]), min(height, rect[3])


def overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
