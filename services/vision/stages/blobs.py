"""What the vision stages hand each other: rectangles, blobs and a frame's finds."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

Rect = tuple[int, int, int, int]  # u0, v0, u1, v1: columns u0..u1-1, rows v0..v1-1

WINDOW_PAD_PX = 2   # around a candidate's extent, for blurred edges


@dataclass(slots=True)
class Blob:
    """A connected component: area (px), centroid and extent in full-image pixels."""

    area: int
    u: float
    v: float
    rect: Rect
    label: int = 0
    contour: np.ndarray | None = None  # obstacles: simplified outer outline, full-image px


@dataclass(slots=True)
class Found:
    """Everything measured in one frame, in pixels, by class name."""

    blobs: dict[str, list[Blob]] = field(default_factory=dict)

    def add(self, name: str, blobs: list[Blob]) -> None:
        self.blobs.setdefault(name, []).extend(blobs)

    def of(self, name: str) -> list[Blob]:
        return self.blobs.get(name, [])


def clip(rect: Rect, width: int, height: int) -> Rect:
    """The part of rect inside a width × height image (may be empty: u0 >= u1 or v0 >= v1)."""
    return max(0, rect[0]), max(0, rect[1]), min(width, rect[2]), min(height, rect[3])


def overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
