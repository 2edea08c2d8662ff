"""The emulated overhead camera: draws the field as the thesis's camera saw it.

Thesis 3.3: a light floor, an orange goal, red obstacles and robots whose dark top
plate carries a green patch behind and a blue patch ahead of the centre. The camera
is orthographic and looks straight down at the field centre, so
u = (W-1)/2 + x/mm_per_px and v = (H-1)/2 - y/mm_per_px (pixel centres at integers, as in
OpenCV moments: the field origin is the image's geometric centre, ``image_centre_px``).
One of several cameras (scene ``[[cameras]]``, a ``CameraView``) looks down at its own
centre c instead: u = (W-1)/2 + (x - c_x)/mm_per_px, v = (H-1)/2 - (y - c_y)/mm_per_px,
its W x H its own.

Camera effects, from ``scene.camera``: a lighting gain map (global brightness, a
linear gradient left to right, vignetting towards the corners), Gaussian optical
blur and Gaussian sensor noise.

Speed (this runs inside a lockstep simulation that must stay >100x real time):

- Everything that does not move (floor, lighting, static obstacles, goal) is drawn,
  lit and blurred once, at construction.
- Shapes that vision measures (patches, goal, obstacles) are drawn 4x supersampled
  and area-averaged down, so edges carry partial coverage and sub-pixel positions
  are measurable. Only the windows around moving things are redrawn each frame.
  Robots (body and patches) are blended discs with analytic edge coverage, drawn
  straight at output resolution (Renderer._blend_disc). Moving obstacles are
  painted into the redrawn windows supersampled, like the static ones. A frame is
  those windows (draw_moving) pasted onto the static scene (compose); the per-pixel
  blending and exposure are C (render_kernels.c), the same arithmetic as numpy's.
- Sensor noise: generating 640x480x3 Gaussian samples costs ~20 ms, so a bank of
  ``noise_bank_size`` noise layers is made once from the seed: one field of noise a
  little larger than the frame, each layer a different shifted window of it (so
  a layer's noise at a pixel is independent of another layer's at that pixel, and
  the bank costs one frame's worth of samples, not noise_bank_size). Each frame
  uses one layer, picked by hashing (seed, t_s), so a frame is a pure function of
  its inputs.
  The static scene is stored once per layer with that layer's noise already added;
  redrawn windows add the same layer's noise, so they join the background seamlessly.
  The price: noise repeats among noise_bank_size patterns instead of being fresh
  every frame. Vision does not average across frames, so this does not flatter it.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import cv2
import numpy as np

from fieldnav._render_kernels import ffi, lib
from fieldnav.core.geometry import image_centre_px
from fieldnav.core.scene import CameraView, ObstacleShape, Scene
from fieldnav.services.vision.config import MarkerConfig

SUPERSAMPLE = 4          # drawing resolution per output pixel, each axis (a power of 2)
SUBPIXEL_BITS = 4        # fixed-point fraction bits passed to OpenCV's fillPoly
CIRCLE_SAGITTA_PX = 0.1  # max gap between a drawn circle and its polygon, supersampled px
WINDOW_PAD_PX = 2        # beyond an object's bounding box, for edge coverage
NOISE_SHIFT_RANGE_PX = 64  # noise layers are windows of one noise field shifted by up to this

# fillPoly fills every pixel whose centre lies on the outline, so a filled shape is
# half a (supersampled) pixel larger on each side; circles are drawn that much smaller.
FILL_GROWTH_PX = 0.5     # supersampled pixels
MASK_INSIDE = 255        # a supersampled pixel a shape covers, on its mask


def _splitmix64(x: int) -> int:
    """A well-mixed 64-bit hash (Steele et al., SplitMix64), to pick noise layers."""
    x = (x + 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & 0xFFFFFFFFFFFFFFFF
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & 0xFFFFFFFFFFFFFFFF
    return x ^ (x >> 31)


def _pose_of(robot) -> tuple[float, float, float, int | None]:
    """(x_mm, y_mm, theta_rad, robot id or None) of a tuple or a pose/truth object."""
    if isinstance(robot, (tuple, list)):
        x, y, theta = robot[:3]
        return float(x), float(y), float(theta), (int(robot[3]) if len(robot) > 3 else None)
    rid = getattr(robot, "robot_id", getattr(robot, "id", None))
    return float(robot.x_mm), float(robot.y_mm), float(robot.theta_rad), rid


@functools.lru_cache(maxsize=4)
def lighting_gain(width: int, height: int, brightness: float, gradient: float, vignette: float) -> np.ndarray:
    """Per-pixel gain, HxWx3 float32 (one per channel, as cv2.multiply wants); read-only,
    and kept for the next scene with the same camera (a new world of a benchmark).

    gain = brightness · (1 + gradient·(u/(W-1) - 1/2)) · (1 - vignette·(r/r_corner)²),
    r the distance from the image centre: the gradient changes brightness by the
    fraction ``gradient`` from the left edge to the right edge; the corners are
    darkened by the fraction ``vignette``.
    """
    u = np.arange(width, dtype=np.float32)
    v = np.arange(height, dtype=np.float32)
    uc, vc = (width - 1) / 2.0, (height - 1) / 2.0
    ramp = 1.0 + gradient * (u / max(1, width - 1) - 0.5)
    r2 = ((u[None, :] - uc) ** 2 + (v[:, None] - vc) ** 2) / (uc ** 2 + vc ** 2)
    gain = brightness * ramp[None, :] * (1.0 - vignette * r2)
    gain = np.repeat(gain.astype(np.float32)[:, :, None], 3, axis=2)
    gain.flags.writeable = False
    return gain


@functools.lru_cache(maxsize=2)
def noise_bank(seed: int, width: int, height: int, sigma: float, size: int) -> tuple[np.ndarray, ...]:
    """``size`` layers of sensor noise for a width x height frame (module text), int16,
    read-only: windows of one field of N(0, sigma²) samples drawn from the seed. Kept for
    the next scene with the same camera and seed: the samples cost more than drawing
    the rest of a scene."""
    pad = NOISE_SHIFT_RANGE_PX
    rng = np.random.default_rng(seed)
    field = np.rint(rng.standard_normal((height + pad, width + pad, 3), np.float32) * sigma).astype(np.int16)
    field.flags.writeable = False
    shifts = [((k * 37) % pad, (k * 23) % pad) for k in range(max(1, size))]
    return tuple(field[dy:dy + height, dx:dx + width] for dy, dx in shifts)


DISC_SUBPIXEL_STEPS = lib.DISC_SUBPIXEL_STEPS  # disc centres are placed to 1/16 px (0.19 mm at 3 mm/px); render_kernels.h


@functools.lru_cache(maxsize=4096)
def disc_coverage(radius_px: float, fu: int, fv: int) -> np.ndarray:
    """Coverage of a disc centred (fu, fv)/DISC_SUBPIXEL_STEPS px right of and below a
    pixel centre, for the square of pixels around it: (2R+3)x(2R+3)x1 float32.

    Coverage is clip(r + 1/2 - d, 0, 1), d the distance from a pixel centre to the disc
    centre: exact for a straight edge and radially symmetric.
    """
    reach = int(math.ceil(radius_px)) + 1
    offsets = np.arange(-reach, reach + 1, dtype=np.float32)
    du = offsets - np.float32(fu / DISC_SUBPIXEL_STEPS)
    dv = offsets - np.float32(fv / DISC_SUBPIXEL_STEPS)
    distance = np.sqrt(du[None, :] ** 2 + dv[:, None] ** 2)
    return np.clip(np.float32(radius_px + 0.5) - distance, 0.0, 1.0)[:, :, None]


@dataclass
class FrameCanvas:
    """A frame buffer drawn into again and again, with what it holds: a renderer that
    finds its own static scene with the same noise layer in it restores only the
    windows the last frame drew over, not the whole frame."""

    image: np.ndarray
    renderer: "Renderer | None" = None   # whose static scene the image holds, if any
    layer: int = -1                      # ... with which noise layer
    drawn: list[tuple[int, int, int, int]] = field(default_factory=list)  # u0, v0, u1, v1 drawn over it

    def holds(self, renderer: "Renderer", layer: int) -> bool:
        return self.renderer is renderer and self.layer == layer


class CanvasBank:
    """One FrameCanvas per noise layer, made on first use and drawn into again and again:
    a frame on the canvas that last held its layer restores only the windows drawn since,
    and no frame pays for a fresh buffer (a page fault per 4 KiB on first use). A frame
    drawn on a bank's canvas is overwritten when its layer comes round again."""

    def __init__(self, shape: tuple[int, int, int]) -> None:
        self.shape = shape
        self._by_layer: dict[int, FrameCanvas] = {}

    def canvas(self, layer: int) -> FrameCanvas:
        canvas = self._by_layer.get(layer)
        if canvas is None:
            canvas = self._by_layer[layer] = FrameCanvas(np.empty(self.shape, np.uint8))
        return canvas


