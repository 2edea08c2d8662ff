"""Every colour class of a frame in one pass: a lookup table per HSV channel, folded
into one table over BGR colours.

Thesis 3.3 (fig. 3.6) thresholds hue and saturation and ANDs the results, once per
colour. The same test for all classes at once: each class owns one bit; a table per
channel gives, for every channel value, the bits of the classes that accept it, and
the AND of the three tables' outputs is the set of classes a pixel belongs to (the
idea of ssl-vision's colour lookup table, done per channel so that it stays exact):

    bits(p) = H_table[h(p)] & S_table[s(p)] & V_table[v(p)]

Class k holds pixel p exactly when its hue lies in [hue_min, hue_max] (wrapping
through 0 when hue_min > hue_max), s ≥ sat_min and v ≥ val_min — the same pixels
that ``cv2.inRange`` on the HSV image selects.

Per frame, converting to HSV and looking up three channels are six passes over the
pixels. Since bits(p) depends on p's BGR colour alone, it is computed once for all
2^24 colours (OpenCV's own HSV conversion, so nothing about it is re-derived) into a
16 MiB table, and a frame then costs one lookup per pixel (colour_lookup.c), some
2.5x cheaper on the windows vision measures. The floor's colour (``floor_model``), when
known, is folded in too: colours on the floor's colour line belong to no class.
Tables are shared by classifiers with the same thresholds and floor, and kept on disk (~/.cache/fieldnav, or $XDG_CACHE_HOME) so that
a new process maps one in instead of building it.
"""
from __future__ import annotations

import functools
import hashlib
import logging
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from fieldnav._vision_kernels import ffi, lib
from fieldnav.services.vision.config import HUE_MAX, ColourThreshold
from fieldnav.services.vision.floor_model import FLOOR_DISTANCE_LEVELS, FLOOR_MIN_BRIGHTNESS, FloorBgr, floor_pixels

MAX_CLASSES = 8            # one bit each in an 8-bit image
TABLES_KEPT = 2            # 16 MiB each: a service's current and previous configuration
TABLE_BLOCK_COLOURS = 1 << 18  # colours converted at a time while building a table
TABLE_BYTES = 1 << 24
TABLE_FORMAT = 1               # bump when what a table means changes
TABLES_ON_DISK = 8             # tables the cache folder keeps (16 MiB each), the newest used

log = logging.getLogger(__name__)


def hue_accepts(t: ColourThreshold, hue: np.ndarray) -> np.ndarray:
    if t.wraps:
        return ((hue >= t.hue_min) | (hue <= t.hue_max)) & (hue <= HUE_MAX)
    return (hue >= t.hue_min) & (hue <= t.hue_max)


def channel_tables(thresholds: tuple[ColourThreshold, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Class bits accepted by each value of H, S and V (class k is bit k)."""
    value = np.arange(256)
    hue, sat, val = (np.zeros(256, np.uint8) for _ in range(3))
    for k, t in enumerate(thresholds):
        bit = 1 << k
        hue[hue_accepts(t, value)] |= bit
        sat[value >= t.sat_min] |= bit
        val[value >= t.val_min] |= bit
    return hue, sat, val


def classify_by_hsv(bgr: np.ndarray, tables: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """The reference path: OpenCV's HSV conversion, then the three channel tables."""
    h, s, v = cv2.split(cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2HSV))
    hue, sat, val = tables
    bits = cv2.bitwise_and(cv2.LUT(h, hue), cv2.LUT(s, sat))
    return cv2.bitwise_and(bits, cv2.LUT(v, val), dst=bits)


@functools.lru_cache(maxsize=TABLES_KEPT)
def colour_table(thresholds: tuple[ColourThreshold, ...], floor_bgr: FloorBgr | None = None) -> np.ndarray:
    """Class bits of every BGR colour, indexed by B | G << 8 | R << 16 (table_colours):
    mapped from the disk cache, or built (~60-120 ms) and stored there."""
    path = table_cache_path(thresholds, floor_bgr)
    try:
        if path.stat().st_size == TABLE_BYTES:
            return np.memmap(path, dtype=np.uint8, mode="r", shape=(TABLE_BYTES,))
    except OSError:
        pass   # not there (yet), or not readable: build it
    table = build_colour_table(thresholds, floor_bgr)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Written whole beside its place, then renamed: a reader never sees half a table.
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=path.name, suffix=".part", delete=False) as f:
            f.write(table.data)
        os.replace(f.name, path)
        _prune(path.parent)
    except OSError as exc:
        log.debug("colour table not cached at %s: %s", path, exc)
    return table


