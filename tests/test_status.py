"""`fieldnav status` against a running `fieldnav up deploy/demo.toml`: every process alive,
with the rates of the keys it publishes; non-zero when nothing answers."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMO_LABELS = {"router", "robot-emu:radio0", "field-emu:cam0", "vision:cam0", "planner", "radio:radio0"}


def _status(endpoint: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fieldnav", "status", "--connect", endpoint, *args],
                          capture_output=True, text=True, timeout=30)


def test_status_lists_the_demo_processes_alive_with_their_rates(tmp_path, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    topo = tmp_path / "demo.toml"
    text = (REPO / "deploy" / "demo.toml").read_text().replace("tcp/127.0.0.1:7447", endpoint)
    topo.write_text(text.replace('scene = "../scenes/demo.toml"', f'scene = "{REPO / "scenes" / "demo.toml"}"'))
    up = subprocess.Popen([sys.executable, "-m", "fieldnav", "up", str(topo), "--out", str(tmp_path / "run"),
                           "--quiet"], stderr=subprocess.DEVNULL)
    try:
        rows = {}
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:   # until every process is up and publishing
            proc = _status(endpoint, "--json")
            rows = {r["label"]: r for r in json.loads(proc.stdout)} if proc.returncode == 0 else {}
            if DEMO_LABELS <= {label for label, r in rows.items() if r["alive"]} and \
                    rows["vision:cam0"]["rates_hz"].get("field/poses", 0) > 0:
                break
            time.sleep(1.0)
        table = _status(endpoint)
    finally:
        up.send_signal(signal.SIGTERM)
        up.wait(timeout=30)
    print("\n" + table.stdout)
    assert table.returncode == 0 and "vision:cam0" in table.stdout
    for label in DEMO_LABELS:
        assert rows[label]["alive"] and rows[label]["running"] and rows[label]["restarts"] == 0, rows[label]
        assert rows[label]["host"] == "local"
    # camera_fps = 10 and truth_hz = 100 in deploy/demo.toml; loose: a loaded machine is slower.
    assert rows["field-emu:cam0"]["rates_hz"]["camera/cam0/frame"] > 5
    assert rows["robot-emu:radio0"]["rates_hz"]["robot/1/truth"] > 50
    assert rows["vision:cam0"]["rates_hz"]["field/poses"] > 5
    assert rows["planner"]["rates_hz"]["robot/1/cmd"] > 5
    assert set(rows["radio:radio0"]["rates_hz"]) == {"radio/radio0/tx", "radio/radio0/stats"}
    assert rows["router"]["rates_hz"] == {}
    assert rows["up:local"]["role"] == "launcher" and rows["up:local"]["rates_hz"]["up/local/status"] > 0


def test_status_exits_non_zero_when_nothing_answers(free_port):
    proc = _status(f"tcp/127.0.0.1:{free_port()}")
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        f"fieldnav status: nothing answers at {proc.args[-1]} (no router there?)"]