def paint_onto(low: np.ndarray, mask: np.ndarray, bgr, at: tuple[int, int] = (0, 0)) -> None:
    """Paints bgr onto the HxW part of a uint8 BGR canvas (rows may be strided) whose top-left
    pixel is at = (u, v), where a (SUPERSAMPLE·H) x (SUPERSAMPLE·W) uint8 mask is set, in
    place: exactly what upsampling that part by SUPERSAMPLE (nearest), filling bgr where the
    mask is set and halving back down with OpenCV's 2x area average (cv2.INTER_AREA, the
    cheaper steps) gives, without the supersampled colour canvas (render_kernels.c)."""
    height, width = mask.shape[0] // SUPERSAMPLE, mask.shape[1] // SUPERSAMPLE
    u0, v0 = at
    if not (low.dtype == np.uint8 and low.ndim == 3 and low.shape[2] == 3 and low.strides[1:] == (3, 1)
            and 0 <= u0 and u0 + width <= low.shape[1] and 0 <= v0 and v0 + height <= low.shape[0]
            and mask.dtype == np.uint8 and mask.shape == (SUPERSAMPLE * height, SUPERSAMPLE * width)
            and mask.strides[1] == 1):
        raise ValueError(f"paint_onto: needs an HxWx3 uint8 canvas holding its part at {at} and a {SUPERSAMPLE}x "
                         f"uint8 mask of the part, got {low.shape} {low.dtype} and {mask.shape} {mask.dtype}")
    if lib.paint_supersampled(_address(low, "uint8_t *") + (v0 * low.strides[0] + 3 * u0), width, height,
                              low.strides[0], _address(mask, "const uint8_t *"), mask.strides[0], SUPERSAMPLE, *bgr):
        raise ValueError(f"paint_onto: the kernel paints 4x supersampled masks, not {SUPERSAMPLE}x")


