"""Each stage of the vision pipeline (services/vision/stages/, field_mapping) alone, on
small synthetic inputs: candidates → windows → components → pairing → field mapping."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.config import AreaThresholds, load_vision_config
from fieldnav.services.vision.scale import RobustScale
from fieldnav.services.vision.field_mapping import (Orthographic, goal_in_field, obstacles_in_field,
                                                    pair_poses)
from fieldnav.services.vision.stages.blobs import WINDOW_PAD_PX, Blob, Found
from fieldnav.services.vision.stages.candidates import (candidate_rects, coarse_factor, predicted_robot_rects,
                                                        tracked_rects)
from fieldnav.services.vision.stages import components as components_stage
from fieldnav.services.vision.stages.components import WindowComponents, full_frame_blobs, min_areas
from fieldnav.services.vision.stages.pairing import PatchPair, confidence, name_pairs, pair_patches
from fieldnav.services.vision.stages.window_memo import MEMO_PROBE_MISSES
from fieldnav.services.vision.stages.windows import MAX_WINDOW_GROWTH, measure_windows, merge_rects, window_rects
from helpers import every_rear_with_every_front

CONFIG = load_vision_config()
MARKER = CONFIG.marker
GREY = (200, 200, 200)
MM_PER_PX = 3.0


@pytest.fixture(scope="module")
def classifier():
    return ColourClassifier(CONFIG.colour_classes())


def blank(width=100, height=80) -> np.ndarray:
    return np.full((height, width, 3), GREY, np.uint8)


def blob(u, v, area=100, half=5) -> Blob:
    return Blob(area, float(u), float(v), (int(u) - half, int(v) - half, int(u) + half + 1, int(v) + half + 1))


# --- candidates -------------------------------------------------------------------------

def test_candidates_finds_the_grid_cells_of_a_drawn_patch(classifier):
    image = blank()
    image[20:33, 30:47] = MARKER.rear_patch_bgr   # columns 30..46, rows 20..32
    f = 5
    # Grid pixels are 2, 7, 12, ...: the patch holds columns 32, 37, 42 (j = 6..8) and
    # rows 22, 27, 32 (i = 4..6); the rectangle reaches f + pad beyond them.
    pad = f + WINDOW_PAD_PX
    assert candidate_rects(classifier, image, f) == [(32 - pad, 22 - pad, 42 + pad + 1, 32 + pad + 1)]
    u0, v0, u1, v1 = candidate_rects(classifier, image, f)[0]
    assert u0 <= 30 and v0 <= 20 and u1 >= 47 and v1 >= 33   # holds the whole patch
    assert candidate_rects(classifier, blank(), f) == []


def test_candidates_one_rectangle_per_region_of_any_class(classifier):
    image = blank()
    image[10:20, 10:20] = MARKER.rear_patch_bgr
    image[10:20, 20:30] = MARKER.front_patch_bgr   # touching the green one: one region
    image[60:70, 70:80] = MARKER.obstacle_bgr
    rects = sorted(candidate_rects(classifier, image, 5))
    assert len(rects) == 2
    assert rects[0][0] <= 10 and rects[0][2] >= 30 and rects[1][0] <= 70 and rects[1][3] >= 70


def findcontours_candidate_rects(bits: np.ndarray, f: int) -> list[tuple[int, int, int, int]]:
    """The reference the C regions are held to (how the candidate pass was first
    written): OpenCV's outer contours of the grid dilated by one pixel, one bounding
    box each, taken back in by that pixel except at the grid's border, padded."""
    import cv2
    rows, cols = bits.shape
    contours, _ = cv2.findContours(cv2.dilate(bits, np.ones((3, 3), np.uint8)), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_SIMPLE)
    offset, pad, rects = f // 2, f + WINDOW_PAD_PX, []
    for contour in contours:
        j0, i0, w, h = cv2.boundingRect(contour)
        j1, i1 = j0 + w - 1, i0 + h - 1
        j0, i0 = j0 + (j0 > 0), i0 + (i0 > 0)
        j1, i1 = j1 - (j1 < cols - 1), i1 - (i1 < rows - 1)
        rects.append((offset + j0 * f - pad, offset + i0 * f - pad, offset + j1 * f + pad + 1, offset + i1 * f + pad + 1))
    return rects


