"""The live system: separate processes over Zenoh on loopback (multicast off, free ports)."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from fieldnav.core.bus import Bus, BusOptions, Latest
from fieldnav.apps.launcher import Launcher
from fieldnav.core.messages import LinkStats, RobotTruth
from fieldnav.core.topology import load_topology
from helpers import wait_until as _wait

REPO = Path(__file__).resolve().parents[1]


def test_demo_reaches_the_goal_without_collision(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--out", str(run)],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["reached"] is True
    assert summary["collisions"] == 0
    assert summary["min_clearance_mm"] > 0
    assert summary["frame_rate_hz"] > 8.0
    for name in ("motion_history.png", "trace.csv", "forces_goal.png", "forces_obstacle.png"):
        assert (run / name).stat().st_size > 0, name
    latency = summary["latency_capture_to_serial_ms"]
    print(f"\ndemo: time {summary['time_s']} s, path {summary['path_mm']} mm, "
          f"clearance {summary['min_clearance_mm']} mm, {summary['frame_rate_hz']} fps, "
          f"capture->serial median {latency['median']} ms p99 {latency['p99']} ms")


def test_demo_with_vision_inline_in_the_field_emulator_reaches_the_goal(tmp_path):
    """deploy/demo.toml runs vision inside field-emu (inline_vision): no vision process, the
    poses come from the emulator's own vision session, and the loop still drives home."""
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--topology", str(REPO / "deploy" / "demo.toml"),
                           "--out", str(run)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["reached"] is True and summary["collisions"] == 0
    logs = sorted(p.name for p in (run / "logs").glob("*.log"))
    assert "field-emu-cam0.log" in logs and not [name for name in logs if name.startswith("vision")]
    assert "vision inline for robots [1] onto field/poses" in (run / "logs" / "field-emu-cam0.log").read_text()


def test_a_process_with_a_realtime_priority_runs_under_sched_fifo(tmp_path, free_port):
    """The demo's loop processes ask for SCHED_FIFO (realtime_priority); the others do not.
    Where the launcher may not grant it (no CAP_SYS_NICE) it says so and goes on."""
    topology = _demo_topology(free_port())
    asked = {p.label: p.realtime_priority for p in topology.processes}
    assert asked == {"router": 10, "robot-emu:radio0": 0, "field-emu:cam0": 10, "planner": 10, "radio:radio0": 10,
                     "console": 0}
    topology = dataclasses.replace(topology, processes=tuple(p for p in topology.processes
                                                             if p.service in ("router", "planner")))
    with Launcher(topology, tmp_path, echo=False) as launcher:
        policies = {c.process.label: os.sched_getscheduler(c.popen.pid) for c in launcher.children}
        priorities = {c.process.label: os.sched_getparam(c.popen.pid).sched_priority for c in launcher.children}
    permitted = os.geteuid() == 0
    if permitted:
        assert policies == {"router": os.SCHED_FIFO, "planner": os.SCHED_FIFO} and set(priorities.values()) == {10}
    else:
        assert set(policies.values()) == {os.SCHED_OTHER}


def _demo_topology(port: int):
    topology = load_topology(REPO / "deploy" / "demo.toml")
    return dataclasses.replace(topology, router=f"tcp/127.0.0.1:{port}")