def _address(array: np.ndarray, ctype: str):
    """The array's first element as a C pointer (the array must outlive its use)."""
    if array.flags.c_contiguous:   # the cheap way (__array_interface__ builds a dict each time)
        return ffi.cast(ctype, ffi.from_buffer(array))
    return ffi.cast(ctype, array.ctypes.data)


def blend_onto(canvas: np.ndarray, coverage: np.ndarray, u0: int, v0: int, bgr) -> None:
    """Blends bgr onto a contiguous HxWx3 uint8 canvas through a square coverage map
    (SxSx1 float32) whose top-left corner lies at canvas pixel (u0, v0), clipped to the
    canvas, in place: exactly ``p + coverage * (bgr - p) + 0.5`` in float32, truncated."""
    height, width = canvas.shape[:2]
    size = coverage.shape[0]
    if not (canvas.flags.c_contiguous and canvas.shape[2:] == (3,) and canvas.dtype == np.uint8
            and coverage.flags.c_contiguous and coverage.shape[:2] == (size, size) and coverage.dtype == np.float32):
        raise ValueError(f"blend_onto: needs a contiguous HxWx3 uint8 canvas and SxS float32 coverage, got "
                         f"{canvas.shape} {canvas.dtype} and {coverage.shape} {coverage.dtype}")
    lib.blend_coverage(ffi.from_buffer("uint8_t[]", canvas), width, height, canvas.strides[0],
                       ffi.from_buffer("float[]", coverage), size, u0, v0, *bgr)


def expose_into(out: np.ndarray, low: np.ndarray, gain: np.ndarray, noise: np.ndarray | None) -> None:
    """out = saturate(saturate(rint(low · gain)) + noise): exactly what cv2.multiply(low,
    gain, dtype=CV_8U) and then cv2.add(lit, noise, dtype=CV_8U) give, for HxWx3 windows
    whose rows may be strided."""
    height, width = out.shape[:2]
    for array in (out, low, gain) + (() if noise is None else (noise,)):
        assert array.shape == (height, width, 3) and array.strides[1:] == (3 * array.itemsize, array.itemsize)
    assert gain.dtype == np.float32 and (noise is None or noise.dtype == np.int16)
    lib.expose(_address(low, "const uint8_t *"), low.strides[0], _address(gain, "const float *"), gain.strides[0] // 4,
               ffi.NULL if noise is None else _address(noise, "const int16_t *"),
               0 if noise is None else noise.strides[0] // 2,
               _address(out, "uint8_t *"), out.strides[0], width, height)