def _prune(folder: Path) -> None:
    """Leaves the TABLES_ON_DISK most recently made tables (calibration makes new ones)."""
    tables = sorted(folder.glob("colour-table-*.u8"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in tables[TABLES_ON_DISK:]:
        old.unlink(missing_ok=True)


def table_cache_path(thresholds: tuple[ColourThreshold, ...], floor_bgr: FloorBgr | None = None) -> Path:
    """Where the table for these thresholds is kept: named by what makes it (the
    thresholds, the floor colour, OpenCV's version, whose HSV conversion it holds,
    and the format)."""
    made_of = (TABLE_FORMAT, cv2.__version__, thresholds) + ((floor_bgr, FLOOR_DISTANCE_LEVELS, FLOOR_MIN_BRIGHTNESS) if floor_bgr else ())
    key = hashlib.sha256(repr(made_of).encode()).hexdigest()[:20]
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(cache) / "fieldnav" / f"colour-table-{key}.u8"


def table_colours(first: int, count: int) -> np.ndarray:
    """The colours of table entries first … first + count - 1 as BGRA pixels (A = 0),
    4096 a row (count a multiple of 4096). Entry B | G << 8 | R << 16 (the kernels'
    colour_index.h) is the colour of its index's little-endian bytes."""
    return np.arange(first, first + count, dtype="<u4").view(np.uint8).reshape(-1, 4096, 4)


def build_colour_table(thresholds: tuple[ColourThreshold, ...], floor_bgr: FloorBgr | None = None) -> np.ndarray:
    tables = channel_tables(thresholds)
    table = np.empty(TABLE_BYTES, np.uint8)
    # In blocks of TABLE_BLOCK_COLOURS that stay in cache: 4x faster than all at once.
    for first in range(0, TABLE_BYTES, TABLE_BLOCK_COLOURS):
        bgr = cv2.cvtColor(table_colours(first, TABLE_BLOCK_COLOURS), cv2.COLOR_BGRA2BGR)
        bits = classify_by_hsv(bgr, tables)
        if floor_bgr is not None:
            bits[floor_pixels(bgr, floor_bgr)] = 0
        table[first:first + TABLE_BLOCK_COLOURS] = bits.reshape(-1)
    table.flags.writeable = False
    return table


def _address(array: np.ndarray, ctype: str):
    return ffi.cast(ctype, array.ctypes.data)


class ColourClassifier:
    """BGR image → uint8 image whose bit k is set where colour class k matches."""

    def __init__(self, classes: list[tuple[str, ColourThreshold]], floor_bgr: FloorBgr | None = None):
        if len(classes) > MAX_CLASSES:
            raise ValueError(f"at most {MAX_CLASSES} colour classes, got {len(classes)}")
        self.names = [name for name, _ in classes]
        self.bit = {name: 1 << k for k, name in enumerate(self.names)}
        self.thresholds = tuple(t for _, t in classes)
        self.floor_bgr = floor_bgr   # colours on this floor's colour line are in no class
        self._table = colour_table(self.thresholds, floor_bgr)
        self._table_ptr = ffi.cast("const uint8_t *", self._table.ctypes.data)

    @property
    def table_pointer(self):
        """The colour table, for the C kernels (alive as long as this classifier)."""
        return self._table_ptr

    def classify(self, bgr: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Class bits of every pixel of an HxWx3 uint8 image, which may be a strided
        view (a window, or every f-th pixel of every f-th row). ``out``: an HxW uint8
        array (or view) to write them to."""
        if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8 or bgr.strides[2] != 1:
            raise ValueError(f"expected an HxWx3 uint8 BGR image with adjacent channels, "
                             f"got shape {bgr.shape} {bgr.dtype} strides {bgr.strides}")
        height, width = bgr.shape[:2]
        if out is None:
            out = np.empty((height, width), np.uint8)
        elif out.shape != (height, width) or out.dtype != np.uint8 or out.strides[1] != 1:
            raise ValueError(f"out must be a {height}x{width} uint8 array with adjacent columns, "
                             f"got {out.shape} {out.dtype} strides {out.strides}")
        if height and width:
            lib.colour_lookup(self._table_ptr, _address(bgr, "const uint8_t *"), bgr.strides[0], bgr.strides[1],
                              width, height, _address(out, "uint8_t *"), out.strides[0])
        return out

    def mask(self, bits: np.ndarray, name: str) -> np.ndarray:
        """Nonzero where class ``name`` matches (what connected components want)."""
        return cv2.bitwise_and(bits, self.bit[name])