def _kill_while_driving(tmp_path, port: int, service: str) -> tuple[float, float, RobotTruth | None]:
    """Drive the demo, SIGKILL one service; (s to failsafe, s to standstill, last truth)."""
    topology = _demo_topology(port)
    truths: Latest[RobotTruth] = Latest()
    latest = lambda: truths.snapshot().get("robot/1/truth")
    with Launcher(topology, tmp_path, echo=False) as launcher, \
            Bus("test", BusOptions(connect=[topology.router], mode="client")) as bus:
        bus.subscribe(bus.keys.truth(1), truths.put)
        assert _wait(lambda: (t := latest()) and (t.vl_mm_s + t.vr_mm_s) / 2 > 40, 30.0), \
            "the robot never started driving"
        victim = next(c for c in launcher.children if c.process.service == service)
        killed = time.monotonic()
        os.killpg(victim.popen.pid, signal.SIGKILL)
        failsafe = _wait(lambda: (t := latest()) and t.failsafe, 5.0)
        failsafe_s = time.monotonic() - killed
        halted = _wait(lambda: (t := latest()) and abs(t.vl_mm_s) < 1 and abs(t.vr_mm_s) < 1 and t, 5.0)
        halted_s = time.monotonic() - killed
    assert failsafe and halted, f"the robot kept driving after its {service} died"
    assert halted.ref_vl_mm_s == 0 and halted.ref_vr_mm_s == 0
    return failsafe_s, halted_s, halted


# The failsafe trips 250 ms after the last command (FW_CMD_TIMEOUT_MS) and the wheels stop
# ~100 ms later: ~0.3-0.45 s after the kill here. A loaded machine adds delay on the way; the
# bound still tells a working failsafe from one four times too slow (1000 ms), which stops the
# wheels ~1.05 s after the kill (seen) and no sooner than ~0.98 s (the last command may be
# up to one 100 ms period old when its sender dies).
STOPPED_WITHIN_S = 0.9


def test_killing_the_planner_stops_the_robot_by_the_firmware_failsafe(tmp_path, free_port):
    failsafe_s, halted_s, _ = _kill_while_driving(tmp_path, free_port(), "planner")
    times = f"planner killed: failsafe after {failsafe_s * 1e3:.0f} ms, wheels still after {halted_s * 1e3:.0f} ms"
    print(f"\n{times}")
    assert failsafe_s < STOPPED_WITHIN_S and halted_s < STOPPED_WITHIN_S, times


def test_killing_the_radio_stops_the_robot_by_the_firmware_failsafe(tmp_path, free_port):
    failsafe_s, halted_s, _ = _kill_while_driving(tmp_path, free_port(), "radio")
    times = f"radio killed: failsafe after {failsafe_s * 1e3:.0f} ms, wheels still after {halted_s * 1e3:.0f} ms"
    print(f"\n{times}")
    assert failsafe_s < STOPPED_WITHIN_S and halted_s < STOPPED_WITHIN_S, times


def test_up_stops_every_child_on_sigterm(tmp_path, free_port):
    topo = tmp_path / "t.toml"
    text = (REPO / "deploy" / "demo.toml").read_text().replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{free_port()}")
    topo.write_text(text.replace('scene = "../scenes/demo.toml"', f'scene = "{REPO / "scenes" / "demo.toml"}"'))
    up = subprocess.Popen([sys.executable, "-m", "fieldnav", "up", str(topo), "--run-dir", str(tmp_path / "run"),
                           "--quiet"], stderr=subprocess.PIPE, text=True)
    try:
        children = _wait(lambda: [p for p in _children_of(up.pid)] if len(_children_of(up.pid)) >= 6 else None, 20)
        assert children, "fieldnav up did not start its six processes"
        time.sleep(1.0)
        up.send_signal(signal.SIGTERM)
        assert up.wait(timeout=15) == 0
    finally:
        if up.poll() is None:
            up.kill()
    leftovers = [pid for pid in children if Path(f"/proc/{pid}").exists() and _state(pid) != "Z"]
    assert leftovers == []
    assert "all processes stopped" in up.stderr.read()


def _children_of(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2]
    except OSError:
        return "gone"


