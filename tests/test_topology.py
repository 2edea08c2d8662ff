"""Topology files: validation names the file and field; the plan lists processes and keys."""
from __future__ import annotations

from pathlib import Path

import pytest

from fieldnav.core.processes import command_line as command_for
from fieldnav.core.topology import TopologyError, load_topology

REPO = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "scene.toml").write_text((REPO / "scenes" / "demo.toml").read_text())
    path = tmp_path / "topo.toml"
    path.write_text(text)
    return path


BASE = """
name = "t"
scene = "scene.toml"
[[links]]
name = "radio0"
[[robots]]
id = 1
link = "radio0"
"""


def test_demo_topology_loads_and_lists_topics():
    topology = load_topology(REPO / "deploy" / "demo.toml")
    services = [p.service for p in topology.processes_for(None)]
    assert services == ["router", "robot-emu", "field-emu", "planner", "radio", "console"]
    keys = [k for k, _, _ in topology.topics()]
    assert {"camera/cam0/frame", "field/poses", "robot/1/cmd", "robot/1/truth", "radio/radio0/tx"} <= set(keys)
    # Vision runs inside the field emulator: it publishes the poses, from a session as the vision role.
    assert ("field/poses", "field-emu:cam0", "per frame") in topology.topics()


def test_inline_vision_gives_the_capture_process_vision_s_flags_and_role(tmp_path):
    topology = load_topology(write(tmp_path, BASE + '[[processes]]\nservice = "field-emu"\ninline_vision = true\n'
                                   '[[processes]]\nservice = "camera"\ncam = "cam1"\nsource = "0"\n'
                                   'inline_vision = true\nconfig = "v.toml"\n'))
    field_emu, camera = topology.processes
    argv = command_for(topology, field_emu, tmp_path)
    assert argv[argv.index("--inline-vision") + 1:] == ["--robots", "1", "--start", "1=-700,-40,0"]
    argv = command_for(topology, camera, tmp_path)
    assert "--inline-vision" in argv and argv[argv.index("--config") + 1] == str(tmp_path / "v.toml")
    from fieldnav.core.processes import KINDS
    assert KINDS["camera"].roles(camera) == ("camera", "vision")
    plain = load_topology(write(tmp_path, BASE + '[[processes]]\nservice = "field-emu"\n'))
    assert "--inline-vision" not in command_for(plain, plain.processes[0], tmp_path)
    assert KINDS["field-emu"].roles(plain.processes[0]) == ("field-emu",)


def test_a_camera_seen_by_vision_twice_is_refused(tmp_path):
    path = write(tmp_path, BASE + '[[processes]]\nservice = "field-emu"\ninline_vision = true\n'
                 '[[processes]]\nservice = "vision"\ncam = "cam0"\n')
    with pytest.raises(TopologyError, match=r"processes\[1\]: camera 'cam0' already has vision inline in processes\[0\]"):
        load_topology(path)
    with pytest.raises(TopologyError, match=r"processes\[0\]\.inline_vision"):
        load_topology(write(tmp_path, BASE + '[[processes]]\nservice = "field-emu"\ninline_vision = "yes"\n'))


def test_every_topology_in_deploy_loads():
    for path in sorted((REPO / "deploy").glob("*.toml")):
        assert load_topology(path).processes, path


def test_commands_carry_endpoints_and_namespace(tmp_path):
    path = write(tmp_path, 'namespace = "teamA"\nrouter = "tcp/127.0.0.1:9999"\n' + BASE
                 + '[[processes]]\nservice = "radio"\nlink = "radio0"\n')
    topology = load_topology(path)
    argv = command_for(topology, topology.processes[0], tmp_path)
    assert "--ns" in argv
    assert argv[3:] [:6] == ["radio", "--ns", "teamA", "--connect", "tcp/127.0.0.1:9999", "--link"]
    assert str(tmp_path / "radio0.pty") in argv


@pytest.mark.parametrize("extra, message", [
    ('[[processes]]\nservice = "teleporter"\n', "processes[0].service: must be one of"),
    ('[[processes]]\nservice = "radio"\nlink = "nope"\n', "processes[0].link: no link named 'nope'"),
    ('[[processes]]\nservice = "vision"\nfps = 3\n', "processes[0].fps: unknown field"),
    ('[[processes]]\nservice = "planner"\nrobots = [9]\n', "processes[0].robots: robot 9 is not in"),
    ('[rates]\ncamera_fps = -1\n', "rates.camera_fps: must be > 0"),
    ('[[processes]]\nservice = "planner"\nrealtime_priority = 100\n', "processes[0].realtime_priority"),
    ('[[robots]]\nid = 1\nlink = "radio0"\n', "robots[1].id: robot id 1 is used twice"),
    ('[[robots]]\nid = 4\nlink = "radio0"\n[[processes]]\nservice = "robot-emu"\nlink = "radio0"\n',
     "robots[1].id: robot 4 is emulated but scene.toml has no start pose for it (robots there: 1)"),
])
def test_bad_topologies_name_the_field(tmp_path, extra, message):
    path = write(tmp_path, BASE + extra)
    with pytest.raises(TopologyError) as info:
        load_topology(path)
    assert str(path) in str(info.value)
    assert message in str(info.value)


