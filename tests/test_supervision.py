"""`fieldnav up` supervises: restarts by policy, gives up after max_restarts, refuses a taken
port, starts no router with --connect; the router stops promptly; a demo stopped by Ctrl-C
still writes its whole run folder. Real processes on loopback, free ports."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import cv2

REPO = Path(__file__).resolve().parents[1]


def _topology(tmp_path: Path, port: int, processes: str) -> Path:
    path = tmp_path / "t.toml"
    path.write_text(f'name = "t"\nrouter = "tcp/127.0.0.1:{port}"\n'
                    f'[[processes]]\nservice = "router"\n{processes}')
    return path


def _up(topo: Path, *args: str, cwd: Path | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fieldnav", "up", str(topo), "--quiet", *args],
                            stderr=subprocess.PIPE, text=True, cwd=cwd)


def _read_until(proc: subprocess.Popen, needles: list[str], timeout_s: float) -> list[str]:
    """stderr lines until each needle was seen (in order) or the time is up."""
    lines, wanted = [], list(needles)
    deadline = time.monotonic() + timeout_s
    os.set_blocking(proc.stderr.fileno(), False)
    while wanted and time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            time.sleep(0.05)
            continue
        lines.append(line)
        if wanted[0] in line:
            wanted.pop(0)
    return lines


def _finish(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    os.set_blocking(proc.stderr.fileno(), True)
    return proc.stderr.read()


def _children(pid: int) -> dict[int, str]:
    out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return {int(line.split(None, 1)[0]): line.split(None, 1)[1] for line in out.strip().splitlines()}


def _planner_pid(up_pid: int, not_this: int | None = None, timeout_s: float = 20) -> int | None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        pids = [p for p, args in _children(up_pid).items() if "fieldnav planner" in args and p != not_this]
        if pids:
            return pids[0]
        time.sleep(0.05)
    return None


def test_a_killed_child_is_restarted_and_up_says_so(tmp_path, free_port):
    up = _up(_topology(tmp_path, free_port(), '[[processes]]\nservice = "planner"\n'), "--out", str(tmp_path / "run"))
    try:
        first = _planner_pid(up.pid)
        assert first, "no planner started"
        _read_until(up, ["processes running"], 20)
        os.kill(first, signal.SIGKILL)
        lines = _read_until(up, ["planner exited unexpectedly with code -9; restart 1 of 5 in 0.5 s"], 10)
        assert any("restart 1 of 5 in 0.5 s" in line for line in lines), lines
        assert _planner_pid(up.pid, not_this=first, timeout_s=10), "the planner was not started again"
    finally:
        _finish(up)
    log = (tmp_path / "run" / "logs" / "planner.log").read_text()
    assert "--- [up] restart 1 ---" in log      # one log across restarts, appended to


def test_a_child_that_keeps_failing_is_left_down_after_max_restarts(tmp_path, free_port):
    up = _up(_topology(tmp_path, free_port(), '[[processes]]\nservice = "planner"\nnavigator = "no_such_navigator"\n'
                                              'max_restarts = 2\n'), "--out", str(tmp_path / "run"))
    try:
        lines = _read_until(up, ["restart 1 of 2 in 0.5 s", "restart 2 of 2 in 1 s", "not restarting it again"], 60)
        assert up.poll() is None, "up itself ended"     # the router still runs; up keeps watching
        time.sleep(2.5)                                   # would be the third restart's back-off
        assert _planner_pid(up.pid, timeout_s=0.1) is None
    finally:
        rest = _finish(up)
    text = "".join(lines) + rest
    assert "[up] planner exited unexpectedly with code 2; not restarting it again: 2 restarts in a row " \
           "(max_restarts = 2)" in text, text
    assert "restart 3 of" not in text
    assert up.returncode == 1


def test_keep_cores_awake_runs_an_idle_priority_poller_on_every_core_until_up_stops(tmp_path, free_port):
    topo = tmp_path / "awake.toml"
    topo.write_text(f'name = "awake"\nrouter = "tcp/127.0.0.1:{free_port()}"\nkeep_cores_awake = true\n'
                    f'[[processes]]\nservice = "router"\n')
    up = _up(topo, "--out", str(tmp_path / "run"))
    cores = sorted(os.sched_getaffinity(0))
    try:
        lines = _read_until(up, [f"keeping {len(cores)} cores awake", "processes running"], 20)
        assert any(f"keeping {len(cores)} cores awake" in line for line in lines), lines
        pollers = [pid for pid, args in _children(up.pid).items() if "while True: pass" in args]
        assert len(pollers) == len(cores)
        assert all(os.sched_getscheduler(pid) == os.SCHED_IDLE for pid in pollers)
        assert sorted(cpu for pid in pollers for cpu in os.sched_getaffinity(pid)) == cores   # one per core
    finally:
        _finish(up)
    assert up.returncode == 0
    for pid in pollers:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text(), \
            f"poller {pid} outlived up"


def test_up_refuses_a_router_port_that_is_taken(tmp_path, free_port):
    port = free_port()
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", port))
        holder.listen()
        proc = subprocess.run([sys.executable, "-m", "fieldnav", "up", str(_topology(tmp_path, port, "")),
                               "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        f"fieldnav up: 127.0.0.1:{port} is already in use (another router or `fieldnav up`?); "
        "stop it, or give this one another port with --listen"]


def test_up_with_connect_starts_no_router_and_writes_a_run_folder_per_run(tmp_path, free_port):
    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "fieldnav", "router", "--listen", f"tcp/127.0.0.1:{port}"],
                              stderr=subprocess.DEVNULL)
    up = None
    try:
        topo = _topology(tmp_path, free_port(), '[[processes]]\nservice = "planner"\n')
        up = _up(topo, "--connect", f"tcp/127.0.0.1:{port}", cwd=tmp_path)
        assert _planner_pid(up.pid), "no planner started"
        lines = _read_until(up, ["processes running"], 20)
        assert any("1 processes running" in line for line in lines), lines
        assert not [a for a in _children(up.pid).values() if "fieldnav router" in a]
        assert router.poll() is None        # the port was not fought over
    finally:
        if up is not None:
            _finish(up)
        router.terminate()
        router.wait(timeout=10)
    runs = list((tmp_path / "runs").glob("up-t-*/logs/planner.log"))
    assert len(runs) == 1, list((tmp_path / "runs").iterdir())


def test_ten_routers_stopped_at_once_all_end_promptly(free_port):
    ports = [free_port() for _ in range(10)]
    routers = [subprocess.Popen([sys.executable, "-m", "fieldnav", "router", "--listen", f"tcp/127.0.0.1:{p}"],
                                stderr=subprocess.DEVNULL) for p in ports]
    try:
        from fieldnav.apps.launcher import wait_for_port
        assert all(wait_for_port("127.0.0.1", p, 30) for p in ports)
        stopped_at = time.monotonic()
        for r in routers:
            r.send_signal(signal.SIGTERM)
        times = []
        for r in routers:
            r.wait(timeout=15)
            times.append(time.monotonic() - stopped_at)
    finally:
        for r in routers:
            if r.poll() is None:
                r.kill()
    print(f"\n10 routers stopped in {max(times):.2f} s (slowest)")
    assert max(times) < 2.5, times     # issue #10: all within ~2 s (2 of 10 had taken > 8 s)
    assert all(r.returncode == 0 for r in routers)


def test_ctrl_c_during_the_demo_still_completes_the_run_folder(tmp_path):
    run = tmp_path / "run"
    demo = subprocess.Popen([sys.executable, "-m", "fieldnav", "demo", "--out", str(run)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            line = demo.stderr.readline()
            if not line and demo.poll() is not None:
                break
            if "frames" in line and int(line.rsplit("frames", 1)[1]) >= 20:
                break
        assert demo.poll() is None, "the demo ended before it could be interrupted"
        demo.send_signal(signal.SIGINT)
        out, err = demo.communicate(timeout=60)
    finally:
        if demo.poll() is None:
            demo.kill()
    assert demo.returncode == 130, err[-2000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert summary["frames"] >= 20
    for name in ("motion_history.png", "trace.csv", "forces_goal.png"):
        assert (run / name).stat().st_size > 0, name
    movies = [p for p in run.iterdir() if p.suffix in (".avi", ".mp4")]
    assert len(movies) == 1, list(run.iterdir())
    movie = movies[0]
    capture = cv2.VideoCapture(str(movie))
    declared = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    decoded = 0
    while capture.read()[0]:
        decoded += 1
    capture.release()
    assert decoded >= 20 and decoded == declared, (decoded, declared)   # a closed container, readable to the end
