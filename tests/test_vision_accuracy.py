"""The generated accuracy test set (reduced) against the issue's targets, and the
benchmark command's output shape (figures are printed, never asserted)."""
from __future__ import annotations

import json

import pytest

from fieldnav.services.vision.tools import bench, testset
from fieldnav.services.vision.tools.accuracy import evaluate, format_table
from fieldnav.services.vision.config import load_vision_config

CONFIG = load_vision_config()
CASES_PER_RESOLUTION = 10


@pytest.fixture(scope="module")
def rows():
    out = []
    for width, height in testset.RESOLUTIONS:
        out.append(evaluate(testset.accuracy_cases(width, height, CASES_PER_RESOLUTION, CONFIG.marker, seed=1),
                            CONFIG))
    print("\n" + format_table(out))
    return out


def test_test_set_covers_the_conditions_the_issue_names():
    cases = testset.accuracy_cases(640, 480, CASES_PER_RESOLUTION, CONFIG.marker, seed=1)
    cams = [c.scene.camera for c in cases]
    assert len({c.floor_bgr for c in cams}) >= 3
    assert min(c.brightness for c in cams) < 0.85 and max(c.brightness for c in cams) > 1.15
    assert any(abs(c.gradient) > 0.15 for c in cams) and any(c.vignette > 0.15 for c in cams)
    assert any(c.blur_px > 0 for c in cams) and all(c.noise_sigma >= 1.0 for c in cams)
    kinds = {len(o.vertices_mm) if o.kind == "polygon" else 0 for c in cases for o in c.obstacles}
    assert {0, 4, 6} <= kinds  # circles, rotated rectangles, L shapes


@pytest.mark.parametrize("index", range(len(testset.RESOLUTIONS)))
def test_accuracy_meets_the_targets(rows, index):
    r = rows[index]
    assert r.robots_missed == 0 and r.phantom_robots == 0
    assert r.goals_missed == 0
    assert r.p95_position_mm <= 5.0
    assert r.p95_heading_deg <= 2.0
    assert r.p95_goal_mm <= 5.0
    assert r.obstacle_recall == 1.0 and r.obstacle_precision == 1.0


def test_bench_json_has_one_object_per_configuration(capsys):
    assert bench.main(["--json", "--frames", "2", "--passes", "3", "--baseline-passes", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    objects = [json.loads(line) for line in lines]
    assert [(o["width"], o["height"], o["robots"]) for o in objects] == \
        [(640, 480, 1), (640, 480, 11), (1280, 960, 1), (1280, 960, 11)]
    for o in objects:
        assert set(o) == {"width", "height", "robots", "ms_per_frame", "baseline_ms_per_frame", "ratio",
                          "median_paired_ratio_to_one_robot"}
        assert o["ms_per_frame"] > 0 and o["baseline_ms_per_frame"] > 0
        assert o["ratio"] == pytest.approx(o["baseline_ms_per_frame"] / o["ms_per_frame"], rel=0.01)
        paired = o["median_paired_ratio_to_one_robot"]
        assert (paired is None) if o["robots"] == 1 else paired > 0
    print("\n" + "\n".join(lines))


def test_bench_pairs_each_pass_with_the_one_robot_pass_of_its_round():
    """The ratio is the median of per-round ratios, not a ratio of bests: a one-robot
    pass slowed by the machine pairs only with the pass beside it."""
    one_robot = [2.0, 1.0, 2.0]     # the second round ran on a faster CPU, then the 11-robot pass on a slower one
    eleven = [2.6, 2.0, 2.6]
    assert min(eleven) / min(one_robot) == pytest.approx(2.0)
    assert bench.median_paired_ratio(one_robot, eleven) == pytest.approx(1.3)   # of 1.3, 2.0, 1.3
    assert bench.median_paired_ratio([1.0, 2.0], [1.5, 2.0]) == pytest.approx(1.25)


def test_bench_accuracy_table_prints(capsys):
    assert bench.main(["--accuracy", "--cases", "2", "--heldout-seeds", "1"]) == 0
    out = capsys.readouterr().out
    assert "p95 position mm" in out and "640×480" in out and "1280×960" in out and "scale from patches" in out
    assert "| all at once | given | 1 |" in out and "| JPEG q40 | from patches | 8 |" in out
