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
from typing import Callable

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
        self._overlaps: dict[Rect, list[Rect]] = {}   # place → the other places that overlap it (earlier)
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
        """The remembered windows a missed window's rows may be recalled from (at most
        RECALL_FROM_MAX, by key): those at its place, newest first, then those at places
        that overlap it, the most overlapping places first (a robot at a large window's
        edge grows or shrinks it by a few rows or columns from frame to frame)."""
        rect = key[0]
        keys = self._places.get(rect)
        chosen = [] if not keys else list(itertools.islice(reversed(keys), RECALL_FROM_MAX))
        if len(chosen) < RECALL_FROM_MAX:
            for place in self._overlapping(rect):
                chosen += itertools.islice(reversed(self._places[place]), RECALL_FROM_MAX - len(chosen))
                if len(chosen) == RECALL_FROM_MAX:
                    break
        return [(earlier_key, self._entries[earlier_key][0]) for earlier_key in chosen]

    def _overlapping(self, rect: Rect) -> list[Rect]:
        """The other places remembered that overlap rect, the most overlapping first (kept
        until a place is added or forgotten)."""
        places = self._overlaps.get(rect)
        if places is None:
            u0, v0, u1, v1 = rect
            by_overlap = []
            for place in self._places:
                width, height = min(u1, place[2]) - max(u0, place[0]), min(v1, place[3]) - max(v0, place[1])
                if width > 0 and height > 0 and place != rect:
                    by_overlap.append((width * height, place))
            places = self._overlaps[rect] = [place for _, place in sorted(by_overlap, reverse=True)]
        return places

    def put(self, key: tuple, image: np.ndarray, classes: np.ndarray, measured: Measured,
            earlier: list[tuple[tuple, SeenWindow]], source: np.ndarray) -> None:
        """Remembers a missed window's class bits and measurement; earlier and source:
        the windows its rows were compared with and, per row, the index of the one it
        was recalled from (-1: looked up; window_components.recall_classes). A window
        most of whose rows came from one remembered window counts as a hit (the scene
        repeats); if that window is at the same place, this one takes its place: the
        same view, newer."""
        rect = key[0]
        u0, v0, u1, v1 = rect
        pixels = None
        if earlier:
            rows_from = np.bincount(source + 1, minlength=len(earlier) + 1)[1:]   # per earlier window
            most = int(rows_from.argmax())
            if 2 * rows_from[most] > v1 - v0:
                self.misses_in_a_row = 0
                most_key, most_seen = earlier[most]
                if most_key[0] == rect:
                    self._forget(most_key)
                    # Its copy becomes this window's (refresh_rows: the rows taken from it are these already).
                    pixels = most_seen.pixels
                    refresh_rows(pixels, image, rect, source, most)
        self._forget(key)
        seen = SeenWindow(rect, image[v0:v1, u0:u1].copy() if pixels is None else pixels, classes)
        self._entries[key] = (seen, measured)
        if rect not in self._places:
            self._places[rect] = collections.OrderedDict()
            self._overlaps.clear()
        self._places[rect][key] = None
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
            self._overlaps.clear()


class OutlineMemo:
    """The outlines of the last OUTLINE_ENTRIES obstacles outlined, by their bounding
    box, area and mask: an outline is a function of its mask alone, and a static
    obstacle's mask comes again, whatever the noise layer for a large one (its colour
    is far from its class's edges), one of a few for a small one (noise moves its
    blurred edge's pixels across the class's edge), even while a robot inside its
    window changes it. Masks are found by their box and area, then compared byte for
    byte: hashing a large mask's bytes would cost more than comparing them."""

    def __init__(self) -> None:
        # (bounding box, area) → the masks' bytes and outlines kept with that box and area,
        # oldest first; boxes in the order last used, oldest first.
        self._boxes: collections.OrderedDict[tuple, list[tuple[bytes, np.ndarray]]] = collections.OrderedDict()
        self._count = 0
        self.misses_in_a_row = 0

    def outline(self, mask: np.ndarray, rect: Rect, area: int, make: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The outline of this mask (its component's bounding box rect, area px):
        remembered, or made by make(mask) and remembered (few after MEMO_PROBE_MISSES
        misses in a row), read-only (blobs share it)."""
        if mask.size < OUTLINE_MIN_AREA_PX:
            return _read_only(make(mask))
        box = (rect, area)
        data = mask.tobytes()
        kept = self._boxes.get(box)
        if kept is not None:
            for kept_data, outline in kept:
                if kept_data == data:
                    self.misses_in_a_row = 0
                    self._boxes.move_to_end(box)
                    return outline
        self.misses_in_a_row += 1
        outline = _read_only(make(mask))
        if keeps_after(self.misses_in_a_row):
            self._boxes.setdefault(box, []).append((data, outline))
            self._boxes.move_to_end(box)
            self._count += 1
            while self._count > OUTLINE_ENTRIES:
                oldest = next(iter(self._boxes.values()))
                oldest.pop(0)
                self._count -= 1
                if not oldest:
                    self._boxes.popitem(last=False)
        return outline


def _read_only(outline: np.ndarray) -> np.ndarray:
    if outline.flags.writeable:
        outline.flags.writeable = False
    return outline
