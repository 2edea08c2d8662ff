"""The connected components of each colour class in windows of a frame, in one call
(window_components.c): the windowed pipeline's measuring step.

Each window is classified with the colour table (through its summary, one entry
per cube of 8 x 8 x 8 colours, which keeps the lookups of floor and body pixels in
the cache) and labelled per class present in it, straight from the frame; for each
component of at least its class's floor area come its window, class, area,
bounding box, centroid and, for one class (the obstacles, whose outline is wanted),
a mask of each large one's bounding box; and per window the sides its components reach. Also
here: the windows' clipping and merging (``clip_and_merge``) and the summary's
lookup for the candidate pass's grid (``classify``).
"""
from __future__ import annotations

import collections
import itertools
import weakref

import numpy as np

from fieldnav._vision_kernels import ffi, lib
from fieldnav.services.vision.colour_classes import MAX_CLASSES, ColourClassifier

# Laid out as wc_component_t.
COMPONENT_DTYPE = np.dtype([("window", "i4"), ("colour_class", "i4"), ("area", "i4"), ("u0", "i4"), ("v0", "i4"),
                            ("u1", "i4"), ("v1", "i4"), ("label", "i4"), ("mask", "i4"), ("u", "f8"), ("v", "f8")],
                           align=True)
assert COMPONENT_DTYPE.itemsize == ffi.sizeof("wc_component_t")
# The records read as rows of int32 (window ... mask) and of float64 (u, v): numpy turns
# plain rows into lists at a third of the cost per record of the structured ones.
INT_FIELDS = COMPONENT_DTYPE.names.index("mask") + 1
INT_WIDTH, FLOAT_WIDTH = COMPONENT_DTYPE.itemsize // 4, COMPONENT_DTYPE.itemsize // 8
FLOAT_FIRST = COMPONENT_DTYPE.fields["u"][1] // 8
assert [COMPONENT_DTYPE.fields[name][1] for name in COMPONENT_DTYPE.names[:INT_FIELDS]] == list(range(0, 4 * INT_FIELDS, 4))
assert COMPONENT_DTYPE.fields["v"][1] == 8 * (FLOAT_FIRST + 1)
INITIAL_ROOM = 256       # components there is room for at first; more is made when a frame needs it
INITIAL_MASK_BYTES = 1 << 16   # room for masks at first; more is made when a frame needs it
NO_ALLOCATION = -1000000
SUMMARIES_KEPT = 4       # 32 KiB each, one per colour table in use (tables are kept two at a time)

SIDE_LEFT, SIDE_TOP, SIDE_RIGHT, SIDE_BOTTOM = lib.WC_LEFT, lib.WC_TOP, lib.WC_RIGHT, lib.WC_BOTTOM

Component = tuple[int, int, int, int, int, int, int, int, float, float]
# window, class index, area, u0, v0, u1, v1 (exclusive), label (its number in its window's class), u, v


_summaries: collections.OrderedDict = collections.OrderedDict()   # (thresholds, floor) → summary, newest last


def colour_summary(classifier: ColourClassifier) -> np.ndarray:
    """The classifier's colour table summarised per cube of colours (window_components.h;
    WC_MIXED where the table itself must answer). Made once per table, a pass over its
    16 MiB, and shared like the table by every classifier of the same thresholds and
    floor (colour_classes.colour_table)."""
    key = (classifier.thresholds, classifier.floor_bgr)
    summary = _summaries.get(key)
    if summary is None:
        summary = np.empty(lib.WC_SUMMARY_BYTES, np.uint8)
        lib.colour_summary(classifier.table_pointer, ffi.from_buffer("uint8_t[]", summary))
        summary.flags.writeable = False
        _summaries[key] = summary
        while len(_summaries) > SUMMARIES_KEPT:
            _summaries.popitem(last=False)
    _summaries.move_to_end(key)
    return summary


_summary_pointers: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()   # classifier → (summary, its pointer)


def summary_pointer(classifier: ColourClassifier):
    """colour_summary(classifier) as the kernels take it, found once per classifier (the
    look-up by thresholds and floor costs several times a kernel call's own)."""
    kept = _summary_pointers.get(classifier)
    if kept is None:
        summary = colour_summary(classifier)
        kept = _summary_pointers[classifier] = (summary, ffi.from_buffer("uint8_t[]", summary))
    return kept[1]


