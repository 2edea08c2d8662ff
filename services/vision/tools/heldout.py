"""Held-out camera frames: a second, independent way of drawing the field, for
measuring vision on images the project's own emulated camera did not make.

Nothing here comes from ``services/field_emu`` (the emulated camera): the scene is
drawn with OpenCV's polygon and circle fill on a 4× supersampled canvas and
area-averaged down, then lit, blurred, speckled and compressed with effects a real
camera over a real floor brings (issue #15):

- light falling off towards one side of the view to 40 % of its brightest;
- a warm or a cool colour cast of the light over a grey, beige or pinkish floor;
- linear motion blur 5–9 px long in a random direction;
- sensor noise of σ 8 grey levels;
- JPEG compression at quality 40 (chroma subsampled, blocks, ringing);
- a scale anywhere from 2 to 4.5 mm per pixel;
- robots touching each other, robots at the image edge (some with a patch cut by
  it), specular spots (small saturated white highlights) on patches and objects;
- 1 to 11 robots; and every effect at once.

The painted colours are the vision configuration's (``[marker]``), the robots' top
plate a dark disc with the rear (green) and front (blue) patch; the goal an orange
disc, obstacles red circles, rectangles and L shapes. Each frame comes with its
ground truth (``HeldoutFrame``). Everything is a pure function of the condition and
the seed. Pixel centres are on integers and the field origin is the image's
geometric centre, ((W - 1)/2, (H - 1)/2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from fieldnav.services.vision.config import MarkerConfig

IMAGE_PX = (640, 480)          # width, height of every held-out frame
SUPERSAMPLE = 4                # canvas pixels per image pixel, each way
DRAW_SHIFT = 4                 # fractional bits of OpenCV's drawing coordinates
PLAIN_MM_PER_PX = 3.0
SCALE_RANGE_MM_PER_PX = (2.0, 4.5)
FALLOFF_MIN_GAIN = 0.4         # light at the darkest side, relative to the brightest
MOTION_BLUR_PX = (5, 9)        # kernel length range, image pixels
NOISE_SIGMA = 8.0              # grey levels, per channel
JPEG_QUALITY = 40
ROBOTS_PLAIN = 4
GOAL_RADIUS_MM = (35.0, 55.0)
CLEARANCE_MM = 30.0            # between placed things that are not meant to touch
SPOT_SIGMA_PX = (1.0, 2.2)     # a specular spot's Gaussian radius, image pixels
# Floors (BGR reflectance) and light casts (per-channel gain of the light, BGR).
FLOORS_BGR = {"grey": (150, 150, 150), "beige": (150, 185, 205), "pinkish": (190, 170, 225)}
CASTS_BGR = {"neutral": (1.0, 1.0, 1.0), "warm": (0.78, 0.95, 1.12), "cool": (1.15, 1.0, 0.82)}
# A robot whose patch disc reaches this close (image pixels) to the border, or over
# it, may be called cut by vision; one whose patches stay this far in must be seen.
EDGE_VISIBLE_MARGIN_PX = 8.0

VISIBLE, CUT, EITHER = "visible", "cut", "either"   # what vision must make of a true robot


@dataclass(frozen=True)
class Effects:
    """What a condition draws (the plain frame: none of these)."""

    floor: str = "grey"
    cast: str = "neutral"
    falloff: bool = False
    motion_blur: bool = False
    noise: bool = False
    jpeg: bool = False
    scale_range: bool = False
    touching: bool = False
    edge: bool = False
    specular: bool = False
    robots: tuple[int, int] = (ROBOTS_PLAIN, ROBOTS_PLAIN)


ALL_AT_ONCE = Effects(floor="*", cast="*", falloff=True, motion_blur=True, noise=True, jpeg=True,
                      scale_range=True, touching=True, edge=True, specular=True, robots=(1, 11))

CONDITIONS: dict[str, Effects] = {
    "plain": Effects(),
    "light falloff to 40 %": Effects(falloff=True),
    **{f"{cast} cast, {floor} floor": Effects(floor=floor, cast=cast)
       for floor in FLOORS_BGR for cast in ("warm", "cool")},
    "motion blur 5-9 px": Effects(motion_blur=True),
    "noise σ 8": Effects(noise=True),
    "JPEG q40": Effects(jpeg=True),
    "2-4.5 mm/px": Effects(scale_range=True),
    "touching robots": Effects(touching=True),
    "robots at the edge": Effects(edge=True),
    "specular spots": Effects(specular=True),
    "1-11 robots": Effects(robots=(1, 11)),
    "all at once": ALL_AT_ONCE,
}


@dataclass
class TrueRobot:
    x_mm: float
    y_mm: float
    theta_rad: float
    id: int
    expect: str = VISIBLE      # VISIBLE: must be found; CUT: must not be given a pose; EITHER


@dataclass
class HeldoutFrame:
    """One drawn frame and what is really in it (field mm, origin at the image centre)."""

    condition: str
    image: np.ndarray
    mm_per_px: float
    robots: list[TrueRobot]
    goal: tuple[float, float, float]                     # x, y, radius
    obstacles: list[tuple[float, float, float]]          # area centroid x, y, area-equivalent radius
    outlines_mm: list[np.ndarray] = field(default_factory=list)


class FieldCanvas:
    """A supersampled BGR canvas addressed in field millimetres."""

    def __init__(self, width: int, height: int, mm_per_px: float, floor_bgr):
        self.width, self.height, self.mm_per_px = width, height, mm_per_px
        self.pixels = np.empty((height * SUPERSAMPLE, width * SUPERSAMPLE, 3), np.uint8)
        self.pixels[:] = floor_bgr

    def _fixed(self, xy_mm: np.ndarray) -> np.ndarray:
        """Field mm → fixed-point canvas coordinates. Image pixel U (centre on an
        integer) spans canvas pixels k·U … k·U + k - 1, so U ↦ k·(U + ½) - ½."""
        xy = np.asarray(xy_mm, dtype=float).reshape(-1, 2)
        u = (self.width - 1) / 2.0 + xy[:, 0] / self.mm_per_px
        v = (self.height - 1) / 2.0 - xy[:, 1] / self.mm_per_px
        k = SUPERSAMPLE
        canvas = np.column_stack(((u + 0.5) * k - 0.5, (v + 0.5) * k - 0.5))
        return np.round(canvas * (1 << DRAW_SHIFT)).astype(np.int32)

    def disc(self, x_mm: float, y_mm: float, radius_mm: float, bgr) -> None:
        (cu, cv), = self._fixed([[x_mm, y_mm]]).tolist()
        radius = int(round(radius_mm / self.mm_per_px * SUPERSAMPLE * (1 << DRAW_SHIFT)))
        cv2.circle(self.pixels, (cu, cv), radius, tuple(int(c) for c in bgr), -1, cv2.LINE_8, DRAW_SHIFT)

    def polygon(self, points_mm: np.ndarray, bgr) -> None:
        cv2.fillPoly(self.pixels, [self._fixed(points_mm)], tuple(int(c) for c in bgr), cv2.LINE_8, DRAW_SHIFT)

    def image(self) -> np.ndarray:
        """Area-averaged to image pixels, as float32 reflectance-times-255."""
        return cv2.resize(self.pixels, (self.width, self.height), interpolation=cv2.INTER_AREA).astype(np.float32)


def _rect(cx: float, cy: float, w: float, h: float, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    return corners @ np.array([[c, s], [-s, c]]) + (cx, cy)


def _ell(cx: float, cy: float, arm: float, width: float, angle: float) -> np.ndarray:
    corners = np.array([[0, 0], [arm, 0], [arm, width], [width, width], [width, arm], [0, arm]], dtype=float)
    corners -= corners.mean(axis=0)
    c, s = math.cos(angle), math.sin(angle)
    return corners @ np.array([[c, s], [-s, c]]) + (cx, cy)


def _centroid_and_radius(points: np.ndarray) -> tuple[float, float, float]:
    """Area centroid and area-equivalent radius of a polygon (shoelace)."""
    x, y = points[:, 0], points[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    return (float(((x + xn) * cross).sum() / (6 * area)), float(((y + yn) * cross).sum() / (6 * area)),
            math.sqrt(abs(area) / math.pi))


class _Placer:
    """Random non-overlapping spots in the view (discs of a given radius)."""

    def __init__(self, rng: np.random.Generator, half_w_mm: float, half_h_mm: float):
        self.rng, self.half_w, self.half_h = rng, half_w_mm, half_h_mm
        self.placed: list[tuple[float, float, float]] = []

    def free(self, x: float, y: float, r: float, clearance: float = CLEARANCE_MM) -> bool:
        return all(math.hypot(x - px, y - py) >= r + pr + clearance for px, py, pr in self.placed)

    def spot(self, r: float, inside_mm: float = 10.0) -> tuple[float, float] | None:
        for _ in range(500):
            x = float(self.rng.uniform(-self.half_w + r + inside_mm, self.half_w - r - inside_mm))
            y = float(self.rng.uniform(-self.half_h + r + inside_mm, self.half_h - r - inside_mm))
            if self.free(x, y, r):
                self.placed.append((x, y, r))
                return x, y
        return None


def _patch_centres(marker: MarkerConfig, x: float, y: float, theta: float) -> list[tuple[float, float]]:
    d = marker.patch_offset_mm
    return [(x - d * math.cos(theta), y - d * math.sin(theta)), (x + d * math.cos(theta), y + d * math.sin(theta))]


def _edge_expectation(marker: MarkerConfig, robot: TrueRobot, half_w: float, half_h: float, s: float) -> str:
    """VISIBLE when both patch discs stay EDGE_VISIBLE_MARGIN_PX inside the view, CUT when
    one crosses its border, EITHER in between."""
    margins = [min(half_w - abs(px), half_h - abs(py)) / s - marker.patch_radius_mm / s
               for px, py in _patch_centres(marker, robot.x_mm, robot.y_mm, robot.theta_rad)]
    m = min(margins)
    if m < 0.0:
        return CUT
    return VISIBLE if m >= EDGE_VISIBLE_MARGIN_PX else EITHER


def _light(width: int, height: int, rng: np.random.Generator, effects: Effects, cast: str) -> np.ndarray:
    """Per-pixel, per-channel gain of the light: the cast, and the falloff if any."""
    gain = np.ones((height, width, 1), np.float32)
    if effects.falloff:
        # Falls linearly along a random direction from 1 on one side to FALLOFF_MIN_GAIN on the other.
        a = rng.uniform(0, 2 * math.pi)
        v, u = np.mgrid[0:height, 0:width].astype(np.float32)
        t = (u - width / 2) * math.cos(a) + (v - height / 2) * math.sin(a)
        t = (t - t.min()) / (t.max() - t.min())
        gain = (1.0 - (1.0 - FALLOFF_MIN_GAIN) * t)[:, :, None]
    return gain * np.array(CASTS_BGR[cast], np.float32)


def _motion_kernel(rng: np.random.Generator) -> np.ndarray:
    length = int(rng.integers(MOTION_BLUR_PX[0], MOTION_BLUR_PX[1] + 1))
    size = length + 3 - length % 2   # odd: filter2D's anchor is the kernel's centre
    kernel = np.zeros((size * SUPERSAMPLE, size * SUPERSAMPLE), np.float32)
    a = rng.uniform(0, math.pi)
    c = (size * SUPERSAMPLE - 1) / 2.0
    dx, dy = math.cos(a) * (length - 1) * SUPERSAMPLE / 2.0, math.sin(a) * (length - 1) * SUPERSAMPLE / 2.0
    cv2.line(kernel, (int(round((c - dx) * 16)), int(round((c - dy) * 16))),
             (int(round((c + dx) * 16)), int(round((c + dy) * 16))), 1.0, SUPERSAMPLE, cv2.LINE_AA, 4)
    kernel = cv2.resize(kernel, (size, size), interpolation=cv2.INTER_AREA)
    return kernel / kernel.sum()


def heldout_frame(condition: str, seed: int, marker: MarkerConfig, frame: int = 0) -> HeldoutFrame:
    """Frame `frame` of a condition (a key of CONDITIONS) drawn from the seed. Frames of
    one seed share the camera (scale, floor, light, blur); what is on the field and
    the noise differ, as in a clip of one camera."""
    effects = CONDITIONS[condition]
    key = sorted(CONDITIONS).index(condition)
    camera_rng = np.random.default_rng([seed, key])
    rng = np.random.default_rng([seed, key, frame + 1])
    width, height = IMAGE_PX
    s = float(camera_rng.uniform(*SCALE_RANGE_MM_PER_PX)) if effects.scale_range else PLAIN_MM_PER_PX
    floor = effects.floor if effects.floor != "*" else str(camera_rng.choice(list(FLOORS_BGR)))
    cast = effects.cast if effects.cast != "*" else str(camera_rng.choice(["warm", "cool"]))
    light_rng = np.random.default_rng([seed, key, 0])
    half_w, half_h = (width - 1) / 2.0 * s, (height - 1) / 2.0 * s
    canvas = FieldCanvas(width, height, s, FLOORS_BGR[floor])
    placer = _Placer(rng, half_w, half_h)
    n_robots = int(rng.integers(effects.robots[0], effects.robots[1] + 1))
    body = marker.body_radius_mm

    robots: list[TrueRobot] = []
    if effects.edge:
        # Up to two robots straddling a border: body partly out, patches cut or not.
        for _ in range(min(2, n_robots)):
            side = int(rng.integers(4))
            depth = float(rng.uniform(-0.2, 1.3)) * body   # robot centre's distance inside the border
            along = float(rng.uniform(-0.7, 0.7))
            x, y = ((half_w - depth) * (1 if side == 0 else -1), along * half_h) if side < 2 else \
                (along * half_w, (half_h - depth) * (1 if side == 2 else -1))
            if placer.free(x, y, body):
                placer.placed.append((x, y, body))
                r = TrueRobot(x, y, float(rng.uniform(-math.pi, math.pi)), len(robots) + 1)
                r.expect = _edge_expectation(marker, r, half_w, half_h, s)
                robots.append(r)
    if effects.touching and n_robots - len(robots) >= 2:
        # Two bodies in contact (centres one body diameter apart).
        for _ in range(200):
            first = placer.spot(body, inside_mm=20.0)
            if first is None:
                break
            a = rng.uniform(0, 2 * math.pi)
            x, y = first[0] + 2 * body * math.cos(a), first[1] + 2 * body * math.sin(a)
            inside = abs(x) + body + 20 <= half_w and abs(y) + body + 20 <= half_h
            if inside and placer.free(x, y, body, clearance=-0.5):
                placer.placed.append((x, y, body))
                for px, py in (first, (x, y)):
                    robots.append(TrueRobot(px, py, float(rng.uniform(-math.pi, math.pi)), len(robots) + 1))
                break
            placer.placed.pop()
    while len(robots) < n_robots:
        spot = placer.spot(body)
        if spot is None:
            break
        robots.append(TrueRobot(spot[0], spot[1], float(rng.uniform(-math.pi, math.pi)), len(robots) + 1))

    goal_r = float(rng.uniform(*GOAL_RADIUS_MM))
    goal_spot = placer.spot(goal_r) or (0.0, 0.0)
    goal = (goal_spot[0], goal_spot[1], goal_r)
    obstacles, outlines = [], []
    for _ in range(int(rng.integers(1, 4))):
        kind = int(rng.integers(3))
        size = float(rng.uniform(60, 130))
        spot = placer.spot(size * (1.45 if kind else 1.0))
        if spot is None:
            continue
        x, y = spot
        if kind == 0:
            canvas.disc(x, y, size, marker.obstacle_bgr)
            obstacles.append((x, y, size))
            continue
        points = (_rect(x, y, 2 * size, size * float(rng.uniform(0.6, 0.9)), float(rng.uniform(0, math.pi)))
                  if kind == 1 else _ell(x, y, 2 * size, size * 0.55, float(rng.uniform(0, 2 * math.pi))))
        canvas.polygon(points, marker.obstacle_bgr)
        obstacles.append(_centroid_and_radius(points))
        outlines.append(points)
    canvas.disc(goal[0], goal[1], goal[2], marker.goal_bgr)
    for r in robots:
        canvas.disc(r.x_mm, r.y_mm, body, marker.body_bgr)
        (rx, ry), (fx, fy) = _patch_centres(marker, r.x_mm, r.y_mm, r.theta_rad)
        canvas.disc(rx, ry, marker.patch_radius_mm, marker.rear_patch_bgr)
        canvas.disc(fx, fy, marker.patch_radius_mm, marker.front_patch_bgr)

    image = canvas.image() * _light(width, height, light_rng, effects, cast)
    if effects.specular:
        # Small saturating highlights: on patches (where they bite the measured shape),
        # and a few on the goal and obstacles.
        spots = []
        for r in robots:
            for px, py in _patch_centres(marker, r.x_mm, r.y_mm, r.theta_rad):
                if rng.random() < 0.6:
                    a, d = rng.uniform(0, 2 * math.pi), rng.uniform(0, 0.9) * marker.patch_radius_mm
                    spots.append((px + d * math.cos(a), py + d * math.sin(a)))
        spots += [(goal[0], goal[1])] + [(o[0], o[1]) for o in obstacles]
        v, u = np.mgrid[0:height, 0:width].astype(np.float32)
        for x, y in spots:
            su, sv = (width - 1) / 2.0 + x / s, (height - 1) / 2.0 - y / s
            sigma = float(rng.uniform(*SPOT_SIGMA_PX))
            reach = int(4 * sigma) + 1
            u0, u1 = max(0, int(su) - reach), min(width, int(su) + reach + 2)
            v0, v1 = max(0, int(sv) - reach), min(height, int(sv) + reach + 2)
            if u0 >= u1 or v0 >= v1:
                continue
            g = np.exp(-((u[v0:v1, u0:u1] - su) ** 2 + (v[v0:v1, u0:u1] - sv) ** 2) / (2 * sigma ** 2))
            image[v0:v1, u0:u1] += (300.0 * g)[:, :, None]
    if effects.motion_blur:
        image = cv2.filter2D(image, -1, _motion_kernel(light_rng), borderType=cv2.BORDER_REFLECT)
    if effects.noise:
        image += rng.normal(0.0, NOISE_SIGMA, image.shape).astype(np.float32)
    out = np.clip(image + 0.5, 0, 255).astype(np.uint8)
    if effects.jpeg:
        ok, data = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        out = cv2.imdecode(data, cv2.IMREAD_COLOR)
    return HeldoutFrame(condition, out, s, robots, goal, obstacles, outlines)
