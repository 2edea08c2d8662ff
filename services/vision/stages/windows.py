"""Stage 2, windows: candidate rectangles → measured windows.

``window_rects`` clips the rectangles to the image, drops those left empty and
merges overlapping ones, so that each pixel is measured once (in C:
``window_components.clip_and_merge``; ``merge_rects`` is the same merge in Python,
the reference it is tested against). ``measure_windows`` measures them (with the
``measure`` it is given: stage 3's components, or anything with its signature) and
grows every window in which a component reaches an edge that is not the image's,
until the objects fit (at most MAX_WINDOW_GROWTH times), merging grown windows with
any they now meet; what the final windows hold is the frame's ``Found``. Which
sides a component reaches comes from the C call itself (stage 3's
``measure_reaching``) or, from a measure that gives the components, from
``reached_sides``.
"""
from __future__ import annotations

from typing import Callable

from fieldnav.services.vision.stages.blobs import WINDOW_PAD_PX, Blob, Found, Rect, clip, overlap
from fieldnav.services.vision.window_components import (SIDE_BOTTOM, SIDE_LEFT, SIDE_RIGHT, SIDE_TOP, clip_and_merge,
                                                         merge_windows)

MAX_WINDOW_GROWTH = 8   # times a window may grow to hold its whole object

# Measures non-overlapping windows inside the image: per window, its blobs and either
# the sides (SIDE_* bits) that a component reaches, other than the image's edges
# (WindowComponents.measure_reaching, in C), or every component kept for that test,
# also those too small to be blobs (WindowComponents.measure; ``reached_sides``).
Measure = Callable[[list[Rect]], list[tuple[Found, int | list[Blob]]]]


def merge_rects(rects: list[Rect]) -> list[Rect]:
    """Union overlapping rectangles until none overlap, so each pixel is measured once.
    A sweep along u finds the overlapping pairs; each round joins whole groups. (The
    reference: the pipeline's windows are merged the same way in C, merge_windows.)"""
    rects = list(rects)
    while True:
        parent = list(range(len(rects)))

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        order = sorted(range(len(rects)), key=lambda k: rects[k][0])
        joined = False
        for n, a in enumerate(order):
            a0, b0, a1, b1 = rects[a]
            for b in order[n + 1:]:
                c0, d0, _, d1 = rects[b]
                if c0 >= a1:
                    break  # sorted by u0: no later rectangle reaches back over a
                if d0 < b1 and b0 < d1:
                    parent[root(b)] = root(a)
                    joined = True
        if not joined:
            return rects
        groups: dict[int, Rect] = {}
        for k, r in enumerate(rects):
            g = root(k)
            q = groups.get(g, r)
            groups[g] = (min(q[0], r[0]), min(q[1], r[1]), max(q[2], r[2]), max(q[3], r[3]))
        rects = list(groups.values())


def window_rects(rects: list[Rect], width: int, height: int) -> list[Rect]:
    """The rectangles as windows of a width × height image: clipped to it, empty ones
    dropped, overlapping ones merged."""
    return clip_and_merge(rects, width, height)   # in C: clip, drop the empty, merge_windows


def reached_sides(rect: Rect, blobs: list[Blob], width: int, height: int) -> int:
    """The sides of window rect (SIDE_* bits) that any of the blobs reaches, other
    than the edges of the width × height image (what window_components.c gives)."""
    u0, v0, u1, v1 = rect
    sides = 0
    for blob in blobs:
        r0, s0, r1, s1 = blob.rect
        sides |= ((SIDE_LEFT if r0 == u0 and u0 > 0 else 0) | (SIDE_TOP if s0 == v0 and v0 > 0 else 0)
                  | (SIDE_RIGHT if r1 == u1 and u1 < width else 0) | (SIDE_BOTTOM if s1 == v1 and v1 < height else 0))
    return sides


def measure_windows(measure: Measure, rects: list[Rect], width: int, height: int, f: int) -> Found:
    """Measure every class in each window; a window with a component cut by its
    edge grows on that side (by 2f + WINDOW_PAD_PX, f the candidate grid's step) and
    is measured again (merged with any it now meets)."""
    pending = window_rects(rects, width, height)
    done: dict[Rect, Found] = {}
    step = 2 * f + WINDOW_PAD_PX
    for attempt in range(MAX_WINDOW_GROWTH + 1):
        regrow = []
        measured = measure(pending)
        if attempt == 0 and not any([sides for _, sides in measured]):   # nothing cut off: the usual frame
            return _merged([found for found, _ in measured])
        for rect, (found, sides) in zip(pending, measured):
            if not isinstance(sides, int):
                sides = reached_sides(rect, sides, width, height)
            if not sides:
                done[rect] = found
                continue
            # Each side a component reaches (and that is not the image's edge) moves out by a step.
            u0, v0, u1, v1 = rect
            grown = clip((u0 - step if sides & SIDE_LEFT else u0, v0 - step if sides & SIDE_TOP else v0,
                          u1 + step if sides & SIDE_RIGHT else u1, v1 + step if sides & SIDE_BOTTOM else v1),
                         width, height)
            if grown != rect and attempt < MAX_WINDOW_GROWTH:
                regrow.append(grown)
            else:
                done[rect] = found
        if not regrow:
            break
        # Grown windows may now meet finished ones: measure their union again.
        pending = merge_windows(regrow)
        while True:
            absorbed = [d for d in done if any(overlap(d, p) for p in pending)]
            if not absorbed:
                break
            for d in absorbed:
                del done[d]
            pending = merge_windows(pending + absorbed)
    return _merged(list(done.values()))


def _merged(founds: list[Found]) -> Found:
    """The windows' finds as one (as Found.add, window by window)."""
    total: dict[str, list[Blob]] = {}
    for found in founds:
        for name, blobs in found.blobs.items():
            total.setdefault(name, []).extend(blobs)
    return Found(total)