def classify(classifier: ColourClassifier, bgr: np.ndarray) -> np.ndarray:
    """classifier.classify(bgr) (an HxWx3 uint8 image or strided view of one, with
    adjacent channels), read through the table's summary: the same bits, with fewer
    reads of the 16 MiB table (the candidate pass's grid)."""
    if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8 or bgr.strides[2] != 1:
        raise ValueError(f"expected an HxWx3 uint8 BGR image with adjacent channels, "
                         f"got shape {bgr.shape} {bgr.dtype} strides {bgr.strides}")
    height, width = bgr.shape[:2]
    out = np.empty((height, width), np.uint8)
    if height and width:
        lib.summary_lookup(classifier.table_pointer, summary_pointer(classifier),
                           ffi.cast("const uint8_t *", bgr.ctypes.data), bgr.strides[0], bgr.strides[1], width, height,
                           ffi.cast("uint8_t *", out.ctypes.data), out.strides[0])
    return out


def classify_grid(classifier: ColourClassifier, image: np.ndarray, offset: int, step: int) -> np.ndarray:
    """classify(classifier, image[offset::step, offset::step]): the candidate pass's
    grid, read in place (a C-contiguous frame's pointer costs a fifth of a view's)."""
    if not image.flags.c_contiguous:
        return classify(classifier, image[offset::step, offset::step])
    _check_image(image)
    grid = image[offset::step, offset::step]   # only its shape: no pointer asked of it
    height, width = grid.shape[:2]
    out = np.empty((height, width), np.uint8)
    if height and width:
        lib.summary_lookup(classifier.table_pointer, summary_pointer(classifier),
                           ffi.from_buffer("uint8_t[]", image) + (offset * image.strides[0] + 3 * offset),
                           step * image.strides[0], 3 * step, width, height, ffi.from_buffer("uint8_t[]", out), width)
    return out


def int32_rows(rects: list[tuple[int, int, int, int]]) -> np.ndarray:
    """The rectangles as an N x 4 int32 array (read from one flat iterator: numpy takes
    several microseconds longer to read a list of tuples)."""
    return np.fromiter(itertools.chain.from_iterable(rects), np.int32, 4 * len(rects)).reshape(-1, 4)


