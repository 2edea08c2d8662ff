"""Stage 3's memory of large windows: a window whose pixels are, byte for byte, those
of a window measured a few frames ago at the same place gets that measurement again;
one that shares only some rows with such windows gets those rows' colour classes
again (the classes of a pixel are a function of its colour alone), and only its other
rows are looked up (window_components.recall_classes).

A window's components (window_components.c) and outlines are a pure function of its
place, its pixels, the colour table and the area floors; the last two belong to one
``WindowComponents``, which keeps this memo. Nothing is assumed about the scene: a
hit is proven by comparing every pixel with the stored copy, a recalled row by
comparing every byte of it. A camera's sensor noise makes every frame new: no hits
(the look-up reads a sparse sample of a large window), no rows recalled, and after
MEMO_PROBE_MISSES large windows in a row neither answered nor mostly recalled from
memory, the memo keeps only every MEMO_PROBE_MISSES-th window measured, so that a
live camera's frame loop does not copy every large window for nothing while a scene
that starts to repeat is still found. Frames drawn from a bank of noise layers (the
emulated camera, field_emu/render.py) repeat what stands still, such as a large
static obstacle, whose window is the costliest one of a frame to measure; with a
robot inside that window, all its rows but the robot's (docs/navigation.md has
figures).
"""
from __future__ import annotations

import collections
import itertools

import numpy as np

from fieldnav.services.vision.stages.blobs import Rect
from fieldnav.services.vision.window_components import SeenWindow, refresh_rows, same_pixels

MEMO_MIN_AREA_PX = 4096     # smaller windows cost the kernel about what remembering them would
MEMO_BYTES = 32 << 20       # pixels and class bits of the windows remembered: a static obstacle under
                            # 8 noise layers takes 8 windows, a clutter world's dozen of them ~100 (~10 MiB)
SAMPLES_PER_SIDE = 8        # pixels per row and column of the sample a window is looked up by
MEMO_PROBE_MISSES = 64      # large windows looked up in a row without a hit, before the memo keeps few
RECALL_FROM_MAX = 16        # remembered windows at one place whose rows a window's are compared with
OUTLINE_ENTRIES = 64        # obstacles' masks remembered with their outlines (a clutter world has 14 obstacles)
OUTLINE_MIN_AREA_PX = 256   # smaller masks cost findContours about what remembering them would

# What a window measured: per class name, its blobs' (area, u, v, rect, label, contour);
# and the sides of the window its components reach.
Measured = tuple[tuple[tuple[str, tuple[tuple, ...]], ...], int]


def keeps_after(misses_in_a_row: int) -> bool:
    """Whether a memo keeps what it missed after so many misses in a row: after
    MEMO_PROBE_MISSES, only every MEMO_PROBE_MISSES-th."""
    return misses_in_a_row < MEMO_PROBE_MISSES or misses_in_a_row % MEMO_PROBE_MISSES == 0