def test_radio_reopens_a_port_that_vanished_and_came_back(tmp_path, free_port):
    """The radio writes to a pty path that disappears and reappears; frames flow again."""
    import pty
    import tty

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    link = tmp_path / "radio0.pty"

    def make_pty():
        master, slave = pty.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        link.unlink(missing_ok=True)
        link.symlink_to(os.ttyname(slave))
        return master, slave

    def read_all(fd):
        data = b""
        while True:
            try:
                chunk = os.read(fd, 4096)
            except (BlockingIOError, OSError):
                return data
            if not chunk:
                return data
            data += chunk

    router = subprocess.Popen([sys.executable, "-m", "fieldnav", "router", "--listen", endpoint],
                              stderr=subprocess.DEVNULL)
    from fieldnav.apps.launcher import endpoint_host_port, wait_for_port
    # The router first: a Zenoh client that finds no router at start-up exits (a loaded
    # CI machine once started the radio's session before the router listened).
    assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=10)
    radio = subprocess.Popen([sys.executable, "-m", "fieldnav", "radio", "--connect", endpoint, "--port", str(link),
                              "--robots", "1", "--stats-hz", "5"], stderr=subprocess.PIPE, text=True)
    master, slave = make_pty()
    try:
        stats: Latest[LinkStats] = Latest()
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            bus.subscribe(bus.keys.radio_stats("radio0"), stats.put)
            from fieldnav.core.messages import WheelCommand
            pub = bus.publisher(bus.keys.cmd(1))

            def drive_for(seconds):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    pub.put(WheelCommand(seq=pub.next_seq(), stamp_ns=time.time_ns(), robot_id=1,
                                         vl_mm_s=50, vr_mm_s=50))
                    time.sleep(0.05)

            # The radio is up, subscribed and has the port open before the first command
            # (its start-up, imports and Zenoh session, can take seconds on a busy machine).
            assert _wait(lambda: (s := stats.snapshot().get("radio/radio0/stats")) and s.port_open, 20.0), \
                f"the radio never reported its port open (exit code {radio.poll()})"
            drive_for(2.0)
            assert b"\x55\x55\x55\x55\xff\xff\x01" in read_all(master)
            os.close(master)
            os.close(slave)
            link.unlink()
            drive_for(1.5)                    # the port is gone: commands are dropped, not queued
            master, slave = make_pty()
            drive_for(2.0)
            assert b"\x55\x55\x55\x55\xff\xff\x01" in read_all(master)
            s = _wait(lambda: stats.snapshot().get("radio/radio0/stats"), 3.0)
            assert s.port_open and s.commands_dropped > 0
    finally:
        for p in (radio, router):
            p.send_signal(signal.SIGTERM)
        radio_log = radio.communicate(timeout=10)[1]
        print(radio_log)   # shown with a failure
        router.wait(timeout=10)
        os.close(master)
        os.close(slave)
    assert "reopening" in radio_log or "not available" in radio_log
    assert radio_log.count("open at 9600 baud") >= 2


def test_two_host_topology_runs_as_two_launchers(tmp_path, free_port):
    """deploy/two-hosts.toml split over two `fieldnav up --host` launchers (both on loopback here):
    the robot emulator gets its bytes over Zenoh from radio/radio0/tx, and the robot drives."""
    port = free_port()
    text = (REPO / "deploy" / "two-hosts.toml").read_text()
    text = text.replace("tls/10.0.0.5:7447", f"tls/127.0.0.1:{port}").replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{port}")
    text = text.replace('scene = "../scenes/demo.toml"', f'scene = "{REPO / "scenes" / "demo.toml"}"')
    text = text.replace("[security]\n", f'[security]\nkeys = "{tmp_path / "keys"}"\n')
    topo = tmp_path / "two-hosts.toml"
    topo.write_text(text)
    launchers = []
    truths: Latest[RobotTruth] = Latest()
    try:
        for host in ("field-pc", "vision-pc"):
            launchers.append(subprocess.Popen(
                [sys.executable, "-m", "fieldnav", "up", str(topo), "--host", host,
                 "--run-dir", str(tmp_path / host), "--quiet"], stderr=subprocess.DEVNULL))
            if host == "field-pc":
                from fieldnav.apps.launcher import endpoint_host_port, wait_for_port
                assert wait_for_port(*endpoint_host_port(f"tls/127.0.0.1:{port}"), timeout_s=15)
        with Bus("test", BusOptions(connect=[f"tls/127.0.0.1:{port}"], mode="client",
                                    role="observer", keys_dir=str(tmp_path / "keys"))) as bus:
            bus.subscribe(bus.keys.truth(1), truths.put)
            moving = lambda: (t := truths.snapshot().get("robot/1/truth")) and (t.vl_mm_s + t.vr_mm_s) / 2 > 40
            assert _wait(moving, 40.0), "the robot never drove: bytes did not cross from the radio to the emulator"
    finally:
        for launcher in reversed(launchers):
            launcher.send_signal(signal.SIGTERM)
        for launcher in launchers:
            launcher.wait(timeout=20)


