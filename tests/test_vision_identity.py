"""Id patterns for a team (services/vision/id_patterns.py, stages/identity.py): eleven
robots in one image, each named right in any heading; identity kept through the
team scenes' crossings; a dot not seen leaves a robot unnamed, never misnamed."""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import cv2
import pytest

from fieldnav.core.scene import load_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.config import VisionConfigError, default_config_text, parse_vision_config
from fieldnav.services.vision.id_patterns import MAX_PATTERNS, IdPatterns
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.stages.blobs import Blob
from fieldnav.services.vision.stages.identity import read_patterns
from fieldnav.services.vision.stages.pairing import PatchPair
from fieldnav.services.vision.tools import detect, testset

SCENES = Path(__file__).resolve().parents[1] / "scenes"
TEAM = list(range(1, 12))
NS = 1_000_000_000


def team_config(robots=TEAM, **pattern):
    data = tomllib.loads(default_config_text())
    data["id_pattern"].update(robots=list(robots), **pattern)
    return parse_vision_config(data, "team.toml")


CONFIG = team_config()


def test_every_pattern_is_four_dots_and_no_two_patterns_are_alike():
    p = IdPatterns(robots=tuple(range(1, MAX_PATTERNS + 1)))
    codes = {tuple(colour for _, _, colour in p.dots(k)) for k in range(1, MAX_PATTERNS + 1)}
    assert len(codes) == MAX_PATTERNS
    assert all(len(p.dots(k)) == 4 for k in range(1, MAX_PATTERNS + 1))
    assert p.pattern_of(5) == 5 and p.robot_of(5) == 5 and p.pattern_of(99) is None and p.dots_of(99) == []


@pytest.mark.parametrize("turn", range(8))
@pytest.mark.parametrize("mm_per_px", [3.0, 0.0])
def test_eleven_robots_in_one_image_each_named_by_its_pattern_in_any_heading(turn, mm_per_px):
    renderer = Renderer(testset.bench_scene(640, 480), CONFIG.marker, seed=turn)
    # Every robot in another heading; over the eight turns each one goes all the way round.
    poses = [(x, y, turn * math.pi / 4 + 0.57 * k, rid)
             for k, ((x, y), rid) in enumerate(zip(testset.bench_loop_centres(11), TEAM))]
    image = renderer.render(poses, 0.0)
    # No tracks, robots given in no order: only the patterns can name them.
    seen = VisionPipeline(CONFIG, robot_ids=TEAM).process(image, 0, 0, mm_per_px)
    by_id = {r.id: r for r in seen.robots}
    tolerance_mm = 3.0 if mm_per_px else 15.0   # the scale measured from the patches is a few % off
    for x, y, theta, rid in poses:
        r = by_id[rid]
        assert not r.missing and math.hypot(r.x_mm - x, r.y_mm - y) < tolerance_mm, (rid, r)
        assert math.cos(r.theta_rad - theta) > 0.999


