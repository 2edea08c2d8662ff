"""The commands fail as a person can act on: non-zero exit, one line naming the problem,
no traceback, no hang (issue #16). Each runs as a real subprocess, from a folder that is
not the repository, as a user would."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TIMEOUT_S = 60


def fieldnav(*args: str, cwd: Path, timeout: float = TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fieldnav", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def one_line(result: subprocess.CompletedProcess) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert "Traceback" not in result.stderr, result.stderr
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.mark.parametrize("args, expected_code, words", [
    (("bench", "lockstep", "--repeat", "0"), 2, ["--repeat", "1 or more"]),
    (("scenario", "run", "exp12", "--seed", "-3"), 2, ["--seed", "-3"]),
    (("router", "--listen", "tcpp/127.0.0.1:7000"), 2, ["tcpp", "unknown protocol"]),
    (("demo", "--time-limit", "-5"), 2, ["--time-limit", "-5"]),
    (("radio", "encode", "--id", "300", "--vl", "1", "--vr", "1"), 2, ["robot_id", "0..255", "300"]),
    (("nope",), 2, ["unknown command", "nope"]),
])
def test_bad_arguments_get_one_line_and_a_non_zero_exit(tmp_path, args, expected_code, words):
    result = fieldnav(*args, cwd=tmp_path)
    assert result.returncode == expected_code
    line = one_line(result)
    assert all(w in line for w in words), line


def test_a_service_that_cannot_reach_its_router_says_so_and_exits(tmp_path, free_port):
    port = free_port()
    result = fieldnav("vision", "--connect", f"tcp/127.0.0.1:{port}", cwd=tmp_path, timeout=20)
    assert result.returncode == 1
    line = one_line(result)
    assert line.startswith("fieldnav vision:") and f"127.0.0.1:{port}" in line, line


def test_bench_lockstep_runs_from_any_folder(tmp_path):
    result = fieldnav("bench", "lockstep", "--repeat", "1", "--json", cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    assert '"scenario": "demo"' in result.stdout


def test_radio_says_at_start_that_its_port_cannot_be_opened(tmp_path, free_port):
    result = fieldnav("radio", "--port", str(tmp_path / "ttyNOPE"), "--connect", f"tcp/127.0.0.1:{free_port()}",
                      cwd=tmp_path, timeout=20)
    assert "ttyNOPE cannot be opened" in result.stderr.splitlines()[0]
    assert "Traceback" not in result.stderr


def test_version_and_help_that_names_the_subcommands(tmp_path):
    version = fieldnav("--version", cwd=tmp_path)
    assert version.returncode == 0 and version.stdout.startswith("fieldnav ")
    for service, sub in (("vision", "calibrate"), ("planner", "set"), ("radio", "encode")):
        result = fieldnav(service, "--help", cwd=tmp_path)
        assert result.returncode == 0 and f"fieldnav {service} {sub}" in result.stdout, result.stdout


def test_help_into_a_closed_pipe_is_quiet(tmp_path):
    """`fieldnav -h | head -0`: the reader is gone before the help is written."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    process = subprocess.run([sys.executable, "-m", "fieldnav", "-h"], stdout=write_end, stderr=subprocess.PIPE,
                             text=True, cwd=tmp_path, timeout=TIMEOUT_S)
    os.close(write_end)
    assert process.returncode == 0
    assert process.stderr == ""


def test_scenario_table_has_a_header_aligned_rows_and_the_thesis_count(tmp_path):
    result = fieldnav("scenario", "run", "exp01", "--truth", cwd=tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    header, row, count = result.stdout.splitlines()
    assert header.split()[:3] == ["scenario", "variant", "outcome"] and "speed-up" in header
    # Right-aligned numbers end under their heading.
    for heading, value in zip(("time s", "path mm", "clearance mm", "speed-up"), row.split()[3:7]):
        assert row.index(f" {value}") + 1 + len(value) == header.index(heading) + len(heading), (heading, value)
    assert count.startswith("1 of 1 match the thesis")


def test_demo_names_a_services_own_error_from_its_log(tmp_path):
    from fieldnav.apps.demo import last_error_line

    log = tmp_path / "planner.log"
    log.write_text("06:00:00.000 planner INFO starting\n"
                   "06:00:00.100 planner ERROR unknown navigator 'nope' (built-in: layered)\n")
    assert last_error_line(log) == "unknown navigator 'nope' (built-in: layered)"
    assert last_error_line(tmp_path / "missing.log") is None


def test_demo_names_a_collision_among_its_failures():
    from fieldnav.apps.demo import collision_failures

    per_robot = [{"id": 1, "reached": True, "collisions": 2, "min_clearance_mm": -4.0},
                 {"id": 2, "reached": True, "collisions": 0, "min_clearance_mm": 120.0}]
    assert collision_failures(per_robot) == ["robot 1 collided 2 time(s) (min clearance -4.0 mm)"]