def test_keep_cores_awake_is_a_yes_or_no_and_defaults_to_no_and_up_print_says_so(tmp_path, capsys):
    from fieldnav.apps.launcher import print_plan
    assert load_topology(write(tmp_path, BASE)).keep_cores_awake is False
    awake = load_topology(write(tmp_path, "keep_cores_awake = true\n" + BASE))
    assert awake.keep_cores_awake is True
    print_plan(awake, None, tmp_path)
    assert "keep_cores_awake: an idle-priority poller on each of this machine's cores" in capsys.readouterr().out
    with pytest.raises(TopologyError, match=r"keep_cores_awake: expected true or false, got 'yes'"):
        load_topology(write(tmp_path, 'keep_cores_awake = "yes"\n' + BASE))


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(TopologyError, match="file not found"):
        load_topology(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(TopologyError, match="not valid TOML"):
        load_topology(bad)


def test_up_overrides_router_listen_and_namespace(tmp_path):
    from fieldnav.apps.launcher import with_overrides
    topology = with_overrides(load_topology(REPO / "deploy" / "demo.toml"),
                              "tcp/10.0.0.5:7448", "tcp/0.0.0.0:7448", "teamB")
    router, planner = (next(p for p in topology.processes if p.service == s) for s in ("router", "planner"))
    assert command_for(topology, router, tmp_path)[-2:] == ["--listen", "tcp/0.0.0.0:7448"]
    argv = command_for(topology, planner, tmp_path)
    assert argv[argv.index("--connect") + 1] == "tcp/10.0.0.5:7448"
    assert argv[argv.index("--ns") + 1] == "teamB"
    with pytest.raises(TopologyError, match="not of the form tcp/HOST:PORT"):
        with_overrides(topology, "10.0.0.5", None, None)


def test_restart_policy_fields_default_and_are_checked(tmp_path):
    topology = load_topology(write(tmp_path, BASE + '[[processes]]\nservice = "planner"\n'
                                   '[[processes]]\nservice = "radio"\nlink = "radio0"\nrestart = "always"\n'
                                   'max_restarts = 2\n'))
    planner, radio = topology.processes
    assert (planner.restart, planner.max_restarts) == ("on-failure", 5)
    assert (radio.restart, radio.max_restarts) == ("always", 2)
    assert "restart" not in radio.options and "--restart" not in command_for(topology, radio, tmp_path)
    with pytest.raises(TopologyError, match=r"processes\[0\]\.restart"):
        load_topology(write(tmp_path, BASE + '[[processes]]\nservice = "planner"\nrestart = "sometimes"\n'))
    with pytest.raises(TopologyError, match=r"processes\[0\]\.max_restarts"):
        load_topology(write(tmp_path, BASE + '[[processes]]\nservice = "planner"\nmax_restarts = -1\n'))


def test_restart_back_off_doubles_to_its_cap():
    from fieldnav.apps.launcher import backoff_s, should_restart
    assert [backoff_s(n) for n in range(1, 8)] == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0, 8.0]
    assert should_restart("always", 0) and should_restart("on-failure", -9)
    assert not should_restart("on-failure", 0) and not should_restart("never", 1)


def test_up_connect_alone_starts_no_router(tmp_path, capsys):
    from fieldnav.apps.launcher import main, with_overrides
    topology = with_overrides(load_topology(REPO / "deploy" / "demo.toml"), "tcp/10.0.0.5:7448", None, None)
    assert "router" not in [p.service for p in topology.processes]
    assert main([str(REPO / "deploy" / "demo.toml"), "--connect", "tcp/10.0.0.5:7448", "--print"]) == 0
    plan = capsys.readouterr().out.split("\ntopics:")[0]
    assert "--listen" not in plan and " router " not in plan
    # --listen too: this host runs the router, listening there.
    topology = with_overrides(load_topology(REPO / "deploy" / "demo.toml"), "tcp/10.0.0.5:7448",
                              "tcp/0.0.0.0:7448", None)
    assert "router" in [p.service for p in topology.processes]


@pytest.mark.parametrize("what, args, message", [
    ("binary", [], "not a text file"),
    ("folder", [], "is a folder"),
    ("demo", ["--ns", "a/*"], "--ns: namespace 'a/*' may not contain wildcards"),
    ("demo", ["--ns", "a//b"], "--ns: namespace 'a//b' has an empty segment"),
])
def test_up_names_a_bad_file_or_namespace_in_one_line(tmp_path, capsys, what, args, message):
    from fieldnav.apps.launcher import main
    path = {"binary": tmp_path / "x.toml", "folder": tmp_path, "demo": REPO / "deploy" / "demo.toml"}[what]
    if what == "binary":
        path.write_bytes(bytes(range(256)))
    assert main([str(path), *args, "--print"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err


def test_up_and_demo_take_the_same_run_folder_option(monkeypatch):
    import argparse
    from fieldnav.apps import demo, launcher
    parsed = []
    original = argparse.ArgumentParser.parse_args

    def parse_and_stop(self, argv=None, namespace=None):   # the options only; run nothing
        parsed.append(original(self, argv, namespace))
        raise SystemExit(0)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_and_stop)
    for module, extra in ((demo, []), (launcher, ["deploy/demo.toml"])):
        for flag in ("--out", "--run-dir"):    # both spell it --out, with --run-dir as its alias
            with pytest.raises(SystemExit):
                module.main([*extra, flag, "/tmp/x"])
    assert [a.out for a in parsed] == ["/tmp/x"] * 4
