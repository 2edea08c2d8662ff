"""The emulated overhead camera: determinism, thesis colours, camera effects."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fieldnav.core.scene import parse_scene
import cv2

from fieldnav.services.field_emu.render import (SUPERSAMPLE, CanvasBank, FrameCanvas, Renderer, blend_onto, expose_into,
                                                paint_onto)
from fieldnav.services.vision.config import load_vision_config

MARKER = load_vision_config().marker
ROBOT = (-300.0, -150.0, math.radians(30))


def make_scene(**camera):
    return parse_scene({
        "camera": {"noise_sigma": 0.0, **camera},
        "robot": {"id": 1, "x_mm": ROBOT[0], "y_mm": ROBOT[1]},
        "goal": {"x_mm": 600.0, "y_mm": 400.0, "radius_mm": 30.0},
        "obstacles": [
            {"shape": "circle", "center_mm": [0.0, 0.0], "radius_mm": 100.0},
            {"shape": "rect", "center_mm": [400.0, -300.0], "size_mm": [200.0, 60.0], "angle_deg": 30.0},
            {"shape": "circle", "center_mm": [-500.0, 400.0], "radius_mm": 50.0, "velocity_mm_s": [100.0, 0.0]},
        ],
    }, "test")


def pixel(renderer, image, x_mm, y_mm):
    u, v = renderer.to_pixel(x_mm, y_mm)
    return image[int(round(v)), int(round(u))].astype(int)


def test_same_seed_same_frame_and_other_seed_other_noise():
    scene = make_scene(noise_sigma=3.0)
    a = Renderer(scene, MARKER, seed=7).render([ROBOT], 1.2)
    b = Renderer(scene, MARKER, seed=7).render([ROBOT], 1.2)
    c = Renderer(scene, MARKER, seed=8).render([ROBOT], 1.2)
    assert a.shape == (480, 640, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_frame_depends_only_on_its_inputs_not_on_call_history():
    r = Renderer(make_scene(noise_sigma=3.0), MARKER, seed=1)
    first = r.render([ROBOT], 0.5)
    r.render([(100.0, 100.0, 0.0)], 0.6)
    assert np.array_equal(first, r.render([ROBOT], 0.5))


def test_a_reused_canvas_gets_the_same_frames_as_fresh_ones():
    """A FrameCanvas restores only what its last frame drew over when it holds the
    same background; the frames must still equal freshly rendered ones, whether the
    noise layer, the robots or the moving obstacle changed in between."""
    r = Renderer(make_scene(noise_sigma=3.0), MARKER, seed=3)
    other = Renderer(make_scene(noise_sigma=3.0), MARKER, seed=4)
    canvas = FrameCanvas(np.zeros((480, 640, 3), np.uint8))
    layers = set()
    for k in range(40):
        t = 0.1 * k
        robots = [(-300.0 + 12.0 * k, -150.0 + 5.0 * k, 0.2 * k, 1)] if k % 7 else []
        if k == 20:   # another scene's renderer takes the canvas over for one frame
            assert np.array_equal(other.render(robots, t, out=canvas), other.render(robots, t))
        layer_held = canvas.layer if canvas.renderer is r else None
        layers.add(r.noise_layer(t) == layer_held)
        assert np.array_equal(r.render(robots, t, out=canvas), r.render(robots, t)), f"frame {k}"
    assert layers == {True, False}   # both the partial restore and the full copy ran


def test_a_canvas_bank_draws_each_layer_on_its_own_canvas_and_gets_fresh_frames():
    """field-emu and the lockstep runner draw every frame into a CanvasBank: each noise layer
    comes back to the canvas it last had, and the frames equal freshly rendered ones."""
    r = Renderer(make_scene(noise_sigma=3.0), MARKER, seed=3)
    bank = CanvasBank((480, 640, 3))
    buffers = {}
    for k in range(30):
        t = 0.1 * k
        robots = [(-300.0 + 12.0 * k, -150.0 + 5.0 * k, 0.2 * k, 1)]
        image = r.render(robots, t, out=bank)
        assert buffers.setdefault(r.noise_layer(t), image.ctypes.data) == image.ctypes.data
        assert np.array_equal(image, r.render(robots, t)), f"frame {k}"
    assert len(buffers) > 1


def test_pixel_kernels_compute_exactly_the_array_expressions_they_replace():
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (50, 70, 3), dtype=np.uint8)
    coverage = rng.random((50, 70, 1), dtype=np.float32)
    coverage[::3] = 0.0
    coverage[1::5] = 1.0
    coverage[2::7] = 0.5
    bgr = (200, 100, 30)
    for u0, v0 in ((10, 5), (-20, -15), (40, 30)):          # inside, and hanging off either corner
        got = image.copy()
        blend_onto(got, np.ascontiguousarray(coverage[:, :50]), u0, v0, bgr)
        a0, b0, a1, b1 = max(0, u0), max(0, v0), min(70, u0 + 50), min(50, v0 + 50)
        region = image[b0:b1, a0:a1].astype(np.float32)
        alpha = coverage[b0 - v0:b1 - v0, a0 - u0:a1 - u0]
        expected = image.copy()
        expected[b0:b1, a0:a1] = (region + alpha * (np.asarray(bgr, np.float32) - region) + 0.5).astype(np.uint8)
        assert np.array_equal(got, expected), (u0, v0)

    gain = (rng.random((50, 70, 3)) * 1.6).astype(np.float32)
    gain[0] = 0.5                                       # products at exact halves: rounding to even
    noise = rng.integers(-40, 40, (50, 70, 3)).astype(np.int16)
    for n in (noise, None):
        lit = cv2.multiply(image[3:40, 4:66], gain[3:40, 4:66], dtype=cv2.CV_8U)
        expected = lit if n is None else cv2.add(lit, n[3:40, 4:66], dtype=cv2.CV_8U)
        out = np.zeros((60, 80, 3), np.uint8)
        expose_into(out[10:47, 2:64], image[3:40, 4:66], gain[3:40, 4:66], None if n is None else n[3:40, 4:66])
        assert np.array_equal(out[10:47, 2:64], expected)


def test_disc_kernels_draw_exactly_what_blend_disc_draws():
    """blend_discs and discs_exposed (render_kernels.c) against _blend_disc, the numpy coverage
    they replace, disc after disc, then expose_into: centres at any sub-pixel position, on the
    window and hanging off any side of it, radii from a patch's to a large ball's, whole and
    fractional colours, cameras of other scales, with and without sensor noise."""
    rng = np.random.default_rng(13)
    for camera in ({"noise_sigma": 3.0}, {"noise_sigma": 0.0, "mm_per_px": 2.0}, {"noise_sigma": 2.0, "mm_per_px": 4.3}):
        r = Renderer(make_scene(**camera), MARKER, seed=2)
        for trial in range(40):
            height, width = int(rng.integers(1, 90)), int(rng.integers(1, 90))
            u0, v0 = int(rng.integers(0, r.width - width)), int(rng.integers(0, r.height - height))
            x0, y0 = (np.array([u0, v0]) - r.to_pixel(0.0, 0.0)) * r.mm_per_px * np.array([1, -1])
            discs = []
            for _ in range(int(rng.integers(1, 7))):
                centre = (float(x0 + rng.uniform(-60, width * r.mm_per_px + 60)),
                          float(y0 - rng.uniform(-60, height * r.mm_per_px + 60)))
                radius = float(rng.choice([MARKER.body_radius_mm, MARKER.patch_radius_mm, 4.0, rng.uniform(1, 150)]))
                bgr = tuple(int(c) for c in rng.integers(0, 256, 3)) if trial % 4 else tuple(rng.uniform(0, 255, 3))
                discs.append((centre, radius, bgr))
            canvas = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
            expected = canvas.copy()
            for centre, radius, bgr in discs:
                r._blend_disc(expected, (u0, v0), centre, radius, bgr)
            got = canvas.copy()
            r._blend_discs(got, (u0, v0), discs)
            assert np.array_equal(got, expected), (camera, trial)

            layer = int(rng.integers(0, len(r._noise)))
            noise = r._noise[layer]
            exposed = np.empty_like(canvas)
            expose_into(exposed, expected, r._gain[v0:v0 + height, u0:u0 + width],
                        None if noise is None else noise[v0:v0 + height, u0:u0 + width])
            strided = np.zeros((height + 3, width + 5, 3), np.uint8)
            strided[1:height + 1, 2:width + 2] = canvas       # the unlit window may be a view with longer rows
            one_pass = np.empty_like(canvas)
            r._discs_exposed(one_pass, strided[1:height + 1, 2:width + 2], u0, v0, discs, layer)
            assert np.array_equal(one_pass, exposed), (camera, trial)
            assert np.array_equal(strided[1:height + 1, 2:width + 2], canvas)   # drawn on a copy


def test_an_obstacle_that_stopped_is_drawn_as_a_fresh_renderer_draws_it():
    """draw_moving keeps a window's painted obstacles for the next frame (Renderer._painted):
    frames before the obstacle starts, while it moves, after it stopped, with a robot driving
    through its window, must equal a fresh renderer's, which has kept nothing."""
    scene = parse_scene({
        "camera": {"noise_sigma": 3.0},
        "robot": {"id": 1, "x_mm": -600.0, "y_mm": 0.0},
        "goal": {"x_mm": 600.0, "y_mm": 400.0, "radius_mm": 30.0},
        "obstacles": [
            {"shape": "rect", "center_mm": [0.0, 300.0], "size_mm": [160.0, 160.0], "velocity_mm_s": [0.0, -130.0],
             "move_start_s": 0.3, "move_stop_s": 1.0},
            {"shape": "circle", "center_mm": [-300.0, -300.0], "radius_mm": 60.0, "velocity_mm_s": [90.0, 0.0],
             "move_stop_s": 0.5},
        ],
    }, "test")
    kept = Renderer(scene, MARKER, seed=4)
    for k in range(24):
        t = 0.1 * k
        robots = [(-600.0 + 50.0 * k, 40.0 - 2.0 * k, 0.1 * k, 1)]
        patches = kept.draw_moving(robots, t)
        fresh = Renderer(scene, MARKER, seed=4).draw_moving(robots, t)
        assert patches.layer == fresh.layer and len(patches.windows) == len(fresh.windows)
        for (rect, pixels), (fresh_rect, fresh_pixels) in zip(patches.windows, fresh.windows):
            assert rect == fresh_rect and np.array_equal(pixels, fresh_pixels), (k, rect)


