"""``fieldnav bench loop``: the per-hop split of the loop's latency from message stamps."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from fieldnav.apps.bench_loop import HOPS, Stamps, separate_vision, summarise, topology_path
from fieldnav.core.messages import FieldPoses, RadioTx, WheelCommand
from fieldnav.core.topology import load_topology

MS = 1_000_000


def test_hops_add_up_to_capture_to_serial_and_only_complete_chains_count():
    stamps = Stamps()
    t0 = 1_000 * MS
    stamps.on_poses("field/poses", FieldPoses(seq=1, stamp_ns=t0, vision_in_ns=t0 + 2 * MS,
                                              published_ns=t0 + 3 * MS))
    stamps.on_cmd("robot/2/cmd", WheelCommand(seq=1, stamp_ns=t0, robot_id=2, vl_mm_s=0, vr_mm_s=0,
                                              poses_in_ns=t0 + 4 * MS, published_ns=t0 + 6 * MS))
    # Robot 1's command was not heard: the chain goes through robot 2's, the second in the frame.
    stamps.on_tx("radio/radio0/tx", RadioTx(seq=1, stamp_ns=t0, link="radio0", data=b"", sent_ns=t0 + 10 * MS,
                                            robot_ids=[1, 2], received_ns=[t0 + 5 * MS, t0 + 7 * MS]))
    stamps.on_tx("radio/radio0/tx", RadioTx(seq=2, stamp_ns=t0, link="radio0", data=b"", sent_ns=t0 + 90 * MS))
    # A command whose poses were never heard: end to end only.
    stamps.on_tx("radio/radio0/tx", RadioTx(seq=3, stamp_ns=t0 + 100 * MS, link="radio0", data=b"",
                                            sent_ns=t0 + 108 * MS, robot_ids=[2], received_ns=[t0 + 105 * MS]))
    hops = stamps.hops_ms()
    assert {h: list(v) for h, v in hops.items() if h != "capture_to_serial"} == {
        "capture_to_vision": [2.0], "vision": [1.0], "poses_to_planner": [1.0], "planner": [2.0],
        "cmd_to_radio": [1.0], "radio": [3.0]}
    assert sorted(hops["capture_to_serial"]) == [8.0, 10.0]      # the repeat at 90 ms is not a first send
    assert sum(v[0] for h, v in hops.items() if h != "capture_to_serial") == 10.0
    assert summarise(np.array([])) == {"samples": 0, "p50_ms": None, "p99_ms": None, "max_ms": None}


def test_commands_stamped_before_the_measurement_are_left_out():
    stamps = Stamps()
    stamps.since_ns = 50 * MS
    stamps.on_cmd("robot/1/cmd", WheelCommand(seq=1, stamp_ns=10 * MS, robot_id=1, vl_mm_s=0, vr_mm_s=0))
    stamps.on_tx("radio/radio0/tx", RadioTx(seq=1, stamp_ns=10 * MS, link="radio0", data=b"", sent_ns=60 * MS))
    assert not stamps.commands and not stamps.sent


def test_the_plain_configuration_runs_vision_as_a_process_of_its_own():
    fast = load_topology(topology_path(3))
    plain = separate_vision(fast)
    assert "vision" not in [p.service for p in fast.processes]
    field_emu = next(p for p in plain.processes if p.service == "field-emu")
    vision = next(p for p in plain.processes if p.service == "vision")
    assert field_emu.options["inline_vision"] is False
    assert vision.options == {"cam": "cam0", "config": field_emu.options["config"]}
    assert [p.service for p in plain.processes_for(None)] == [
        "router", "robot-emu", "field-emu", "vision", "planner", "radio"]


def test_bench_loop_prints_every_hop_for_each_configuration(tmp_path):
    result = subprocess.run([sys.executable, "-m", "fieldnav", "bench", "loop", "--seconds", "2", "--json"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["configuration"] for r in rows] == ["plain", "fast"]
    for row in rows:
        assert set(row["hops"]) == set(HOPS) and row["processes"] >= 4
        assert row["hops"]["capture_to_serial"]["samples"] > 0
