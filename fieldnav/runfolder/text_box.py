"""Legible text on camera images: lines of coloured text on a translucent dark panel.

The camera floor is light grey and the obstacles are red, so plain text is hard
to read on some parts of the image and not others; a dark panel behind the text
(blended, so the scene under it stays visible) makes it readable everywhere.
OpenCV's Hershey fonts are ASCII only, hence "theta" spelled out, as the thesis's
own GUI did ("TetaRef").
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
FONT_SCALE = 0.45        # about 10 px cap height: legible at 640x480
LINE_GAP_PX = 6          # between text lines
PADDING_PX = 6           # between the panel edge and the text
PANEL_OPACITY = 0.62     # 0 = invisible panel, 1 = opaque
PANEL_GREY = 25           # grey level of the panel


COLUMN_GAP_PX = 10       # between a label and its right-aligned value


@dataclass(frozen=True)
class TextLine:
    """A label, and optionally a value printed right-aligned in a second column."""

    text: str
    color_bgr: tuple[int, int, int] = (240, 240, 240)
    value: str = ""


@lru_cache(maxsize=4096)
def _text_width(text: str, font_scale: float) -> int:
    # Cached: getTextSize costs ~20 µs, and labels repeat on every frame of a movie.
    return cv2.getTextSize(text, FONT, font_scale, 1)[0][0] if text else 0


def _columns(lines: list[TextLine], font_scale: float) -> tuple[int, int]:
    label_w = max(_text_width(line.text, font_scale) for line in lines)
    value_w = max(_text_width(line.value, font_scale) for line in lines)
    return label_w, value_w


@lru_cache(maxsize=16)
def _line_metrics(font_scale: float) -> tuple[int, int]:
    """Cap height and baseline: Hershey metrics depend on font and scale, not on the glyphs."""
    (_, h), baseline = cv2.getTextSize("Hg", FONT, font_scale, 1)
    return h, baseline


def text_block_size(lines: list[TextLine], font_scale: float = FONT_SCALE) -> tuple[int, int]:
    """Width and height in pixels of the panel that draw_text_block would draw."""
    if not lines:
        return 0, 0
    label_w, value_w = _columns(lines, font_scale)
    width = label_w + (COLUMN_GAP_PX + value_w if value_w else 0)
    cap_h, baseline = _line_metrics(font_scale)
    height = len(lines) * (cap_h + baseline + LINE_GAP_PX) - LINE_GAP_PX
    return width + 2 * PADDING_PX, height + 2 * PADDING_PX


def draw_text_block(image: np.ndarray, lines: list[TextLine], origin_px: tuple[int, int],
                    font_scale: float = FONT_SCALE) -> None:
    """Draw the lines, top-left corner at origin_px, clipped to the image, in place."""
    if not lines:
        return
    width, height = text_block_size(lines, font_scale)
    x0 = max(0, min(origin_px[0], image.shape[1] - width))
    y0 = max(0, min(origin_px[1], image.shape[0] - height))
    x1, y1 = min(image.shape[1], x0 + width), min(image.shape[0], y0 + height)
    region = image[y0:y1, x0:x1]
    # Blending with a uniform grey panel is a scale and an offset, done in place.
    cv2.convertScaleAbs(region, region, 1.0 - PANEL_OPACITY, PANEL_OPACITY * PANEL_GREY)
    cap_h, baseline = _line_metrics(font_scale)
    value_right = x0 + width - PADDING_PX
    y = y0 + PADDING_PX
    for line in lines:
        cv2.putText(image, line.text, (x0 + PADDING_PX, y + cap_h), FONT, font_scale,
                    line.color_bgr, 1, cv2.LINE_AA)
        if line.value:
            u = value_right - _text_width(line.value, font_scale)
            cv2.putText(image, line.value, (u, y + cap_h), FONT, font_scale,
                        line.color_bgr, 1, cv2.LINE_AA)
        y += cap_h + baseline + LINE_GAP_PX