def test_supersampled_painting_is_exactly_upsampling_filling_and_area_averaging():
    """paint_onto against what it replaces: nearest 4x upsampling of the canvas, fillPoly
    of the colour, two 2x INTER_AREA halvings; on polygons and circles at sub-pixel
    positions over a background of any colours, in a strided part of a canvas."""
    rng = np.random.default_rng(11)
    for trial in range(60):
        canvas = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
        canvas[:, ::2] = canvas[:, :1]                    # flat runs as well as busy pixels
        height, width = int(rng.integers(3, 30)), int(rng.integers(3, 40))
        v0, u0 = int(rng.integers(0, 40 - height)), int(rng.integers(0, 50 - width))
        corners = rng.uniform(-8, [SUPERSAMPLE * width + 8, SUPERSAMPLE * height + 8], (int(rng.integers(3, 9)), 2))
        if trial % 3 == 0:                                # a circle's polygon, as Renderer draws circles
            angles = np.linspace(0, 2 * np.pi, 40, endpoint=False)
            corners = corners[0] + rng.uniform(2, 60) * np.column_stack((np.cos(angles), np.sin(angles)))
        fixed = [(corners * 16).astype(np.int32)]
        bgr = tuple(int(c) for c in rng.integers(0, 256, 3))
        part = canvas[v0:v0 + height, u0:u0 + width]
        hi = cv2.resize(part, (SUPERSAMPLE * width, SUPERSAMPLE * height), interpolation=cv2.INTER_NEAREST)
        cv2.fillPoly(hi, fixed, bgr, cv2.LINE_8, 4)
        for _ in range(2):
            hi = cv2.resize(hi, (hi.shape[1] // 2, hi.shape[0] // 2), interpolation=cv2.INTER_AREA)
        mask = np.zeros((SUPERSAMPLE * height, SUPERSAMPLE * width), np.uint8)
        cv2.fillPoly(mask, fixed, 255, cv2.LINE_8, 4)
        expected = canvas.copy()
        expected[v0:v0 + height, u0:u0 + width] = hi
        whole = canvas.copy()
        paint_onto(part, mask, bgr)
        assert np.array_equal(canvas, expected), trial
        paint_onto(whole, mask, bgr, at=(u0, v0))          # the part given by where it lies on the canvas
        assert np.array_equal(whole, expected), trial


def test_thesis_colours_where_the_objects_are():
    r = Renderer(make_scene(), MARKER)
    img = r.render([ROBOT], 0.0)
    x, y, th = ROBOT
    off = MARKER.patch_offset_mm
    assert np.array_equal(pixel(r, img, x + off * math.cos(th), y + off * math.sin(th)), MARKER.front_patch_bgr)
    assert np.array_equal(pixel(r, img, x - off * math.cos(th), y - off * math.sin(th)), MARKER.rear_patch_bgr)
    # Across the heading from the centre, inside the body: dark plate.
    assert np.array_equal(pixel(r, img, x - 70 * math.sin(th), y + 70 * math.cos(th)), MARKER.body_bgr)
    assert np.array_equal(pixel(r, img, 600, 400), MARKER.goal_bgr)
    assert np.array_equal(pixel(r, img, 0, 0), MARKER.obstacle_bgr)
    assert np.array_equal(pixel(r, img, 400, -300), MARKER.obstacle_bgr)
    assert np.array_equal(pixel(r, img, 800, -600), (200, 200, 200))  # floor


def test_edges_are_antialiased_with_subpixel_position():
    r = Renderer(make_scene(), MARKER)
    a = r.render([(0.0, -500.0, 0.0)], 0.0)
    b = r.render([(1.0, -500.0, 0.0)], 0.0)  # a third of a pixel to the right
    diff = np.abs(a.astype(int) - b.astype(int))
    assert diff.max() > 0
    # Partial coverage: edge pixels hold values between body and floor.
    row = a[int(round(r.to_pixel(0, -500)[1]))].astype(int)[:, 1]
    assert np.any((row > MARKER.body_bgr[1] + 10) & (row < 190))


def test_moving_obstacle_moves_and_static_one_stays():
    r = Renderer(make_scene(), MARKER)
    t0, t2 = r.render([], 0.0), r.render([], 2.0)
    assert np.array_equal(pixel(r, t0, -500, 400), MARKER.obstacle_bgr)
    assert np.array_equal(pixel(r, t2, -500, 400), (200, 200, 200))
    assert np.array_equal(pixel(r, t2, -300, 400), MARKER.obstacle_bgr)
    assert np.array_equal(pixel(r, t2, 0, 0), MARKER.obstacle_bgr)


def test_robot_leaves_no_trace_when_it_moves():
    r = Renderer(make_scene(), MARKER)
    r.render([ROBOT], 0.0)
    img = r.render([(500.0, 0.0, 0.0)], 0.1)
    assert np.array_equal(pixel(r, img, ROBOT[0], ROBOT[1]), (200, 200, 200))


def floor_patch(img):
    return img[380:460, 500:620].astype(float)  # lower right: floor only


def test_noise_has_the_configured_sigma():
    img = Renderer(make_scene(noise_sigma=4.0), MARKER).render([ROBOT], 0.0)
    assert floor_patch(img).std() == pytest.approx(4.0, rel=0.15)


def test_brightness_gradient_vignette_and_blur_change_pixels():
    plain = Renderer(make_scene(), MARKER).render([ROBOT], 0.0)
    bright = Renderer(make_scene(brightness=0.7), MARKER).render([ROBOT], 0.0)
    assert floor_patch(bright).mean() == pytest.approx(0.7 * 200, abs=1.0)
    gradient = Renderer(make_scene(gradient=0.4), MARKER).render([ROBOT], 0.0)
    assert gradient[240, 630, 0] - gradient[240, 10, 0] == pytest.approx(0.4 * 200 * 620 / 639, abs=2)
    vignette = Renderer(make_scene(vignette=0.3), MARKER).render([ROBOT], 0.0)
    assert vignette[0, 0, 0] == pytest.approx(0.7 * 200, abs=2)
    assert vignette[240, 380, 0] == pytest.approx(200 * (1 - 0.3 * 60**2 / (319.5**2 + 239.5**2)), abs=1)
    blurred = Renderer(make_scene(blur_px=2.0), MARKER).render([ROBOT], 0.0)
    # A blurred edge spreads over more pixels of intermediate value.
    def intermediate(img):
        g = img[:, :, 1].astype(int)
        return int(np.count_nonzero((g > 60) & (g < 180)))
    assert intermediate(blurred) > 1.5 * intermediate(plain)
