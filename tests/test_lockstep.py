"""The lockstep runner: deterministic, preset-aware, and the same code as the live loop."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fieldnav.sim.lockstep import run_scenario
from fieldnav.sim.presets import PRESETS, get_preset
from fieldnav.core.scene import load_scene
from fieldnav.sim.variants import variant_setup

DEMO = Path(__file__).resolve().parents[1] / "scenes" / "demo.toml"


def run(preset="thesis-lab", seed=0, truth=False, **kw):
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
    with pytest.raises(ValueError, match="unknown preset 'fast' \\(presets: ideal, thesis-lab, ssl\\)"):
        get_preset("fast")


def test_run_folder_without_movie(tmp_path):
    run(record_dir=tmp_path / "run", movie=False)
    assert (tmp_path / "run" / "motion_history.png").exists()
    assert not list((tmp_path / "run").glob("movie.*"))
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["outcome"] == "reached"


def test_lockstep_benchmark_prints_its_figures():
    """Per scenario and mode a row; over several scenarios, how many reach 100x real
    time, the median and the lowest."""
    out = subprocess.run([sys.executable, "-m", "fieldnav", "bench", "lockstep", "--scenario", "exp09",
                          "--scenario", "demo", "--repeat", "1", "--json"],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    rows, summaries = [r for r in lines if "mode" in r], [r for r in lines if "summary" in r]
    assert [(r["scenario"], r["mode"]) for r in rows] == [
        ("exp09-goal-near-obstacle", "vision"), ("exp09-goal-near-obstacle", "truth"), ("demo", "vision"), ("demo", "truth")]
    for r in rows:
        assert r["outcome"] == "reached" and r["speedup_vs_real_time"] > 0 and r["frames"] > 0
        print(f"\nlockstep {r['scenario']} {r['mode']}: {r['speedup_vs_real_time']}x real time, {r['ms_per_frame']} ms per frame")
    for summary in summaries:
        speeds = [r["speedup_vs_real_time"] for r in rows if r["mode"] == summary["summary"]]
        assert summary["scenarios"] == 2 and summary["lowest"] == min(speeds)
        assert summary["at_least_100x"] == sum(v >= 100 for v in speeds)
    assert [s["summary"] for s in summaries] == ["vision", "truth"]


PIPELINE_CHECK = r"""
import json, sys
import numpy as np
import fieldnav.sim.lockstep as L
import fieldnav.sim.vision_worker as LV
from fieldnav.sim.presets import get_preset
from fieldnav.core.scene import load_scene
from fieldnav.sim.variants import variant_setup
used = []
make = LV.make_vision
def spy(*a, **k):
    v = make(*a, **k); used.append(type(v).__name__); return v
L.make_vision = spy
navigator, params = variant_setup("thesis")
out = {}
for preset in ("thesis-lab", "ssl"):
    runs = [L.run_scenario(load_scene(sys.argv[1]), navigator=navigator, params=params,
                           preset=get_preset(preset), seed=4, pipelined=p) for p in (False, True)]
    out[preset] = {"same": bool(np.array_equal(runs[0].path, runs[1].path)) and runs[0].outcome == runs[1].outcome,
                   "outcome": runs[1].outcome}
out["used"] = used
print(json.dumps(out))
"""


def test_pipelined_vision_gives_the_same_run_as_inline():
    """Vision on the other core (a forked worker) sees the same frames in the same order:
    the run is identical to the inline one, bit for bit. In a fresh process, so the fork
    happens where it is allowed (no Zenoh threads)."""
    out = subprocess.run([sys.executable, "-c", PIPELINE_CHECK, str(DEMO)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["used"] == ["InlineVision", "ParallelVision"] * 2
    assert result["thesis-lab"] == {"same": True, "outcome": "reached"}
    assert result["ssl"] == {"same": True, "outcome": "reached"}


DRAWING_SIDES_CHECK = r"""
import json, sys
import numpy as np
import fieldnav.sim.lockstep as L
import fieldnav.sim.vision_worker as LV
from fieldnav.sim.presets import get_preset
from fieldnav.core.scene import load_scene
from fieldnav.sim.variants import variant_setup
read = LV.ParallelVision._read_oldest
drawn_by = {"worker": 0, "runner": 0}
def forced(self):          # whatever the timing says, the side under test draws every frame
    read(self)
    self._worker_draws = SIDE == "worker"
def counting(self, *a):
    drawn_by["worker" if self._worker_draws else "runner"] += 1
    return submit(self, *a)
submit = LV.ParallelVision.submit_moment
LV.ParallelVision._read_oldest, LV.ParallelVision.submit_moment = forced, counting
navigator, params = variant_setup("hybrid")
scene = load_scene(sys.argv[1])
run = lambda pipelined: L.run_scenario(scene, navigator=navigator, params=params, preset=get_preset("thesis-lab"),
                                       pipelined=pipelined)
inline = run(False)
out = {}
for SIDE in ("worker", "runner"):
    drawn_by = {"worker": 0, "runner": 0}
    piped = run(True)
    out[SIDE] = {"same": bool(np.array_equal(inline.path, piped.path)) and inline.outcome == piped.outcome,
                 "drawn_by": max(drawn_by, key=drawn_by.get), "by_the_other": min(drawn_by.values())}
print(json.dumps(out))
"""


def test_frames_drawn_by_the_worker_or_the_runner_give_the_same_run():
    """The pipelined runner hands each frame over as a moment (the worker draws it) or
    as its drawn windows (the runner draws it), by which side has the time: forced to
    either side (from the third frame: the first answer is read after the second frame
    went), a scene with a moving obstacle runs as inline, bit for bit."""
    scene = Path(__file__).resolve().parents[1] / "scenes" / "dynamic1-moving-obstacle.toml"
    out = subprocess.run([sys.executable, "-c", DRAWING_SIDES_CHECK, str(scene)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["worker"]["same"] and result["runner"]["same"]
    assert result["worker"]["drawn_by"] == "worker" and result["runner"]["drawn_by"] == "runner"
    assert result["worker"]["by_the_other"] == 0 and result["runner"]["by_the_other"] == 2


def test_vision_stays_inline_where_a_fork_is_unsafe():
    from fieldnav.core.bus import Bus, BusOptions
    from fieldnav.sim.vision_worker import InlineVision, fork_is_safe, make_vision, stop_shared_worker
    from fieldnav.services.vision.config import load_vision_config
    stop_shared_worker()                                  # one forked by an earlier test would be reused
    with Bus("test", BusOptions()):                       # a Zenoh session: its runtime threads run
        assert not fork_is_safe()
        vision = make_vision(load_scene(DEMO), 0, load_vision_config(), [1], pipelined=True)
        assert isinstance(vision, InlineVision)
        vision.close()


def test_ctrl_c_ends_a_run_of_all_scenarios_cleanly():
    """Ctrl-C reaches the runner and its vision worker alike: exit 130, no traceback,
    no process left behind."""
    import os
    import signal
    runner = subprocess.Popen([sys.executable, "-m", "fieldnav", "scenario", "run", "all"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
    assert runner.stdout.readline()                     # the first run is done, the worker up
    os.killpg(runner.pid, signal.SIGINT)                # as a terminal does
    out, err = runner.communicate(timeout=30)
    assert runner.returncode == 130, err
    assert "Traceback" not in err
    with pytest.raises(ProcessLookupError):             # the whole group is gone
        os.killpg(runner.pid, 0)