class WindowMemo:
    """The large windows measured last, up to MEMO_BYTES of them, by place and pixels."""

    def __init__(self) -> None:
        # (rect, sampled pixels) → (a copy of the window's pixels with their class bits,
        # what they measured); oldest first.
        self._entries: collections.OrderedDict[tuple, tuple[SeenWindow, Measured]] = collections.OrderedDict()
        # rect → the keys remembered at that place, oldest first (what ``earlier`` reads:
        # a frame's dozen places, each under its noise layers, would cost a walk through
        # every entry per window).
        self._places: dict[Rect, collections.OrderedDict[tuple, None]] = {}
        self._bytes = 0
        self.misses_in_a_row = 0   # large windows since the last one answered or mostly recalled from memory

    @staticmethod
    def key(image: np.ndarray, rect: Rect) -> tuple | None:
        """The window's look-up key (its place and a sparse grid of its pixels), or None
        for a window too small to remember."""
        u0, v0, u1, v1 = rect
        width, height = u1 - u0, v1 - v0
        if width * height < MEMO_MIN_AREA_PX:
            return None
        sample = image[v0:v1:max(1, height // SAMPLES_PER_SIDE), u0:u1:max(1, width // SAMPLES_PER_SIDE)]
        return rect, sample.tobytes()

    def get(self, key: tuple, image: np.ndarray) -> Measured | None:
        """What the window measured when its pixels were these same ones, if remembered."""
        entry = self._entries.get(key)
        if entry is None or not same_pixels(image, key[0], entry[0]):
            self.misses_in_a_row += 1   # not remembered, or the sample matched and some other pixel did not
            return None
        self.misses_in_a_row = 0
        self._entries.move_to_end(key)
        self._places[key[0]].move_to_end(key)
        return entry[1]

    def keeps_misses(self) -> bool:
        """Whether the windows missed now are to be kept (their classes looked up apart,
        ``earlier``)."""
        return keeps_after(self.misses_in_a_row)

    def earlier(self, key: tuple) -> list[tuple[tuple, SeenWindow]]:
        """The windows remembered at the key's place (at most RECALL_FROM_MAX, by key,
        newest first): those a missed window's rows may be recalled from."""
        keys = self._places.get(key[0])
        if not keys:
            return []
        newest = itertools.islice(reversed(keys), RECALL_FROM_MAX)
        return [(earlier_key, self._entries[earlier_key][0]) for earlier_key in newest]

    def put(self, key: tuple, image: np.ndarray, classes: np.ndarray, measured: Measured,
            earlier: list[tuple[tuple, SeenWindow]], source: np.ndarray) -> None:
        """Remembers a missed window's class bits and measurement; earlier and source:
        the windows its rows were compared with and, per row, the index of the one it
        was recalled from (-1: looked up; window_components.recall_classes). A window
        most of whose rows came from one remembered window counts as a hit (the scene
        repeats) and takes that window's place: the same view, newer."""
        u0, v0, u1, v1 = key[0]
        pixels = None
        if earlier:
            rows_from = np.bincount(source + 1, minlength=len(earlier) + 1)[1:]   # per earlier window
            most = int(rows_from.argmax())
            if 2 * rows_from[most] > v1 - v0:
                self.misses_in_a_row = 0
                self._forget(earlier[most][0])
                # Its copy becomes this window's (refresh_rows: the rows taken from it are these already).
                pixels = earlier[most][1].pixels
                refresh_rows(pixels, image, key[0], source, most)
        self._forget(key)
        seen = SeenWindow(image[v0:v1, u0:u1].copy() if pixels is None else pixels, classes)
        self._entries[key] = (seen, measured)
        self._places.setdefault(key[0], collections.OrderedDict())[key] = None
        self._bytes += seen.pixels.nbytes + seen.classes.nbytes
        while self._bytes > MEMO_BYTES and len(self._entries) > 1:
            self._forget(next(iter(self._entries)))

    def _forget(self, key: tuple) -> None:
        entry = self._entries.pop(key, None)
        if entry is None:
            return
        self._bytes -= entry[0].pixels.nbytes + entry[0].classes.nbytes
        keys = self._places[key[0]]
        del keys[key]
        if not keys:
            del self._places[key[0]]


class OutlineMemo:
    """The outlines of the last OUTLINE_ENTRIES obstacles outlined, by their bounding
    box, area and mask: an outline is a function of its mask alone, and a static
    obstacle's mask comes again, whatever the noise layer for a large one (its colour
    is far from its class's edges), one of a few for a small one (noise moves its
    blurred edge's pixels across the class's edge), even while a robot inside its
    window changes it."""

    def __init__(self) -> None:
        # (bounding box, area, the mask's bytes) → its outline; oldest first.
        self._entries: collections.OrderedDict[tuple, np.ndarray] = collections.OrderedDict()
        self.misses_in_a_row = 0

    def get(self, mask: np.ndarray, rect: Rect, area: int) -> np.ndarray | None:
        """The outline of this mask (its component's bounding box rect, area px), if
        remembered (read-only: blobs share it)."""
        if mask.size < OUTLINE_MIN_AREA_PX:
            return None
        key = (rect, area, mask.tobytes())
        outline = self._entries.get(key)
        if outline is None:
            self.misses_in_a_row += 1
            return None
        self.misses_in_a_row = 0
        self._entries.move_to_end(key)
        return outline

    def put(self, mask: np.ndarray, rect: Rect, area: int, outline: np.ndarray) -> None:
        """Remembers a mask's outline, read-only (few after MEMO_PROBE_MISSES misses in a row)."""
        if mask.size < OUTLINE_MIN_AREA_PX or not keeps_after(self.misses_in_a_row):
            return
        key = (rect, area, mask.tobytes())
        if outline.flags.writeable:
            outline = outline.copy()
            outline.flags.writeable = False
        self._entries[key] = outline
        self._entries.move_to_end(key)
        while len(self._entries) > OUTLINE_ENTRIES:
            self._entries.popitem(last=False)