def test_detect_reports_every_robot_of_a_team_with_its_id(tmp_path, capsys):
    config = tmp_path / "team.toml"
    config.write_text("[id_pattern]\nrobots = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]\n")
    poses = [(x, y, 1.1 * k, rid) for k, ((x, y), rid) in enumerate(zip(testset.bench_loop_centres(11), TEAM))]
    image = tmp_path / "team.png"
    cv2.imwrite(str(image), Renderer(testset.bench_scene(640, 480), CONFIG.marker).render(poses, 0.0))
    assert detect.main([str(image), "--config", str(config), "--robots", "1-11", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(r["id"] for r in out["robots"]) == TEAM and out["missing"] == []
    for r in out["robots"]:
        x, y, _, _ = poses[r["id"] - 1]
        assert math.hypot(r["x_mm"] - x, r["y_mm"] - y) < 3.0
    # Robot 12 wears no pattern: asked for, it is missing.
    assert detect.main([str(image), "--config", str(config), "--robots", "10-12", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in out["robots"]] == [10, 11] and out["missing"] == [12]


def pair_at(u: float, v: float, spacing_px: float = 26.67) -> PatchPair:
    """A robot heading along +u (field +x) in the image."""
    return PatchPair(Blob(220, u - spacing_px / 2, v, (0, 0, 0, 0)), Blob(220, u + spacing_px / 2, v, (0, 0, 0, 0)))


def dots_of(pattern: IdPatterns, number: int, u: float, v: float, mm_per_px: float = 3.0):
    """The pattern's dot blobs for a robot at (u, v) heading along +u; left is up (-v)."""
    dots = ([], [])
    for ahead, left, colour in pattern.dots(number):
        dots[colour].append(Blob(120, u + ahead / mm_per_px, v - left / mm_per_px, (0, 0, 0, 0)))
    return dots


def test_a_dot_not_seen_leaves_the_robot_unnamed_rather_than_misnamed():
    pattern = CONFIG.marker.id_pattern
    for number in range(1, 12):
        pairs = [pair_at(300, 200)]
        assert read_patterns(pairs, dots_of(pattern, number, 300, 200), pattern, 80.0, None) == [number]
        assert pairs[0].id_name == f"pattern {number}"
        for hidden in range(4):
            dots = dots_of(pattern, number, 300, 200)
            flat = [(c, b) for c in (0, 1) for b in dots[c]]
            colour, blob = sorted(flat, key=lambda cb: (cb[1].u > 300, cb[1].v > 200))[hidden]
            dots[colour].remove(blob)
            pairs = [pair_at(300, 200)]
            assert read_patterns(pairs, dots, pattern, 80.0, None) == [None] and pairs[0].id_name is None
    # Another robot's dots, a body away, are not read as this one's.
    pairs = [pair_at(300, 200), pair_at(360, 200)]
    both = [a + b for a, b in zip(dots_of(pattern, 3, 300, 200), dots_of(pattern, 9, 360, 200))]
    assert read_patterns(pairs, both, pattern, 80.0, None) == [3, 9]


def test_pattern_configuration_errors_name_the_field():
    with pytest.raises(VisionConfigError, match=r"id_pattern.robots: a robot wears one pattern"):
        team_config(robots=[1, 1])
    with pytest.raises(VisionConfigError, match=r"id_pattern.robots: at most 16 patterns"):
        team_config(robots=range(17))
    with pytest.raises(VisionConfigError, match=r"id_pattern.side_mm: the dots reach 102.5 mm"):
        team_config(side_mm=80.0, forward_mm=20.0, radius_mm=20.0)
    with pytest.raises(VisionConfigError, match=r"id_pattern.side_mm: the dots overlap the rear or front patch"):
        team_config(side_mm=30.0, radius_mm=10.0)
    assert team_config(robots=[]).marker.id_pattern is None


PAST_CENTRE_MM = 250.0   # how far beyond the field's centre each robot drives before it turns back
# Robot k sets off this long after robot k - 1: two robots pass 200-230 mm apart (bodies 180 mm).
STAGGER_S = {"team4-cross": 2.9, "team8-circle": 4.2, "team11-circle": 5.1}


def there_and_back(scene, speed_mm_s: float, stagger_s: float):
    """Each robot of the scene drives from its start towards its goal, through the
    centre where the scene's paths cross, PAST_CENTRE_MM beyond it, and back; robot k
    sets off stagger_s after robot k - 1, so that one crosses the centre as the other
    comes back through it, their bodies never meeting (the others wait at their starts)."""
    def poses(t: float):
        out = []
        for k, r in enumerate(scene.robots):
            (gx, gy), _ = scene.target_of(r)
            heading = math.atan2(gy - r.y_mm, gx - r.x_mm)
            reach = math.hypot(r.x_mm, r.y_mm) + PAST_CENTRE_MM
            s = max(0.0, (t - k * stagger_s) * speed_mm_s)
            s, theta = (s, heading) if s <= reach else (max(0.0, 2 * reach - s), heading + math.pi)
            out.append((r.x_mm + s * math.cos(heading), r.y_mm + s * math.sin(heading), theta, r.id))
        return out
    return poses


def closest_approach_mm(trajectory, duration_s: float, dt: float) -> float:
    return min(math.hypot(a[0] - b[0], a[1] - b[1]) for i in range(int(duration_s / dt))
               for poses in [trajectory(i * dt)] for k, a in enumerate(poses) for b in poses[k + 1:])


@pytest.mark.parametrize("name", ["team4-cross", "team8-circle", "team11-circle"])
@pytest.mark.parametrize("patterns", [True, False])
def test_identity_is_kept_through_the_team_scenes_crossings(name, patterns):
    """With patterns, and by the tracker's gating alone without them."""
    scene = load_scene(SCENES / f"{name}.toml")
    ids = [r.id for r in scene.robots]
    config = team_config(robots=ids) if patterns else team_config(robots=[])
    renderer = Renderer(scene, config.marker, seed=7)
    speed, dt = 300.0, 0.1         # 300 mm/s: the tracker's top speed
    longest_s = 2 * (max(math.hypot(r.x_mm, r.y_mm) for r in scene.robots) + PAST_CENTRE_MM) / speed
    stagger = STAGGER_S[name]
    trajectory = there_and_back(scene, speed, stagger)
    duration_s = (len(ids) - 1) * stagger + longest_s
    assert 200.0 < closest_approach_mm(trajectory, duration_s, dt / 4) < 300.0   # close, never touching
    pipeline = VisionPipeline(config, robot_ids=ids)
    for x, y, theta, rid in trajectory(0.0):
        pipeline.tracker.seed(rid, x, y, theta, 0)
    frames = int(duration_s / dt) + 2
    for i in range(frames):
        truth = trajectory(i * dt)
        seen = pipeline.process(renderer.render(truth, i * dt), int(round(i * dt * NS)), i, scene.camera.mm_per_px)
        by_id = {r.id: r for r in seen.robots}
        for x, y, _, rid in truth:
            r = by_id[rid]
            assert not r.missing and math.hypot(r.x_mm - x, r.y_mm - y) < 3.0, f"frame {i}: robot {rid} swapped?"


def test_a_scene_whose_robots_wear_patterns_runs_through_vision_in_the_lockstep_runner():
    import tomllib
    from fieldnav.core.scene import SceneError, parse_scene
    from fieldnav.sim.lockstep import run_scenario
    from fieldnav.sim.presets import get_preset
    from fieldnav.sim.variants import variant_setup
    data = tomllib.loads((SCENES / "team2-swap.toml").read_text())
    scene = parse_scene({**data, "id_patterns": True}, "team2-swap-patterns.toml")
    assert scene.id_patterns
    navigator, params = variant_setup("thesis")
    result = run_scenario(scene, navigator=navigator, params=params, preset=get_preset("thesis-lab"), truth=False)
    assert [r.outcome for r in result.robots] == ["reached", "reached"] and result.min_clearance_mm > 5.0
    with pytest.raises(SceneError, match=r"id_patterns: expected true or false"):
        parse_scene({**data, "id_patterns": "yes"}, "bad.toml")