def test_loop_reaches_the_goal_over_a_noisy_radio(tmp_path):
    """Bit flips, dropped bytes and truncated frames on the emulated link: the firmware
    rejects the damaged frames (counted by reason) and the robot still gets there."""
    text = (REPO / "deploy" / "demo.toml").read_text()
    text = text.replace('scene = "../scenes/demo.toml"', f'scene = "{REPO / "scenes" / "demo.toml"}"')
    text = text.replace('baud = 9600', 'baud = 9600\nbit_flip_rate = 0.002\ndrop_rate = 0.002\ntruncate_rate = 0.05')
    topo = tmp_path / "noisy.toml"
    topo.write_text(text)
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--topology", str(topo), "--out", str(run)],
                          capture_output=True, text=True, timeout=180)
    summary = json.loads((run / "summary.json").read_text())
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert summary["reached"] and summary["collisions"] == 0
    link = summary["firmware_link"]
    rejected = sum(link["rejected"].values())
    assert rejected > 0 and link["frames_ok"] > 0
    print(f"\nnoisy radio: {link['frames_ok']} frames accepted, rejected {link['rejected']}, "
          f"reached in {summary['time_s']} s")


def test_three_robots_on_one_radio_link_reach_their_own_targets(tmp_path):
    """deploy/three-robots.toml: one radio frame carries all three commands; each firmware
    takes its own entry; vision tells the robots apart by their id colours."""
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--topology",
                           str(REPO / "deploy" / "three-robots.toml"), "--out", str(run)],
                          capture_output=True, text=True, timeout=180)
    summary = json.loads((run / "summary.json").read_text())
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert [r["id"] for r in summary["robots"]] == [1, 2, 3]
    assert all(r["reached"] and r["collisions"] == 0 for r in summary["robots"]), summary["robots"]
    # Every firmware heard the same frames, each carrying the three entries (but the last:
    # the run stops the emulators one after the other, with a frame on the wire).
    heard = [r["firmware_link"]["frames_ok"] for r in summary["robots"]]
    assert min(heard) > 0 and max(heard) - min(heard) <= 1, heard


def test_up_reports_a_process_that_exits_unexpectedly(tmp_path, free_port):
    topo = tmp_path / "t.toml"
    text = (REPO / "deploy" / "demo.toml").read_text().replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{free_port()}")
    text = text.replace('scene = "../scenes/demo.toml"', f'scene = "{REPO / "scenes" / "demo.toml"}"')
    topo.write_text(text.replace('navigator = "hybrid"', 'navigator = "no_such_navigator"'))
    up = subprocess.Popen([sys.executable, "-m", "fieldnav", "up", str(topo), "--run-dir", str(tmp_path / "run")],
                          stderr=subprocess.PIPE, text=True)
    lines = []
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = up.stderr.readline()
            lines.append(line)
            if "exited unexpectedly" in line:
                break
        up.send_signal(signal.SIGTERM)
        rest = up.communicate(timeout=20)[1]
    finally:
        if up.poll() is None:
            up.kill()
    text = "".join(lines) + rest
    assert "[up] planner exited unexpectedly with code 2" in text
    assert "no_such_navigator" in text          # the planner's own one-line reason, prefixed with its name
    assert up.returncode == 1
