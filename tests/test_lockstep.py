"""The lockstep runner: deterministic, preset-aware, and the same code as the live loop."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fieldnav.lockstep import run_scenario
from fieldnav.presets import PRESETS, get_preset
from fieldnav.scene import load_scene
from fieldnav.variants import variant_setup

DEMO = Path(__file__).resolve().parents[1] / "scenes" / "demo.toml"


def run(preset="thesis", seed=0, truth=False, **kw):
    navigator, params = variant_setup("thesis")
    return run_scenario(load_scene(DEMO), navigator=navigator, params=params, preset=get_preset(preset),
                        seed=seed, truth=truth, **kw)


def test_same_seed_same_run_to_the_last_bit():
    a, b = run(preset="ssl", seed=3), run(preset="ssl", seed=3)
    assert a.outcome == b.outcome and a.time_s == b.time_s
    assert np.array_equal(a.path, b.path)


def test_seed_changes_noise_and_command_loss():
    a, b = run(preset="ssl", seed=1), run(preset="ssl", seed=2)
    assert not np.array_equal(a.path, b.path)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_reaches_the_demo_goal(preset):
    result = run(preset=preset)
    assert result.outcome == "reached", result.as_dict()
    assert result.frames == pytest.approx(result.time_s * get_preset(preset).camera_fps, abs=2)


def test_vision_and_truth_agree_on_the_demo():
    seen, true = run(truth=False), run(truth=True)
    assert seen.outcome == true.outcome == "reached"
    assert abs(seen.path_mm - true.path_mm) < 0.05 * true.path_mm


def test_unknown_preset_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown preset 'fast' \\(presets: ideal, thesis, ssl\\)"):
        get_preset("fast")


def test_run_folder_without_movie(tmp_path):
    run(record_dir=tmp_path / "run", movie=False)
    assert (tmp_path / "run" / "motion_history.png").exists()
    assert not list((tmp_path / "run").glob("movie.*"))
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["outcome"] == "reached"


def test_lockstep_benchmark_prints_its_figures():
    out = subprocess.run([sys.executable, "-m", "fieldnav", "bench", "lockstep", "--repeat", "1", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["mode"] for r in rows] == ["vision", "truth"]
    for r in rows:
        assert r["outcome"] == "reached" and r["speedup_vs_real_time"] > 0 and r["frames"] > 0
        print(f"\nlockstep {r['mode']}: {r['speedup_vs_real_time']}x real time, {r['ms_per_frame']} ms per frame")