class ComponentFinder:
    """Finds the components of every class in windows of frames; keeps its buffers."""

    def __init__(self, classifier: ColourClassifier, floor_by_class: list[int], mask_class: int = -1,
                 mask_min_area: int = 1) -> None:
        """floor_by_class[c]: the smallest area kept for class c; mask_class: the class
        whose components of at least mask_min_area pixels come with a mask (-1: none)."""
        if len(floor_by_class) != MAX_CLASSES:
            raise ValueError(f"floor_by_class needs one area per class bit ({MAX_CLASSES}), got {len(floor_by_class)}")
        self.classifier = classifier
        self._summary = colour_summary(classifier)
        self._summary_ptr = ffi.from_buffer("uint8_t[]", self._summary)
        self.mask_class = mask_class
        self.mask_min_area = mask_min_area
        self._floors = np.array(floor_by_class, np.int32)
        self._floors_ptr = ffi.from_buffer("int32_t[]", self._floors)
        self._room(INITIAL_ROOM)
        self._masks = np.empty(INITIAL_MASK_BYTES, np.uint8)
        self._mask_bytes = ffi.new("ptrdiff_t *")

    def find(self, image: np.ndarray, windows: list[tuple[int, int, int, int]]
             ) -> tuple[list[Component], dict[int, np.ndarray]]:
        """Components in each window (u0, v0, u1, v1) of an HxWx3 uint8 image: window
        by window, class by class, each class's in raster order of their first pixel;
        and, by index in that list, the mask class's large components' masks: their
        bounding box, 255 on their pixels and 0 elsewhere (valid until the next call)."""
        components, masks, _ = self.find_reaching(image, windows)
        return components, masks

    def find_reaching(self, image: np.ndarray, windows: list[tuple[int, int, int, int]],
                      classes: dict[int, np.ndarray] | None = None
                      ) -> tuple[list[Component], dict[int, np.ndarray], list[int]]:
        """What ``find`` gives, and per window the sides (SIDE_LEFT | SIDE_TOP |
        SIDE_RIGHT | SIDE_BOTTOM) that a component reaches, other than the image's
        edges: where the window may cut something off. classes: by window index, the
        window's class bits already looked up (``recall_classes``)."""
        rows, centroids, masks, sides = self.find_rows(image, windows, classes)
        return [tuple(r[:-1]) + (u, v) for r, (u, v) in zip(rows, centroids)], masks, sides

    def find_rows(self, image: np.ndarray, windows: list[tuple[int, int, int, int]],
                  classes: dict[int, np.ndarray] | None = None
                  ) -> tuple[list[list[int]], list[list[float]], dict[int, np.ndarray], list[int]]:
        """``find_reaching``'s answer as the kernel gives it (the pipeline's measuring
        step reads it so): per component its [window, class index, area, u0, v0, u1,
        v1, label, mask offset] and its [u, v]; the masks; the sides."""
        _check_image(image)
        height, width = image.shape[:2]
        spec = int32_rows(windows)
        sides = np.empty(len(windows), np.int32)
        given = ffi.NULL
        if classes:
            for k, bits in classes.items():
                u0, v0, u1, v1 = windows[k]
                if bits.shape != (v1 - v0, u1 - u0) or bits.dtype != np.uint8 or not bits.flags.c_contiguous:
                    raise ValueError(f"class bits of window {windows[k]} must be a contiguous "
                                     f"{v1 - v0}x{u1 - u0} uint8 array, got {bits.shape} {bits.dtype}")
            given = ffi.new("uint8_t *[]", [ffi.from_buffer("uint8_t[]", classes[k]) if k in classes else ffi.NULL
                                            for k in range(len(windows))])
        while True:
            found = lib.window_components(
                self.classifier.table_pointer, self._summary_ptr, pixels_pointer(image),
                width, height, image.strides[0], ffi.from_buffer("int32_t[]", spec), len(windows), self._floors_ptr,
                self.mask_class, self.mask_min_area, ffi.from_buffer("uint8_t[]", self._masks), self._masks.size,
                self._mask_bytes, ffi.cast("wc_component_t *", ffi.from_buffer(self._out)), len(self._out),
                ffi.from_buffer("int32_t[]", sides), given)
            if found == NO_ALLOCATION:
                raise MemoryError(f"window_components: no scratch memory for windows {windows}")
            if found < 0:
                raise ValueError(f"window {windows[-found - 1]} does not fit a {width}x{height} image")
            if found <= len(self._out) and self._mask_bytes[0] <= self._masks.size:
                break
            if found > len(self._out):
                self._room(found)
            if self._mask_bytes[0] > self._masks.size:
                self._masks = np.empty(self._mask_bytes[0], np.uint8)
        rows = self._ints[:found].tolist()
        masks = {}
        for n, row in enumerate(rows):
            if row[8] >= 0:   # the mask's offset: the mask class's large components only
                _, _, _, u0, v0, u1, v1, _, at = row
                masks[n] = self._masks[at:at + (u1 - u0) * (v1 - v0)].reshape(v1 - v0, u1 - u0)
        return rows, self._floats[:found].tolist(), masks, sides.tolist()

    def _room(self, components: int) -> None:
        """Room for this many components, and its views as plain rows."""
        self._out = np.empty(components, COMPONENT_DTYPE)
        self._ints = self._out.view(np.int32).reshape(components, INT_WIDTH)[:, :INT_FIELDS]
        self._floats = self._out.view(np.float64).reshape(components, FLOAT_WIDTH)[:, FLOAT_FIRST:FLOAT_FIRST + 2]

    def recall_classes(self, image: np.ndarray, window: tuple[int, int, int, int],
                       earlier: list[SeenWindow]) -> tuple[np.ndarray, np.ndarray]:
        """The window's class bits (a new H x W uint8 array, as ``classify`` gives them),
        each row that is byte for byte the same in an earlier window that holds all of
        it taken from that window, and stretches of other rows from one that holds them
        (the earlier windows may lie anywhere in the image); and per row, the index in
        earlier of the window it was taken whole from, or -1."""
        _check_image(image)
        u0, v0, u1, v1 = window
        width, height = u1 - u0, v1 - v0
        if not (0 <= u0 <= u1 <= image.shape[1] and 0 <= v0 <= v1 <= image.shape[0]):
            raise ValueError(f"window {window} does not fit a {image.shape[1]}x{image.shape[0]} image")
        classes = np.empty((height, width), np.uint8)
        source = np.empty(height, np.int32)
        places = int32_rows([seen.place for seen in earlier])
        lib.recall_classes(self.classifier.table_pointer, self._summary_ptr,
                           pixels_pointer(image) + (v0 * image.strides[0] + 3 * u0),
                           image.strides[0], u0, v0, width, height, len(earlier), ffi.from_buffer("int32_t[]", places),
                           [seen.pixels_pointer for seen in earlier], [seen.classes_pointer for seen in earlier],
                           ffi.from_buffer("uint8_t[]", classes), ffi.from_buffer("int32_t[]", source))
        return classes, source


def same_pixels(image: np.ndarray, window: tuple[int, int, int, int], seen: SeenWindow) -> bool:
    """Whether the window's pixels are byte for byte seen's (an H x W x 3 copy of a
    window of the same size): row by row up to the first that differs (a robot inside a
    large window leaves the rows above it the same)."""
    _check_image(image)
    u0, v0, u1, v1 = window
    if not (0 <= u0 <= u1 <= image.shape[1] and 0 <= v0 <= v1 <= image.shape[0]):
        raise ValueError(f"window {window} does not fit a {image.shape[1]}x{image.shape[0]} image")
    if seen.pixels.shape != (v1 - v0, u1 - u0, 3):
        raise ValueError(f"the copy of window {window} must be {v1 - v0}x{u1 - u0}x3, got {seen.pixels.shape}")
    return bool(lib.same_pixels(pixels_pointer(image) + (v0 * image.strides[0] + 3 * u0), image.strides[0],
                                seen.pixels_pointer, u1 - u0, v1 - v0))


