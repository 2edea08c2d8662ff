"""deploy/two-hosts.toml, secured, between two Linux network namespaces joined by a veth
pair: field-pc (router, robot-emu, field-emu, radio) at one real address, vision-pc
(vision, planner) at another. The robot drives only if frames, poses and commands cross
the veth over TLS with every process authenticated; a stranger on vision-pc's side is
refused. Needs root (ip netns); skipped with the kernel's reason where it refuses.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIELD_PC, VISION_PC = "10.77.0.1", "10.77.0.2"
PORT = 7447


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True)


@pytest.fixture
def two_hosts():
    """Two namespaces with a veth pair between them; their names, removed afterwards."""
    if os.geteuid() != 0:
        pytest.skip("ip netns needs root")
    tag = f"{os.getpid() % 100000}"
    a, b = f"fn{tag}a", f"fn{tag}b"
    made = []
    try:
        for ns in (a, b):
            result = _ip("netns", "add", ns)
            if result.returncode != 0:
                pytest.skip(f"the kernel refuses a network namespace: {result.stderr.strip()}")
            made.append(ns)
        steps = [("link", "add", f"{a}v", "type", "veth", "peer", "name", f"{b}v"),
                 ("link", "set", f"{a}v", "netns", a), ("link", "set", f"{b}v", "netns", b),
                 ("-n", a, "addr", "add", f"{FIELD_PC}/24", "dev", f"{a}v"),
                 ("-n", b, "addr", "add", f"{VISION_PC}/24", "dev", f"{b}v"),
                 ("-n", a, "link", "set", f"{a}v", "up"), ("-n", b, "link", "set", f"{b}v", "up"),
                 ("-n", a, "link", "set", "lo", "up"), ("-n", b, "link", "set", "lo", "up")]
        for step in steps:
            result = _ip(*step)
            if result.returncode != 0:
                pytest.skip(f"the kernel refuses `ip {' '.join(step)}`: {result.stderr.strip()}")
        yield a, b
    finally:
        for ns in made:
            _ip("netns", "del", ns)


WATCH = textwrap.dedent("""
    import json, sys, time, zenoh
    from fieldnav.core.bus import Bus, BusOptions, Latest
    endpoint, keys = sys.argv[1], sys.argv[2]
    host, port = endpoint.split("/")[1].rsplit(":", 1)
    def connects(config):
        try:
            zenoh.open(config).close()
            return True
        except zenoh.ZError:
            return False
    stranger = {}
    for proto in ("tcp", "tls"):
        c = zenoh.Config()
        c.insert_json5("mode", '"client"')
        c.insert_json5("connect/endpoints", json.dumps([f"{proto}/{host}:{port}"]))
        stranger[proto] = connects(c)
    truths = Latest()
    best = 0.0
    with Bus("watch", BusOptions(connect=[endpoint], mode="client", role="observer", keys_dir=keys)) as bus:
        bus.subscribe("robot/1/truth", truths.put)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            t = truths.snapshot().get("robot/1/truth")
            if t is not None:
                best = max(best, (t.vl_mm_s + t.vr_mm_s) / 2)
                if best > 40:
                    break
            time.sleep(0.1)
    print(json.dumps({"stranger_connected": stranger, "best_speed_mm_s": best}))
""")


def test_two_hosts_topology_runs_secured_across_two_namespaces(two_hosts, tmp_path):
    ns_field, ns_vision = two_hosts
    text = (REPO / "deploy" / "two-hosts.toml").read_text()
    text = text.replace("10.0.0.5", FIELD_PC).replace("10.0.0.6", VISION_PC)
    text = text.replace('scene = "../scenes/demo.toml"', f'scene = "{REPO / "scenes" / "demo.toml"}"')
    keys = tmp_path / "keys"
    text = text.replace("[security]\n", f'[security]\nkeys = "{keys}"\n')
    topology = tmp_path / "two-hosts.toml"
    topology.write_text(text)
    # Made once, on field-pc; both namespaces see this one folder (the copy to the other host).
    made = subprocess.run([sys.executable, "-m", "fieldnav", "keys", "init", str(keys), "--host", FIELD_PC],
                          capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    launchers = []
    try:
        for ns, host in ((ns_field, "field-pc"), (ns_vision, "vision-pc")):
            log = (tmp_path / f"{host}.log").open("wb")
            launchers.append(subprocess.Popen(
                ["ip", "netns", "exec", ns, sys.executable, "-m", "fieldnav", "up", str(topology), "--host", host,
                 "--run-dir", str(tmp_path / host), "--quiet"], stdout=log, stderr=subprocess.STDOUT))
            if host == "field-pc":   # the clients of vision-pc need the router up, seen from their side
                reach = subprocess.run(["ip", "netns", "exec", ns_vision, sys.executable, "-c",
                                        "import sys; from fieldnav.apps.launcher import wait_for_port; "
                                        f"sys.exit(0 if wait_for_port('{FIELD_PC}', {PORT}, 20) else 1)"])
                assert reach.returncode == 0, "field-pc's router is not reachable across the veth"
        watch = subprocess.run(["ip", "netns", "exec", ns_vision, sys.executable, "-c", WATCH,
                                f"tls/{FIELD_PC}:{PORT}", str(keys)], capture_output=True, text=True, timeout=120)
    finally:
        for launcher in reversed(launchers):
            launcher.send_signal(signal.SIGTERM)
        for launcher in launchers:
            try:
                launcher.wait(timeout=20)
            except subprocess.TimeoutExpired:
                launcher.kill()
                launcher.wait()
    assert watch.returncode == 0, watch.stderr[-2000:]
    result = __import__("json").loads(watch.stdout.strip().splitlines()[-1])
    logs = {h: (tmp_path / f"{h}.log").read_text(errors="replace")[-2000:] for h in ("field-pc", "vision-pc")}
    assert result["stranger_connected"] == {"tcp": False, "tls": False}
    assert result["best_speed_mm_s"] > 40, f"the robot never drove across the veth: {logs}"
    print(f"\ntwo namespaces {FIELD_PC} <-veth-> {VISION_PC}, TLS + passwords + ACL: robot drove at "
          f"{result['best_speed_mm_s']:.0f} mm/s; strangers refused over tcp and tls")