@dataclass
class FramePatches:
    """A frame as its difference from the static scene (Renderer.draw_moving)."""

    layer: int                                                    # noise layer of the static scene
    windows: list[tuple[tuple[int, int, int, int], np.ndarray]]   # (u0, v0, u1, v1), HxWx3 pixels


class Renderer:
    """Renders camera frames of one scene; deterministic for a seed."""

    def __init__(self, scene: Scene, marker: MarkerConfig, seed: int = 0, noise_bank_size: int = 8,
                 view: CameraView | None = None):
        cam = scene.camera
        self.scene = scene
        self.marker = marker
        self.seed = int(seed)
        self.view = view or CameraView("cam0", (0.0, 0.0), cam.width_px, cam.height_px)
        self.width, self.height = self.view.width_px, self.view.height_px
        self.mm_per_px = cam.mm_per_px
        # The pixel under the field origin (pixel centres at integers, image_centre_px).
        centre_u, centre_v = image_centre_px(self.width, self.height)
        self._origin_u = centre_u - self.view.centre_mm[0] / self.mm_per_px
        self._origin_v = centre_v + self.view.centre_mm[1] / self.mm_per_px
        self._circles: dict[int, np.ndarray] = {}  # vertex count → unit circle
        self._moving = tuple(o for o in scene.obstacles if o.motion is not None)
        static = tuple(o for o in scene.obstacles if o.motion is None)

        self._gain = lighting_gain(self.width, self.height, cam.brightness, cam.gradient, cam.vignette)
        self._blur_sigma_px = cam.blur_px
        # GaussianBlur's kernel reaches ~3 sigma; windows carry that much context.
        self._blur_radius_px = int(math.ceil(3.0 * cam.blur_px)) if cam.blur_px > 0 else 0

        # The static scene, unlit, at output resolution: the canvas that moving things
        # are drawn on. Each shape is supersampled in its own bounding box only.
        self._static_low = np.empty((self.height, self.width, 3), np.uint8)
        self._static_low[0] = cam.floor_bgr
        self._static_low[1:] = self._static_low[0]   # row by row: numpy fills 3-byte pixels one by one
        if scene.goal is not None:
            self._paint_circle(self._static_low, (0, 0), scene.goal, scene.goal_radius_mm, marker.goal_bgr)
        for obstacle in static:
            self._paint_obstacle(self._static_low, (0, 0), obstacle)

        if cam.noise_sigma > 0:
            self._noise = list(noise_bank(self.seed, self.width, self.height, float(cam.noise_sigma), noise_bank_size))
        else:
            self._noise = [None]
        # C pointers to the gain and each noise layer, made once: a window is exposed every frame.
        self._gain_ptr = _address(self._gain, "const float *")
        self._static_low_ptr = _address(self._static_low, "const uint8_t *")
        self._noise_ptrs = [ffi.NULL if n is None else _address(n, "const int16_t *") for n in self._noise]
        # The static scene blurred, and with each noise layer, made when first composed
        # on: a process that only draws what moves (the lockstep runner's) never needs them.
        self._static_blurred: np.ndarray | None = None
        self._static_frames: list[np.ndarray | None] = [None] * len(self._noise)
        self._painted_last: dict = {}   # the last frame's windows with obstacles painted (_painted)

    # --- geometry -------------------------------------------------------------------

    def to_pixel(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        return self._origin_u + x_mm / self.mm_per_px, self._origin_v - y_mm / self.mm_per_px

    def _hi_points(self, origin_px: tuple[int, int], points_mm: np.ndarray) -> np.ndarray:
        """Field mm → supersampled pixel coordinates (float) in a canvas whose pixel (0, 0)
        is output pixel origin_px. Output pixel u covers supersampled pixels s·u … s·u+s-1,
        whose centre is s·u + (s-1)/2."""
        s = SUPERSAMPLE
        offset = np.array([s * (self._origin_u - origin_px[0]) + (s - 1) / 2.0,
                           s * (self._origin_v - origin_px[1]) + (s - 1) / 2.0])
        return offset + points_mm * np.array([s / self.mm_per_px, -s / self.mm_per_px])

    @staticmethod
    def _fill(mask: np.ndarray, points_hi: np.ndarray) -> None:
        """Marks the supersampled pixels inside an outline (supersampled px) on a mask."""
        fixed = (points_hi * (1 << SUBPIXEL_BITS)).astype(np.int32)
        cv2.fillPoly(mask, [fixed], MASK_INSIDE, cv2.LINE_8, SUBPIXEL_BITS)

    def _unit_circle(self, radius_hi: float) -> np.ndarray:
        """Vertices of a unit circle, enough that the polygon strays < 0.1 supersampled px."""
        n = max(16, int(math.ceil(math.pi / math.acos(max(-1.0, 1.0 - CIRCLE_SAGITTA_PX / max(radius_hi, 1.0))))))
        if n not in self._circles:
            a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
            self._circles[n] = np.column_stack((np.cos(a), np.sin(a)))
        return self._circles[n]

    def _circle_outline_hi(self, origin_px, centre_mm, radius_mm: float) -> np.ndarray:
        """A circle's polygon in supersampled px of a canvas at origin_px, FILL_GROWTH_PX smaller."""
        centre_hi = self._hi_points(origin_px, np.asarray(centre_mm, dtype=float))
        radius_hi = max(0.0, radius_mm * SUPERSAMPLE / self.mm_per_px - FILL_GROWTH_PX)
        return centre_hi + radius_hi * self._unit_circle(radius_hi)

    def _blend_disc(self, low: np.ndarray, origin_px: tuple[int, int], centre_mm, radius_mm: float, bgr) -> None:
        """An anti-aliased disc blended onto an output-resolution canvas.

        Each pixel takes the disc's colour in proportion to its coverage (disc_coverage),
        so the disc's centroid stays where the disc is (what vision measures). Some 5x
        cheaper than supersampling the window, and what makes a moving robot cheap to draw.
        """
        u, v = self.to_pixel(*centre_mm)
        u, v = u - origin_px[0], v - origin_px[1]
        r = radius_mm / self.mm_per_px
        # The centre, snapped to 1/DISC_SUBPIXEL_STEPS px so that coverage masks can be reused.
        iu, fu = divmod(round(u * DISC_SUBPIXEL_STEPS), DISC_SUBPIXEL_STEPS)
        iv, fv = divmod(round(v * DISC_SUBPIXEL_STEPS), DISC_SUBPIXEL_STEPS)
        coverage = disc_coverage(r, fu, fv)
        reach = (coverage.shape[0] - 1) // 2
        blend_onto(low, coverage, iu - reach, iv - reach, bgr)

    def _robot_discs(self, pose) -> list[tuple[tuple[float, float], float, tuple]]:
        """A robot's discs in drawing order, each (centre_mm, radius_mm, bgr): body, then its
        patches (thesis 3.3.1 marker)."""
        m = self.marker
        x, y, theta, rid = pose
        c, s = math.cos(theta), math.sin(theta)
        discs = [((x, y), m.body_radius_mm, m.body_bgr),
                 ((x - m.patch_offset_mm * c, y - m.patch_offset_mm * s), m.patch_radius_mm, m.rear_patch_bgr),
                 ((x + m.patch_offset_mm * c, y + m.patch_offset_mm * s), m.patch_radius_mm, m.front_patch_bgr)]
        id_bgr = m.id_patch_bgr(rid)
        if id_bgr is not None:  # to the left of the heading
            discs.append(((x - m.id_patch_offset_mm * s, y + m.id_patch_offset_mm * c), m.id_patch_radius_mm, id_bgr))
        if m.id_pattern is not None:  # the robot's id pattern (vision/id_patterns.py), in its own frame
            discs += [((x + ahead * c - left * s, y + ahead * s + left * c), m.id_pattern.radius_mm, bgr)
                      for ahead, left, bgr in m.id_pattern.dots_of(rid)]
        return discs

    def _draw_robot(self, low: np.ndarray, origin_px: tuple[int, int], pose) -> None:
        """A robot on an output-resolution (unlit) canvas whose pixel (0, 0) is output
        pixel origin_px: its discs, anti-aliased (_blend_disc). draw_moving draws them in C
        (blend_discs, discs_exposed), the same arithmetic."""
        for centre_mm, radius_mm, bgr in self._robot_discs(pose):
            self._blend_disc(low, origin_px, centre_mm, radius_mm, bgr)

    def _paint(self, low: np.ndarray, origin_px: tuple[int, int], bbox_px, outline_hi, bgr) -> None:
        """Paint a shape supersampled onto the part of an output-resolution canvas under
        bbox_px (output pixels u0, v0, u1, v1): outline_hi(hi_origin_px) is its outline in
        the supersampled px of that part. What nearest upsampling of the part, filling the
        shape and area averaging back down gives (paint_onto): every untouched pixel stays
        as it was, and only the shape's edges gain partial coverage."""
        h, w = low.shape[:2]
        a0, b0 = max(0, int(math.floor(bbox_px[0])) - 1 - origin_px[0]), max(0, int(math.floor(bbox_px[1])) - 1 - origin_px[1])
        a1, b1 = min(w, int(math.ceil(bbox_px[2])) + 2 - origin_px[0]), min(h, int(math.ceil(bbox_px[3])) + 2 - origin_px[1])
        if a0 >= a1 or b0 >= b1:
            return
        mask = np.zeros(((b1 - b0) * SUPERSAMPLE, (a1 - a0) * SUPERSAMPLE), np.uint8)
        self._fill(mask, outline_hi((origin_px[0] + a0, origin_px[1] + b0)))
        paint_onto(low, mask, bgr, at=(a0, b0))

    def _paint_circle(self, low: np.ndarray, origin_px, centre_mm, radius_mm: float, bgr) -> None:
        bbox = self._bbox_px((centre_mm,), radius_mm)
        self._paint(low, origin_px, bbox, lambda o: self._circle_outline_hi(o, centre_mm, radius_mm), bgr)

    def _paint_obstacle(self, low: np.ndarray, origin_px, obstacle: ObstacleShape) -> None:
        if obstacle.kind == "circle":
            self._paint_circle(low, origin_px, obstacle.center_mm, obstacle.radius_mm, self.marker.obstacle_bgr)
            return
        vertices = np.asarray(obstacle.vertices_mm, dtype=float)
        self._paint(low, origin_px, self._bbox_px(obstacle.vertices_mm), lambda o: self._hi_points(o, vertices),
                    self.marker.obstacle_bgr)

    def _bbox_px(self, points_mm: Sequence[tuple[float, float]], radius_mm: float = 0.0) -> tuple[float, float, float, float]:
        """Pixel bounds (u0, v0, u1, v1) of points grown by a radius; in plain floats, as
        to_pixel: a few points each frame, where numpy's per-call cost would dominate."""
        us = [self._origin_u + x / self.mm_per_px for x, _ in points_mm]
        vs = [self._origin_v - y / self.mm_per_px for _, y in points_mm]
        r = radius_mm / self.mm_per_px
        return min(us) - r, min(vs) - r, max(us) + r, max(vs) + r

    # --- image formation ------------------------------------------------------------

    def _blur(self, low: np.ndarray) -> np.ndarray:
        """An unlit canvas blurred as the optics blur it. The blur comes before the
        lighting gain (the reverse of the optics) because it is cheaper in this order;
        the gain changes by well under 1 % across a blur kernel, so the difference is
        below one grey level."""
        if not self._blur_radius_px:
            return low
        k = 2 * self._blur_radius_px + 1
        return cv2.GaussianBlur(low, (k, k), self._blur_sigma_px, borderType=cv2.BORDER_REPLICATE)

    def _static_frame(self, layer: int) -> np.ndarray:
        """The static scene, lit, with noise layer ``layer`` (made on first use)."""
        static = self._static_frames[layer]
        if static is None:
            if self._static_blurred is None:
                self._static_blurred = self._blur(self._static_low)
            static = self._static_frames[layer] = np.empty_like(self._static_blurred)
            expose_into(static, self._static_blurred, self._gain, self._noise[layer])
        return static

    def noise_layer(self, t_s: float) -> int:
        """Which of the noise bank's layers the frame at t_s carries."""
        t_us = int(round(t_s * 1e6)) & 0xFFFFFFFFFFFFFFFF
        return _splitmix64(self.seed * 0x100000001B3 ^ t_us) % len(self._noise)

    def _moving_items(self, poses, moving: Sequence[ObstacleShape]) -> list[tuple[tuple[int, int, int, int], object]]:
        """Each moving thing with the pixel rectangle [u0, u1) × [v0, v1) it changes."""
        items = []
        body_px = self.marker.body_radius_mm / self.mm_per_px
        for pose in poses:
            u, v = self.to_pixel(pose[0], pose[1])
            items.append(((u - body_px, v - body_px, u + body_px, v + body_px), pose))
        for o in moving:
            if o.kind == "circle":
                items.append((self._bbox_px((o.center_mm,), o.radius_mm), o))
            else:
                items.append((self._bbox_px(o.vertices_mm), o))
        return self._clipped(items)

    def _clipped(self, items) -> list[tuple[tuple[int, int, int, int], object]]:
        """Rectangles grown by the pad and the blur, in whole pixels, clipped to the frame."""
        pad = WINDOW_PAD_PX + self._blur_radius_px
        out = []
        for (u0, v0, u1, v1), thing in items:
            u0, v0 = max(0, int(math.floor(u0)) - pad), max(0, int(math.floor(v0)) - pad)
            u1, v1 = min(self.width, int(math.ceil(u1)) + pad + 1), min(self.height, int(math.ceil(v1)) + pad + 1)
            if u0 < u1 and v0 < v1:
                out.append(((u0, v0, u1, v1), thing))
        return out

    def render(self, robots: Iterable, t_s: float, out: np.ndarray | FrameCanvas | CanvasBank | None = None,
               ball=None) -> np.ndarray:
        """One frame, HxWx3 uint8 BGR, of the robots at the given poses at time t_s.

        robots: (x_mm, y_mm, theta_rad[, robot_id]) tuples or objects with x_mm, y_mm,
        theta_rad (and robot_id or id); the id picks the robot's id patch, if any.
        out: an HxWx3 uint8 array to draw into instead of a new one, or a FrameCanvas,
        which also saves restoring what has not changed, or a CanvasBank (its canvas
        for the frame's noise layer).
        """
        return self.compose(self.draw_moving(robots, t_s, ball), out)

    def draw_moving(self, robots: Iterable, t_s: float, ball=None) -> FramePatches:
        """What the frame at t_s has over the static scene: its noise layer, and a
        window (lit, blurred and noisy, as the camera sees it) around each moving thing.
        Composing them onto the static scene (compose) gives the frame; drawing and
        composing may happen in different processes, on renderers of the same scene."""
        poses = [_pose_of(r) for r in robots]
        items = self._moving_items(poses, [o.at(t_s) for o in self._moving])
        if ball is not None:   # anything with x_mm, y_mm, radius_mm (field_emu/ball.py BallState)
            items += self._clipped([(self._bbox_px(((ball.x_mm, ball.y_mm),), ball.radius_mm), ball)])
        # Obstacles are drawn before robots: a robot that touches an obstacle is on top.
        items.sort(key=lambda item: isinstance(item[1], tuple))
        layer = self.noise_layer(t_s)
        margin = self._blur_radius_px
        windows = []
        painted: dict = {}     # this frame's _painted windows
        for (u0, v0, u1, v1), _ in items:
            # Draw with blur context around the window, then keep only the window.
            a0, b0 = max(0, u0 - margin), max(0, v0 - margin)
            a1, b1 = min(self.width, u1 + margin), min(self.height, v1 + margin)
            inside = [thing for (p0, q0, p1, q1), thing in items if p0 < a1 and a0 < p1 and q0 < b1 and b0 < q1]
            obstacles = [t for t in inside if isinstance(t, ObstacleShape)]
            # The ball: goal orange, told from the goal by its size (vision config [ball]); robots on top.
            discs = [((t.x_mm, t.y_mm), t.radius_mm, self.marker.goal_bgr)
                     for t in inside if not isinstance(t, (tuple, ObstacleShape))]
            for pose in (t for t in inside if isinstance(t, tuple)):
                discs += self._robot_discs(pose)
            # What the discs are drawn on (never itself drawn on: static, or kept for the next frame).
            low = self._painted(painted, (a0, b0, a1, b1), obstacles) if obstacles else self._static_low[b0:b1, a0:a1]
            pixels = np.empty((v1 - v0, u1 - u0, 3), np.uint8)
            if margin:
                low = low.copy()
                self._blend_discs(low, (a0, b0), discs)
                self._expose_window(pixels, self._blur(low)[v0 - b0:v1 - b0, u0 - a0:u1 - a0], u0, v0, layer)
            else:   # no blur: the window is what it draws on, discs and exposure in one pass
                self._discs_exposed(pixels, low, u0, v0, discs, layer)
            windows.append(((u0, v0, u1, v1), pixels))
        self._painted_last = painted
        return FramePatches(layer, windows)

    def _painted(self, painted: dict, window: tuple[int, int, int, int], obstacles: list[ObstacleShape]) -> np.ndarray:
        """The static scene's unlit window (u0, v0, u1, v1) with these obstacles painted on
        (_paint_obstacle), read-only; noted in painted for the next frame, which takes it
        from there if it paints the same obstacles in the same window: a moving obstacle that
        has stopped (or not started) is painted once, not every frame."""
        key = (window, tuple(obstacles))
        low = self._painted_last.get(key)
        if low is None:
            a0, b0, a1, b1 = window
            low = self._static_low[b0:b1, a0:a1].copy()
            for obstacle in obstacles:
                self._paint_obstacle(low, (a0, b0), obstacle)
            low.flags.writeable = False
        painted[key] = low
        return low

    def _disc_array(self, discs):
        """Discs (centre_mm, radius_mm, bgr) as the C kernels take them: DISC_FIELDS doubles each."""
        return ffi.new("double[]", [value for (x, y), radius_mm, (b, g, r) in discs
                                    for value in (x, y, radius_mm, b, g, r)])

    def _blend_discs(self, low: np.ndarray, origin_px: tuple[int, int], discs) -> None:
        """_blend_disc of each disc in turn onto a contiguous canvas, in one C call."""
        height, width = low.shape[:2]
        lib.blend_discs(_address(low, "uint8_t *"), width, height, low.strides[0], origin_px[0], origin_px[1],
                        self._origin_u, self._origin_v, self.mm_per_px, self._disc_array(discs), len(discs))

    def _discs_exposed(self, out: np.ndarray, low: np.ndarray, u0: int, v0: int, discs, layer: int) -> None:
        """out = the window of the frame at (u0, v0) that low (unlit, rows may be strided) covers,
        with the discs blended on (_blend_disc), then exposed (_expose_window): one C pass."""
        height, width = out.shape[:2]
        gain_row = self._gain.strides[0] // self._gain.itemsize
        noise = self._noise[layer]
        noise_row = 0 if noise is None else noise.strides[0] // noise.itemsize
        noise_ptr = self._noise_ptrs[layer]
        if low.base is self._static_low:   # a window of it: its pointer from the one made once
            low_ptr = self._static_low_ptr + (v0 * low.strides[0] + 3 * u0)
        else:
            low_ptr = _address(low, "const uint8_t *")
        lib.discs_exposed(low_ptr, low.strides[0], width, height, u0, v0,
                          self._origin_u, self._origin_v, self.mm_per_px, self._disc_array(discs), len(discs),
                          self._gain_ptr + (v0 * gain_row + 3 * u0), gain_row,
                          noise_ptr if noise is None else noise_ptr + (v0 * noise_row + 3 * u0), noise_row,
                          _address(out, "uint8_t *"), out.strides[0])

    def _expose_window(self, out: np.ndarray, low: np.ndarray, u0: int, v0: int, layer: int) -> None:
        """expose_into for the window of the frame at (u0, v0) that out and low cover,
        with this renderer's gain and noise layer, through their pointers made once."""
        height, width = out.shape[:2]
        gain_row = self._gain.strides[0] // self._gain.itemsize
        noise = self._noise[layer]
        noise_row = 0 if noise is None else noise.strides[0] // noise.itemsize
        noise_ptr = self._noise_ptrs[layer]
        lib.expose(_address(low, "const uint8_t *"), low.strides[0], self._gain_ptr + (v0 * gain_row + 3 * u0), gain_row,
                   noise_ptr if noise is None else noise_ptr + (v0 * noise_row + 3 * u0), noise_row,
                   _address(out, "uint8_t *"), out.strides[0], width, height)

    def compose(self, patches: FramePatches, out: np.ndarray | FrameCanvas | CanvasBank | None = None) -> np.ndarray:
        """The frame: the static scene with the patches' noise layer, the patches pasted on."""
        if isinstance(out, CanvasBank):
            out = out.canvas(patches.layer)
        static = self._static_frame(patches.layer)
        if out is None:
            frame = static.copy()
        elif isinstance(out, FrameCanvas):
            frame = out.image
            if out.holds(self, patches.layer):
                for u0, v0, u1, v1 in out.drawn:
                    frame[v0:v1, u0:u1] = static[v0:v1, u0:u1]
            else:
                np.copyto(frame, static)
            out.renderer, out.layer, out.drawn = self, patches.layer, [rect for rect, _ in patches.windows]
        else:
            frame = out
            np.copyto(frame, static)
        for (u0, v0, u1, v1), pixels in patches.windows:
            frame[v0:v1, u0:u1] = pixels
        return frame