def refresh_rows(kept: np.ndarray, image: np.ndarray, window: tuple[int, int, int, int], source: np.ndarray,
                 source_of_kept: int) -> None:
    """kept (an H x W x 3 contiguous copy) made the window's pixels, in place: the rows
    whose source (``recall_classes``'s) is source_of_kept are those already, the others
    are copied in (a new copy of a large window costs its first writes' page faults,
    several times the copying)."""
    _check_image(image)
    u0, v0, u1, v1 = window
    if kept.shape != (v1 - v0, u1 - u0, 3) or kept.dtype != np.uint8 or not kept.flags.c_contiguous:
        raise ValueError(f"the copy of window {window} must be a contiguous {v1 - v0}x{u1 - u0}x3 uint8 array, "
                         f"got {kept.shape} {kept.dtype}")
    if source.shape != (v1 - v0,) or source.dtype != np.int32:
        raise ValueError(f"source must be {v1 - v0} int32, got {source.shape} {source.dtype}")
    lib.refresh_rows(ffi.from_buffer("uint8_t[]", kept),
                     pixels_pointer(image) + (v0 * image.strides[0] + 3 * u0),
                     image.strides[0], u1 - u0, v1 - v0, ffi.from_buffer("int32_t[]", source), source_of_kept)


class SeenWindow:
    """A window's pixels (an H x W x 3 copy) and their class bits, kept to recall rows
    from, with its place in the image (u0, v0, u1, v1) and the pointers the kernel
    reads them by."""

    __slots__ = ("place", "pixels", "classes", "pixels_pointer", "classes_pointer")

    def __init__(self, place: tuple[int, int, int, int], pixels: np.ndarray, classes: np.ndarray) -> None:
        u0, v0, u1, v1 = place
        if (pixels.shape != (v1 - v0, u1 - u0, 3) or classes.shape != pixels.shape[:2]
                or pixels.dtype != np.uint8 or classes.dtype != np.uint8):
            raise ValueError(f"expected the {v1 - v0} x {u1 - u0} x 3 pixels and {v1 - v0} x {u1 - u0} class bits "
                             f"of window {tuple(place)}, uint8, got {pixels.shape} {pixels.dtype} and "
                             f"{classes.shape} {classes.dtype}")
        self.place = tuple(place)
        self.pixels = np.ascontiguousarray(pixels)
        self.classes = np.ascontiguousarray(classes)
        self.pixels_pointer = ffi.from_buffer("uint8_t[]", self.pixels)
        self.classes_pointer = ffi.from_buffer("uint8_t[]", self.classes)


def pixels_pointer(image: np.ndarray):
    """The image's first pixel for the kernels (from the buffer where it is C-contiguous:
    a fifth of the cost of numpy's ctypes view)."""
    if image.flags.c_contiguous:
        return ffi.cast("const uint8_t *", ffi.from_buffer("uint8_t[]", image))
    return ffi.cast("const uint8_t *", image.ctypes.data)


def _check_image(image: np.ndarray) -> None:
    if image.ndim != 3 or image.shape[2] != 3 or image.strides[1:] != (3, 1) or image.dtype != np.uint8:
        raise ValueError(f"expected an HxWx3 uint8 BGR image with rows of adjacent pixels, "
                         f"got shape {image.shape} {image.dtype} strides {image.strides}")


def merge_windows(rects: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Overlapping rectangles joined until none overlap (window_components.c's
    merge_windows; the same as stages/windows.merge_rects, in one call)."""
    if len(rects) < 2:
        return list(rects)
    spec = int32_rows(rects)
    n = lib.merge_windows(ffi.from_buffer("int32_t[]", spec), len(spec))
    if n < 0:
        raise MemoryError(f"merge_windows: no scratch memory for {len(rects)} rectangles")
    return list(map(tuple, spec[:n].tolist()))


def clip_and_merge(rects: list[tuple[int, int, int, int]], width: int, height: int) -> list[tuple[int, int, int, int]]:
    """The rectangles clipped to a width x height image, those left empty dropped, the
    rest merged (merge_windows): stages/windows.window_rects in one C call."""
    if not rects:
        return []
    spec = int32_rows(rects)
    n = lib.clip_and_merge_windows(ffi.from_buffer("int32_t[]", spec), len(spec), width, height)
    if n < 0:
        raise MemoryError(f"merge_windows: no scratch memory for {len(spec)} rectangles")
    return list(map(tuple, spec[:n].tolist()))
