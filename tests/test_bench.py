"""`fieldnav bench render|planner|emulator`: the timings that used to be printed by tests.

These only check that each benchmark runs and reports its figure; the figures themselves
are for people (`fieldnav bench planner`), not for assertions.
"""
from __future__ import annotations

import json

import pytest

from fieldnav.apps.bench import main as bench_main
from fieldnav.services.planner.registry import list_navigators


def rows(capsys, argv):
    assert bench_main(argv + ["-n", "3", "--repeat", "1", "--json"]) == 0
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()]


def test_render_reports_ms_per_frame(capsys):
    (row,) = rows(capsys, ["render"])
    assert row["scenario"] == "demo" and row["frames"] == 3 and row["ms_per_frame"] > 0


def test_planner_reports_every_navigator(capsys):
    out = rows(capsys, ["planner"])
    assert [r["navigator"] for r in out] == list(list_navigators())
    assert all(r["outline_points"] == 500 and r["us_per_call"] > 0 for r in out)


def test_emulator_reports_us_per_tick(capsys):
    (row,) = rows(capsys, ["emulator"])
    assert row["ticks"] == 30 and row["us_per_tick"] > 0


def test_plain_text_and_unknown_benchmark(capsys):
    assert bench_main(["emulator", "-n", "2", "--repeat", "1"]) == 0
    assert "us per 10 ms tick" in capsys.readouterr().out
    assert bench_main(["nonsense"]) == 2
    assert "unknown benchmark 'nonsense'" in capsys.readouterr().err
    assert bench_main(["render", "--scenario", "no-such-scene", "-n", "1"]) == 2


@pytest.mark.parametrize("name", ["render", "planner", "emulator"])
def test_listed_in_the_help(name, capsys):
    assert bench_main(["--help"]) == 0
    assert f"fieldnav bench {name}" in capsys.readouterr().out