CLASS_COLOURS = np.array([MARKER.rear_patch_bgr, MARKER.front_patch_bgr, MARKER.goal_bgr, MARKER.obstacle_bgr],
                         np.uint8)


def grid_image(bits: np.ndarray, f: int, rng: np.random.Generator) -> np.ndarray:
    """An image whose candidate grid (pixel j·f + f//2) is of some class (each cell's
    drawn at random) where bits is set, floor elsewhere."""
    rows, cols = bits.shape
    image = np.full((rows * f, cols * f, 3), GREY, np.uint8)
    on = bits.astype(bool)
    image[f // 2::f, f // 2::f][on] = CLASS_COLOURS[rng.integers(0, len(CLASS_COLOURS), int(on.sum()))]
    return image


def test_candidate_regions_are_those_of_outer_contours_in_the_same_order(classifier):
    """On random grids of every density (regions with holes, regions in holes, regions
    on the border), and a ring around a dot around a dot: the same rectangles, in the
    same order, as OpenCV's findContours(RETR_EXTERNAL) gives."""
    rng = np.random.default_rng(12)
    grids = []
    for density in (0.01, 0.03, 0.08, 0.2, 0.5):
        for shape in ((96, 128), (60, 80), (7, 5), (1, 9), (13, 1)):
            grids += [(rng.random(shape) < density).astype(np.uint8) for _ in range(8)]
    nested = np.zeros((30, 30), np.uint8)
    nested[2:28, 2:28] = 1
    nested[5:25, 5:25] = 0
    nested[10:20, 10:20] = 1
    nested[13:17, 13:17] = 0
    nested[15, 15] = 1   # a dot in a hole of a ring in a hole of a ring: only the outer ring counts
    u_trap = np.zeros((40, 50), np.uint8)
    u_trap[5:35, 8:11] = u_trap[5:35, 38:41] = u_trap[32:35, 8:41] = 1
    u_trap[18, 24] = 1   # a robot inside the U's box, not in a hole: it counts
    grids += [nested, u_trap, np.ones((9, 9), np.uint8), np.zeros((9, 9), np.uint8)]
    shuffled_orders = 0
    for bits in grids:
        for f in (5, 8):
            got = candidate_rects(classifier, grid_image(bits, f, rng), f)
            assert got == findcontours_candidate_rects(bits, f), (bits.shape, f)
            shuffled_orders += got != sorted(got)
    assert len(candidate_rects(classifier, grid_image(nested, 5, rng), 5)) == 1
    assert len(candidate_rects(classifier, grid_image(u_trap, 5, rng), 5)) == 2
    assert shuffled_orders > 0   # the order itself was compared, not only the set


def test_candidate_grid_follows_the_patch_size():
    s = CONFIG.search
    assert coarse_factor(s, MARKER, None) == min(s.coarse_factor, s.coarse_factor_unknown_scale)
    # 25 mm patches: 8.3 px at 3 mm/px, 16.7 px at 1.5 mm/px; a disc of radius > f/√2 holds a grid pixel.
    for scale in (3.0, 1.5, 6.0):
        f = coarse_factor(s, MARKER, Orthographic(640, 480, scale))
        assert 1 <= f <= s.coarse_factor and MARKER.patch_radius_mm / scale > f / math.sqrt(2)


def test_tracked_and_predicted_windows():
    previous = Found({"goal": [blob(50, 40)], "obstacle": [blob(10, 10)]})
    assert tracked_rects(previous, 3) == [(42, 32, 59, 49), (2, 2, 19, 19)]
    mapping = Orthographic(640, 480, MM_PER_PX)
    pair = PatchPair(blob(300, 240), blob(340, 240))                       # centre (320, 240): field (1.5, -1.5)
    predictions = {1: (0.0, 0.0, 0.0, 50.0), 2: (300.0, -150.0, 0.0, 60.0)}  # 1 is found, 2 is not
    (rect,) = predicted_robot_rects(predictions, [pair], mapping, MARKER.body_radius_mm, 640)
    reach = math.ceil((60.0 + MARKER.body_radius_mm) / MM_PER_PX)
    # field (300, -150) is pixel (419.5, 289.5): the origin is the image's centre, (319.5, 239.5)
    assert rect == (419 - reach, 289 - reach, 419 + reach + 1, 289 + reach + 1)


def test_predicted_windows_test_every_pair_near_a_prediction():
    """Each prediction looks only at the pair centres within its gate along x: the same
    predictions come out as from testing every pair, also with centres on the gate."""
    mapping = Orthographic(640, 480, MM_PER_PX)
    rng = np.random.default_rng(7)
    for _ in range(200):
        pairs = []
        for _ in range(int(rng.integers(0, 12))):
            u, v = rng.uniform(20, 620), rng.uniform(20, 460)
            pairs.append(PatchPair(blob(u - 10, v), blob(u + 10, v)))
        predictions = {}
        for rid in range(1, int(rng.integers(1, 12)) + 1):
            if pairs and rng.random() < 0.5:   # on the gate of a pair's centre, along x or y
                x, y = mapping.point_to_field(*pairs[int(rng.integers(len(pairs)))].centre)
                gate = float(rng.uniform(30, 90))
                x, y = (x + gate, y) if rng.random() < 0.5 else (x, y - gate)
            else:
                x, y, gate = rng.uniform(-900, 900), rng.uniform(-700, 700), float(rng.uniform(30, 90))
            predictions[rid] = (x, y, 0.0, gate)
        centres = [mapping.point_to_field(*p.centre) for p in pairs]
        unmatched = {rid: (x, y, theta, gate) for rid, (x, y, theta, gate) in predictions.items()
                     if not any((cx - x) * (cx - x) + (cy - y) * (cy - y) <= gate * gate for cx, cy in centres)}
        assert (predicted_robot_rects(predictions, pairs, mapping, MARKER.body_radius_mm, 640)
                == predicted_robot_rects(unmatched, [], mapping, MARKER.body_radius_mm, 640))


# --- windows ----------------------------------------------------------------------------

def test_windows_merge_overlapping_candidates_and_refuse_those_that_do_not_fit():
    assert merge_rects([(0, 0, 10, 10), (5, 5, 15, 15), (30, 30, 40, 40)]) == [(0, 0, 15, 15), (30, 30, 40, 40)]
    assert merge_rects([(0, 0, 10, 10), (10, 0, 20, 10)]) == [(0, 0, 10, 10), (10, 0, 20, 10)]   # touching only
    # a chain: c meets only the union of a and b
    assert merge_rects([(0, 0, 10, 10), (8, 0, 20, 4), (15, 3, 30, 9)]) == [(0, 0, 30, 10)]
    rects = [(-5, -5, 10, 10), (95, 70, 120, 90),   # cut by the image's edges: clipped
             (200, 0, 220, 10), (-30, 0, -10, 10),   # wholly outside: refused
             (20, 20, 20, 30)]                       # empty: refused
    assert window_rects(rects, 100, 80) == [(0, 0, 10, 10), (95, 70, 100, 80)]


def test_windows_grow_until_the_object_fits():
    width, height, f = 100, 80, 2
    step = 2 * f + WINDOW_PAD_PX
    thing = (30, 20, 55, 40)   # an object's extent; the windows see the part of it inside them
    seen = []

    def measure(windows):
        seen.append(list(windows))
        out = []
        for u0, v0, u1, v1 in windows:
            cut = (max(u0, thing[0]), max(v0, thing[1]), min(u1, thing[2]), min(v1, thing[3]))
            b = Blob(1, 0.0, 0.0, cut)
            out.append((Found({"obstacle": [b]}), [b]))
        return out

    found = measure_windows(measure, [(25, 15, 45, 45)], width, height, f)
    assert seen[0] == [(25, 15, 45, 45)]
    assert seen[1] == [(25, 15, 45 + step, 45)]          # grew on the side the object ran off
    final = seen[-1][0]
    assert final[2] >= thing[2] and found.of("obstacle")[0].rect == thing
    # An object running off the image: the window stops at the image's edge.
    thing = (70, 0, 100, 40)
    found = measure_windows(measure, [(80, 10, 90, 20)], width, height, f)
    assert found.of("obstacle")[0].rect == thing
    u0, v0, u1, v1 = seen[-1][0]
    assert v0 == 0 and u1 == width and u0 < thing[0] and v1 > thing[3]


def test_windows_stop_growing_after_max_growth():
    calls = []

    def measure(windows):   # something always at every edge: never fits
        calls.append(windows)
        return [(Found(), [Blob(1, 0.0, 0.0, w)]) for w in windows]

    measure_windows(measure, [(500, 500, 510, 510)], 2000, 2000, 1)
    assert len(calls) == MAX_WINDOW_GROWTH + 1


# --- components -------------------------------------------------------------------------

def tiny_image() -> np.ndarray:
    image = np.full((16, 24, 3), GREY, np.uint8)
    image[2:5, 3:7] = MARKER.rear_patch_bgr      # 12 px, centroid (4.5, 3)
    image[10:14, 15:21] = MARKER.obstacle_bgr    # 24 px, centroid (17.5, 11.5)
    image[12, 2] = MARKER.front_patch_bgr        # 1 px: below every floor
    image[8, 10:12] = MARKER.goal_bgr            # 2 px: a blob only if min_goal_px <= 2
    return image


def test_components_on_a_tiny_image(classifier):
    min_area = min_areas(AreaThresholds(min_patch_px=8, min_goal_px=3, min_obstacle_px=20), classifier.names)
    components = WindowComponents(classifier, min_area)
    ((found, edge),) = components.measure(tiny_image(), [(0, 0, 24, 16)])
    (rear,) = found.of("rear_patch")
    assert (rear.area, rear.u, rear.v, rear.rect) == (12, 4.5, 3.0, (3, 2, 7, 5))
    (obstacle,) = found.of("obstacle")
    assert (obstacle.area, obstacle.u, obstacle.v, obstacle.rect) == (24, 17.5, 11.5, (15, 10, 21, 14))
    assert sorted(map(tuple, obstacle.contour.tolist())) == [(15, 10), (15, 13), (20, 10), (20, 13)]
    assert found.of("front_patch") == [] and found.of("goal") == []
    # The edge test also sees the 2 px goal (floor: a quarter of 3 px, at least 1), not the 1 px front patch
    # (floor 2).
    assert sorted(b.area for b in edge) == [2, 12, 24]
    # Two windows: each measured in its own coordinates, still reported in the image's.
    found_a, found_b = (f for f, _ in components.measure(tiny_image(), [(0, 0, 12, 8), (12, 8, 24, 16)]))
    assert found_a.of("rear_patch")[0].rect == (3, 2, 7, 5) and found_b.of("obstacle")[0].rect == (15, 10, 21, 14)


def test_components_window_and_full_frame_agree(classifier):
    min_area = min_areas(AreaThresholds(min_patch_px=8, min_goal_px=2, min_obstacle_px=20), classifier.names)
    ((windowed, _),) = WindowComponents(classifier, min_area).measure(tiny_image(), [(0, 0, 24, 16)])
    full = full_frame_blobs(tiny_image(), CONFIG.colour_classes(), min_area)
    for name in ("rear_patch", "front_patch", "goal", "obstacle"):
        a, b = windowed.of(name), full.of(name)
        assert [(x.area, x.u, x.v, x.rect) for x in a] == [(x.area, x.u, x.v, x.rect) for x in b], name
    assert np.array_equal(windowed.of("obstacle")[0].contour, full.of("obstacle")[0].contour)


def test_components_refuse_a_window_that_does_not_fit(classifier):
    components = WindowComponents(classifier, min_areas(CONFIG.area, classifier.names))
    with pytest.raises(ValueError, match="does not fit"):
        components.measure(tiny_image(), [(0, 0, 30, 16)])


# --- pairing ----------------------------------------------------------------------------

def marker_pair(u, v, theta, spacing_px, area=220):
    """Rear and front patch blobs of a robot at pixel (u, v) heading theta in the field
    frame (image v runs down, field y up)."""
    du, dv = spacing_px / 2 * math.cos(theta), -spacing_px / 2 * math.sin(theta)
    return blob(u - du, v - dv, area), blob(u + du, v + dv, area)


def test_pairing_makes_a_pose_with_the_right_heading():
    mapping = Orthographic(640, 480, MM_PER_PX)
    nominal_px = MARKER.patch_spacing_mm / MM_PER_PX
    theta = 0.7
    rear, front = marker_pair(400.0, 200.0, theta, nominal_px)
    (pair,) = pair_patches([rear], [front], 0.08 * 640, mapping, MARKER, 0.3)
    assert pair.rear is rear and pair.front is front
    ((x, y, heading),) = pair_poses([pair], mapping)
    assert (x, y) == pytest.approx(((400 - 319.5) * MM_PER_PX, (239.5 - 200) * MM_PER_PX))   # origin: image centre
    assert heading == pytest.approx(theta)
    assert confidence(pair, mapping, MARKER, 0.3) > 0.9
    # Backwards (front patch behind): heading turned round.
    ((_, _, back),) = pair_poses(pair_patches([front], [rear], 0.08 * 640, mapping, MARKER, 0.3), mapping)
    assert back == pytest.approx(theta - math.pi)


def test_pairing_rejects_a_pair_at_the_wrong_spacing():
    mapping = Orthographic(640, 480, MM_PER_PX)
    nominal_px = MARKER.patch_spacing_mm / MM_PER_PX
    rear, front = marker_pair(300.0, 200.0, 0.0, 1.5 * nominal_px)   # 50 % off, tolerance 30 %
    assert pair_patches([rear], [front], 0.08 * 640, mapping, MARKER, 0.3) == []
    # Without a scale the spacing cannot be judged: the nearest front patch in the window.
    (pair,) = pair_patches([rear], [front], 0.08 * 640, None, MARKER, 0.3)
    assert confidence(pair, None, MARKER, 0.3) == 1.0
    # Outside the window (0.08 × 640 = 51.2 px along u) nothing pairs either way.
    far = blob(300.0 + 60.0, 200.0)
    assert pair_patches([rear], [far], 0.08 * 640, None, MARKER, 0.3) == []


def test_pairing_takes_the_best_spacing_first_and_each_patch_once():
    mapping = Orthographic(640, 480, MM_PER_PX)
    nominal_px = MARKER.patch_spacing_mm / MM_PER_PX
    rear = blob(300.0, 200.0)
    near, good = blob(300.0 + 0.8 * nominal_px, 200.0), blob(300.0, 200.0 + nominal_px)
    (pair,) = pair_patches([rear], [near, good], 0.08 * 640, mapping, MARKER, 0.3)
    assert pair.front is good
    other_rear = blob(300.0 + 0.8 * nominal_px - nominal_px, 200.0)   # exactly nominal to `near`
    pairs = pair_patches([rear, other_rear], [near, good], 0.08 * 640, mapping, MARKER, 0.3)
    assert {(id(p.rear), id(p.front)) for p in pairs} == {(id(rear), id(good)), (id(other_rear), id(near))}


def test_id_patches_name_the_pair_whose_body_they_lie_on():
    mapping = Orthographic(640, 480, MM_PER_PX)
    a = PatchPair(*marker_pair(200.0, 200.0, 0.0, 26.7))
    b = PatchPair(*marker_pair(400.0, 200.0, 0.0, 26.7))
    name_pairs([a, b], [("id_7", [blob(405.0, 190.0)]), ("id_8", [blob(300.0, 200.0)])], mapping, MARKER)
    assert b.id_name == "id_7" and a.id_name is None   # id_8 lies on neither body (30 px reach)


# --- field mapping ----------------------------------------------------------------------

def test_field_mapping_of_goal_obstacles_and_the_learned_scale():
    mapping = Orthographic(640, 480, 2.0)     # field origin at pixel (319.5, 239.5)
    assert goal_in_field([], mapping) is None
    goal = goal_in_field([Blob(50, 10.0, 10.0, (0, 0, 1, 1)), Blob(314, 329.5, 229.5, (0, 0, 1, 1))], mapping)
    assert (goal.x_mm, goal.y_mm) == (20.0, 20.0) and goal.radius_mm == pytest.approx(2.0 * math.sqrt(314 / math.pi))
    square = Blob(100, 324.5, 244.5, (320, 240, 330, 250),
                  contour=np.array([[320, 240], [320, 249], [329, 249], [329, 240]]))
    (obstacle,) = obstacles_in_field([square], mapping)
    assert (obstacle.x_mm, obstacle.y_mm) == (10.0, -10.0)
    assert obstacle.contour_mm == [[1.0, -1.0], [1.0, -19.0], [19.0, -19.0], [19.0, -1.0]]
    scale = RobustScale(frames=3)
    assert scale.value() is None
    scale.add([40.0, 0.0], 80.0)         # a zero spacing is no estimate
    scale.add([20.0, 16.0, 32.0], 80.0)  # 2, 4, 5, 2.5: none an outlier, their mean
    assert scale.value() == pytest.approx(3.375)


# --- components: large windows remembered by their pixels (window_memo) ------------------

def large_obstacle_image(rng) -> np.ndarray:
    """A 200 x 120 px L of obstacle red, a patch beside it, on noisy grey."""
    image = np.clip(rng.normal(GREY[0], 3.0, (160, 240, 3)), 0, 255).astype(np.uint8)
    image[20:140, 20:50] = MARKER.obstacle_bgr
    image[110:140, 20:220] = MARKER.obstacle_bgr
    image[40:50, 120:130] = MARKER.rear_patch_bgr
    return image


def found_rows(found: Found) -> list[tuple]:
    return [(name, b.area, b.u, b.v, b.rect, b.label, None if b.contour is None else b.contour.tolist())
            for name, blobs in found.blobs.items() for b in blobs]


def test_a_large_window_seen_again_is_answered_from_memory_only_if_every_pixel_is_the_same(classifier):
    min_area = min_areas(CONFIG.area, classifier.names)
    components = WindowComponents(classifier, min_area)
    image = large_obstacle_image(np.random.default_rng(3))
    window = [(10, 10, 230, 150)]
    first = components.measure_reaching(image, window)
    measured = []
    kernel = components._finder.find_rows
    components._finder.find_rows = lambda *a: measured.append(a) or kernel(*a)
    again = components.measure_reaching(image.copy(), window)
    assert not measured                                             # from memory
    assert [(found_rows(f), s) for f, s in again] == [(found_rows(f), s) for f, s in first]
    assert again[0][0].of("obstacle")[0] is not first[0][0].of("obstacle")[0]   # fresh blobs to change
    # One pixel off the sampled grid is changed: the window is measured again, and the
    # L is one pixel smaller, as a fresh measurement says.
    changed = image.copy()
    changed[139, 217] = GREY
    answer = components.measure_reaching(changed, window)
    assert len(measured) == 1
    fresh = WindowComponents(classifier, min_area).measure_reaching(changed, window)
    assert [(found_rows(f), s) for f, s in answer] == [(found_rows(f), s) for f, s in fresh]
    assert answer[0][0].of("obstacle")[0].area == first[0][0].of("obstacle")[0].area - 1


def test_a_memo_that_never_hits_keeps_few_windows_and_still_finds_one_that_repeats(classifier):
    """A live camera's noise never repeats a large window: from MEMO_PROBE_MISSES misses
    in a row on, the memo keeps only every MEMO_PROBE_MISSES-th window, and a window
    seen again after one it kept is answered from memory."""
    components = WindowComponents(classifier, min_areas(CONFIG.area, classifier.names))
    memo, window = components._memo, [(10, 10, 230, 150)]
    rng = np.random.default_rng(4)
    images = [large_obstacle_image(rng) for _ in range(2 * MEMO_PROBE_MISSES)]   # new sensor noise every frame
    newest_kept = []
    recalls = []   # windows whose classes were looked up apart, to keep
    recall = components._finder.recall_classes
    components._finder.recall_classes = lambda *a: recalls.append(a) or recall(*a)
    for image in images[:-1]:
        components.measure_reaching(image, window)
        newest_kept.append(next(reversed(memo._entries))[1])
    assert memo.misses_in_a_row == len(images) - 1
    assert len(recalls) == MEMO_PROBE_MISSES   # the others the kernel classified, as with no memo
    sample = [memo.key(image, window[0])[1] for image in images]
    # Up to the probe threshold every window is kept; after it, only the threshold's own.
    assert newest_kept[:MEMO_PROBE_MISSES] == sample[:MEMO_PROBE_MISSES]
    assert set(newest_kept[MEMO_PROBE_MISSES:]) == {sample[MEMO_PROBE_MISSES - 1]}
    components.measure_reaching(images[-1], window)   # the next kept one ...
    measured = []
    kernel = components._finder.find_rows
    components._finder.find_rows = lambda *a: measured.append(a) or kernel(*a)
    components.measure_reaching(images[-1].copy(), window)   # ... seen again is not measured again
    assert not measured and memo.misses_in_a_row == 0


def recorded_recalls(components: WindowComponents) -> list[np.ndarray]:
    """Each later recall_classes call's source per row (>= 0: from memory, < 0: looked up)."""
    sources, recall = [], components._finder.recall_classes

    def recording_recall(*args):
        classes, source = recall(*args)
        sources.append(source)
        return classes, source

    components._finder.recall_classes = recording_recall
    return sources


def test_a_patch_moving_inside_a_large_window_is_measured_as_without_memory(classifier, monkeypatch):
    """Frames of two noise layers, taken in turn, with a patch moving inside the L's
    window: every frame measures what a memo-less measurement does, and from the
    third frame on most of the window's rows come from the last frame of the same
    layer (the patch's rows looked up again), and the L's outline from memory."""
    min_area = min_areas(CONFIG.area, classifier.names)
    components = WindowComponents(classifier, min_area)
    rng = np.random.default_rng(5)
    layers = [large_obstacle_image(rng) for _ in range(2)]
    window = [(10, 10, 230, 150)]
    sources = recorded_recalls(components)
    outlined, outline = [], components_stage.mask_outline
    monkeypatch.setattr(components_stage, "mask_outline", lambda mask, rect: outlined.append(rect) or outline(mask, rect))
    for t in range(10):
        image = layers[t % 2].copy()
        image[60:70, 60 + 9 * t:70 + 9 * t] = MARKER.front_patch_bgr
        answer = components.measure_reaching(image, window)
        fresh = WindowComponents(classifier, min_area).measure_reaching(image, window)
        assert [(found_rows(f), s) for f, s in answer] == [(found_rows(f), s) for f, s in fresh]
        assert len(answer[0][0].of("front_patch")) == 1
    looked_up = [np.flatnonzero(source < 0).tolist() for source in sources]
    assert looked_up[:2] == [list(range(140))] * 2
    assert all(rows == list(range(50, 60)) for rows in looked_up[2:])   # the patch's rows, 60-70 in the image
    assert len(outlined) == 1 + 10   # the L once; each fresh measurement's own


def test_a_window_grown_at_its_edge_takes_its_rows_from_the_windows_kept_at_its_old_place(classifier):
    """A patch at a large window's edge grows and shrinks it by a few rows from frame to
    frame: the rows it shares with a window kept at the old place, under the same noise
    layer, come from memory; every frame is measured as without memory."""
    min_area = min_areas(CONFIG.area, classifier.names)
    components = WindowComponents(classifier, min_area)
    rng = np.random.default_rng(9)
    layers = [large_obstacle_image(rng) for _ in range(2)]
    places = [(10, 10, 230, 150), (10, 10, 230, 150), (10, 4, 230, 150), (10, 4, 230, 150), (10, 10, 236, 150)]
    sources = recorded_recalls(components)
    for t, place in enumerate(places):
        image = layers[t % 2].copy()
        image[60:70, 60 + 9 * t:70 + 9 * t] = MARKER.front_patch_bgr
        answer = components.measure_reaching(image, [place])
        fresh = WindowComponents(classifier, min_area).measure_reaching(image, [place])
        assert [(found_rows(f), s) for f, s in answer] == [(found_rows(f), s) for f, s in fresh]
    looked_up = [np.flatnonzero(source < 0).tolist() for source in sources]
    assert looked_up[:2] == [list(range(140))] * 2
    # Grown by six rows at the top: those and the patch's rows are looked up, the rest recalled.
    assert looked_up[2] == looked_up[3] == list(range(6)) + list(range(56, 66))
    # Grown sideways: no earlier window holds a whole row.
    assert len(looked_up[4]) == 140


def test_the_robot_inside_exp12s_u_is_seen_as_by_a_pipeline_that_remembers_no_window(monkeypatch):
    """exp12's U under the emulated camera's noise layers, the robot driving inside the
    U's window: every frame's poses (robot, goal, the U's outline) are those of a
    pipeline that forgets its windows every frame, and most rows of the U's window
    come from memory."""
    from fieldnav.services.field_emu.render import Renderer
    from fieldnav.services.vision.pipeline import VisionPipeline
    from fieldnav.services.vision.window_components import ComponentFinder
    from fieldnav.sim.experiments import resolve_scene
    scene = resolve_scene("exp12")
    renderer = Renderer(scene, MARKER, seed=0)
    sources, recall = [], ComponentFinder.recall_classes

    def recording_recall(self, *args):
        classes, source = recall(self, *args)
        sources.append(source)
        return classes, source

    monkeypatch.setattr(ComponentFinder, "recall_classes", recording_recall)
    remembering, forgetting = VisionPipeline(CONFIG), VisionPipeline(CONFIG)
    for k in range(30):
        frame = renderer.render([(-200.0 + 10.0 * k, 160.0, math.pi, 1)], 0.1 * k)
        forgetting._components = WindowComponents(forgetting.classifier, forgetting._min_area)
        seen = remembering.process(frame, stamp_ns=k, seq=k, mm_per_px=3.0)
        assert seen == forgetting.process(frame, stamp_ns=k, seq=k, mm_per_px=3.0)
        assert not seen.robots[0].missing and len(seen.obstacles) == 1
    mostly_recalled = [s for s in sources if 2 * (s >= 0).sum() > s.size]
    assert len(mostly_recalled) >= 10 and all((s < 0).any() for s in mostly_recalled)   # the robot's rows looked up


def test_pairing_looks_past_no_front_in_reach_of_a_rear():
    """pair_patches reads only the fronts within reach along u (sorted fronts, a pixel
    more each side): its pairs are those of every rear against every front, also for
    fronts at exactly the half window, or a float's width inside or outside it."""
    marker, tolerance = CONFIG.marker, CONFIG.search.spacing_tolerance
    rng = np.random.default_rng(7)
    for trial in range(400):
        half = float(rng.choice([20.0, 48.0, 150.0]))
        rears = [Blob(40, float(rng.uniform(0, 300)), float(rng.uniform(0, 300)), (0, 0, 1, 1), 1)
                 for _ in range(int(rng.integers(1, 12)))]
        fronts = []
        for _ in range(int(rng.integers(1, 12))):
            rear = rears[int(rng.integers(len(rears)))]
            du = float(rng.choice([half, -half, np.nextafter(half, 0), np.nextafter(half, 1e9), rng.uniform(-2, 2) * half]))
            fronts.append(Blob(40, rear.u + du, rear.v + float(rng.uniform(-1, 1) * half), (0, 0, 1, 1), 1))
        for mapping in (Orthographic(640, 480, float(rng.uniform(1.0, 6.0))), None):
            expected = every_rear_with_every_front(rears, fronts, half, mapping, marker.patch_spacing_mm, tolerance)
            pairs = pair_patches(rears, fronts, half, mapping, marker, tolerance)
            assert [(rears.index(p.rear), fronts.index(p.front)) for p in pairs] == expected, trial


def test_outlines_mapped_before_are_the_same_numbers_in_new_lists():
    """FieldOutlines answers an outline seen before from memory (a read-only one also by
    the array itself): the numbers to_field gives, in new lists (a caller may change its
    message in place), and a calibrated view's outlines are mapped afresh."""
    from fieldnav.services.vision.field_mapping import FieldOutlines
    outlines = FieldOutlines()
    rng = np.random.default_rng(11)
    for _ in range(50):
        mapping = Orthographic(640, 480, float(rng.choice([2.0, 3.0, 3.3])))
        contour = rng.integers(0, 640, (int(rng.integers(3, 40)), 2)).astype(np.int32)
        contour.flags.writeable = bool(rng.integers(2))   # read-only: known by the array itself too
        first = outlines.outline_mm(contour, mapping)
        first[0][0] = 1e9                      # changed in place by its receiver
        assert outlines.outline_mm(contour.copy(), mapping) == mapping.to_field(contour).tolist()
        assert outlines.outline_mm(contour, mapping) == mapping.to_field(contour).tolist()
    other = Orthographic(640, 480, 2.5)   # another scale: not the first one's answer
    assert outlines.outline_mm(contour, other) == other.to_field(contour).tolist()
