"""Records (issue #14): MCAP recording of a live run, replay onto the bus, the Foxglove
bridge, run folders from a recording, and the process-replay tests of tests/replay/."""
from __future__ import annotations

import dataclasses
import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import jsonschema
import msgspec
import pytest
from mcap.reader import make_reader

from fieldnav.core.messages import ControllerTrace, FieldPoses, Goal, RobotPose, WheelCommand, encode
from fieldnav.core.topics import topic_of
from fieldnav.records import mcapfile, views
from fieldnav.services.planner.params import load_params
from replay import process_replay

REPO = Path(__file__).resolve().parents[1]
RECORD_S = 8.0
RATE_TOLERANCE = 0.05          # the bound: counts within 5 % of rate x time


def _fieldnav(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fieldnav", *args], **kwargs)


def _wait_port(endpoint: str) -> None:
    from fieldnav.apps.launcher import endpoint_host_port, wait_for_port
    assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=15), f"nothing listens on {endpoint}"


# -- process replay (unit: no processes) ------------------------------------------------

@pytest.mark.parametrize("name", process_replay.cases())
def test_replayed_commands_and_radio_bytes_match_the_references(name):
    moved = process_replay.compare(name)
    assert not moved, (f"replay {name} differs from tests/replay/{name}.ref.json "
                       f"(update with `python -m tests.replay.update` if deliberate):\n" + "\n".join(moved))


@pytest.mark.parametrize("name", process_replay.cases())
def test_replay_gives_the_commands_the_live_planner_sent(name):
    """The replay harness is faithful: for each recorded poses, the pure step gives the
    command the planner service published in the real run (same stamp)."""
    case = process_replay.Case.load(name)
    result = process_replay.run_case(case)
    recording = mcapfile.read(process_replay.HERE / f"{name}.mcap")
    t0 = next(m.stamp_ns for m in recording.messages if m.key == "field/poses")
    live = {(c.robot_id, c.stamp_ns): c for c in (m.decode() for m in recording.messages)
            if isinstance(c, WheelCommand)}
    matched = 0
    for command in result["commands"]:
        sent = live.get((command["robot"], t0 + command["t_ns"]))
        if sent is None:
            continue
        matched += 1
        assert abs(sent.vl_mm_s - command["vl_mm_s"]) < 1e-3 and abs(sent.vr_mm_s - command["vr_mm_s"]) < 1e-3, \
            (command, sent)
        assert sent.ctrl == command["ctrl"]
    assert matched >= 0.9 * len(result["commands"])


def test_a_changed_controller_shows_which_messages_moved():
    name = process_replay.cases()[0]
    params = load_params()
    moved = process_replay.compare(name, params.replace(turn_gain_per_s=params.turn_gain_per_s * 1.5))
    text = "\n".join(moved)
    assert moved and "commands:" in text and "frames:" in text
    assert "vl_mm_s" in text and "#" in text      # names the first differing messages and fields


def test_the_replay_recordings_are_small():
    total = sum(p.stat().st_size for p in process_replay.HERE.glob("*.mcap"))
    assert total < 400_000, f"tests/replay/*.mcap: {total} bytes"


# -- the file format (unit) ------------------------------------------------------------

def _poses(seq: int, stamp_ns: int) -> FieldPoses:
    return FieldPoses(seq=seq, stamp_ns=stamp_ns, robots=[RobotPose(id=1, x_mm=seq, y_mm=-seq, theta_rad=0.1)],
                      goal=Goal(x_mm=800, y_mm=0))


def test_schemas_are_valid_json_schema_and_describe_the_json_views():
    for message in (_poses(1, 5), ControllerTrace(seq=1, stamp_ns=5, robot_id=1),
                    WheelCommand(seq=2, stamp_ns=6, robot_id=1, vl_mm_s=1, vr_mm_s=2)):
        view = views.json_view("/x", message)
        schema = json.loads(view.schema_data)
        jsonschema.Draft202012Validator.check_schema(schema)
        jsonschema.validate(json.loads(view.data), schema)     # inf (nothing seen) travels as null
        assert schema["type"] == "object" and "stamp_ns" in schema["properties"]


def test_a_killed_recorder_leaves_a_file_readable_up_to_its_last_chunk(tmp_path):
    path = tmp_path / "rec.mcap"
    writer = mcapfile.RecordingWriter(path, chunk_bytes=4096)
    for seq in range(1, 2001):
        writer.write("field/poses", encode(_poses(seq, seq * 100_000_000)), seq * 100_000_000)
    # What a SIGKILL leaves: the bytes on disk now (the writer writes through, no buffer).
    snapshot = tmp_path / "killed.mcap"
    shutil.copyfile(path, snapshot)
    writer.close()
    whole = mcapfile.read(path)
    killed = mcapfile.read(snapshot)
    assert whole.complete and len(whole.messages) == 2000
    # Without its footer the file is not complete; what it holds is every message of its whole chunks
    # (all 2000 when the last write happened to close a chunk).
    assert not killed.complete and 1500 < len(killed.messages) <= 2000
    assert [m.decode().seq for m in killed.messages] == list(range(1, len(killed.messages) + 1))
    with open(snapshot, "ab") as f:
        f.write(b"\x05" + b"\xff" * 20)      # a torn record at the end changes nothing
    assert len(mcapfile.read(snapshot).messages) == len(killed.messages)


def test_a_file_that_is_not_a_recording_is_named(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("hello")
    with pytest.raises(mcapfile.RecordingError, match="bad.mcap"):
        mcapfile.read(bad)
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "replay", str(bad), "--connect", "tcp/127.0.0.1:1"],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "bad.mcap" in proc.stderr and "Traceback" not in proc.stderr


# -- live (integration) ----------------------------------------------------------------

@pytest.fixture(scope="module")
def live_recording(tmp_path_factory, free_port):
    """RECORD_S seconds of the demo topology recorded by `fieldnav record` (a process)."""
    from fieldnav.apps.launcher import Launcher
    from fieldnav.core.topology import load_topology
    folder = tmp_path_factory.mktemp("live")
    topology = dataclasses.replace(load_topology(REPO / "deploy" / "demo.toml"),
                                   router=f"tcp/127.0.0.1:{free_port()}")
    out = folder / "live.mcap"
    with Launcher(topology, folder / "run", echo=False):
        record = _fieldnav("record", "--connect", topology.router, "--out", str(out), "--duration", str(RECORD_S),
                           "--meta", f"scene={topology.scene}", stderr=subprocess.PIPE, text=True)
        log = record.communicate(timeout=90)[1]
    assert record.returncode == 0, log
    return out, topology


def test_a_live_recording_has_every_channel_at_its_rate(live_recording):
    path, topology = live_recording
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes, "not an indexed, chunked MCAP"
        times: dict[str, list[int]] = {}
        for _schema, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time)
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        encodings = {c.topic: c.message_encoding for c in summary.channels.values()}
    streams = ["camera/cam0/frame", "field/poses", "robot/1/cmd", "robot/1/trace", "robot/1/truth",
               "radio/radio0/tx", "radio/radio0/stats"]
    for key in streams:
        assert encodings.get(key) == "msgpack", f"no exact channel for {key}"
    assert encodings["/field/poses"] == "json" and encodings["/robot/1/trace"] == "json"
    assert schemas["/camera/cam0/frame/image"].name == "foxglove.CompressedImage"
    assert schemas["/field/poses/scene"].name == "foxglove.SceneUpdate"
    for topic, schema in schemas.items():
        if schema.encoding == "jsonschema":
            jsonschema.Draft202012Validator.check_schema(json.loads(schema.data))
    rates = {"camera/cam0/frame": topology.rates.camera_fps, "field/poses": topology.rates.camera_fps,
             "robot/1/cmd": topology.rates.camera_fps, "robot/1/truth": topology.rates.truth_hz}
    for key, hz in rates.items():
        t = times[key]
        expected = hz * (t[-1] - t[0]) / 1e9 + 1
        assert abs(len(t) - expected) <= RATE_TOLERANCE * expected, f"{key}: {len(t)} messages, expected {expected:.0f}"
    print(f"\nrecording: {path.stat().st_size / 1e6:.2f} MB for {RECORD_S:g} s "
          f"({path.stat().st_size / 1e6 / RECORD_S * 60:.1f} MB/min)")


def test_replay_into_a_bare_router_gives_the_recorded_bytes(live_recording, free_port):
    import zenoh
    from fieldnav.core.bus import Bus, BusOptions
    path, _ = live_recording
    recording = mcapfile.read(path, ["poses", "cmd", "trace", "truth", "radio_tx"])
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _fieldnav("router", "--listen", endpoint, stderr=subprocess.DEVNULL)
    heard: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            heard.append((str(sample.key_expr), sample.payload.to_bytes()))

    try:
        _wait_port(endpoint)
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            bus.session.declare_subscriber("**", on_sample)
            replay = subprocess.run([sys.executable, "-m", "fieldnav", "replay", str(path), "--connect", endpoint,
                                     "--speed", "4", "--keys", "poses", "cmd", "trace", "truth", "radio_tx"],
                                    capture_output=True, text=True, timeout=60)
            time.sleep(0.5)
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
    assert replay.returncode == 0, replay.stderr
    assert "replay:" in replay.stderr        # progress on stderr
    expected = [(m.key, m.data) for m in recording.messages]
    with lock:
        got = list(heard)
    assert len(got) == len(expected)
    for key in ("field/poses", "robot/1/cmd", "robot/1/truth"):
        assert [d for k, d in got if k == key] == [d for k, d in expected if k == key], key   # same bytes, same order
    seqs = [msgspec.msgpack.decode(d, type=topic_of(k).message).seq for k, d in got if k == "field/poses"]
    assert seqs == [m.decode().seq for m in recording.messages if m.key == "field/poses"]


def test_replay_restamps_to_now(live_recording, free_port):
    from fieldnav.core.bus import Bus, BusOptions
    path, _ = live_recording
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = _fieldnav("router", "--listen", endpoint, stderr=subprocess.DEVNULL)
    stamps: list[int] = []
    try:
        _wait_port(endpoint)
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            bus.subscribe("field/poses", lambda _k, p: stamps.append(p.stamp_ns))
            started = time.time_ns()
            replay = subprocess.run([sys.executable, "-m", "fieldnav", "replay", str(path), "--connect", endpoint,
                                     "--speed", "0", "--keys", "poses", "--restamp"],
                                    capture_output=True, text=True, timeout=60)
            time.sleep(0.5)
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
    assert replay.returncode == 0, replay.stderr
    assert stamps and min(stamps) >= started - 5_000_000_000   # the recorded stamps were minutes to hours ago
    assert stamps == sorted(stamps)


def test_a_run_folder_from_a_recording(live_recording, tmp_path):
    path, _ = live_recording
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "runfolder", str(path), "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] > 0 and summary["path_mm"] > 100 and summary["scene"] == "demo"
    for name in ("motion_history.png", "trace.csv", "forces_goal.png", "wheels.png"):
        assert (out / name).stat().st_size > 0, name
    assert any(out.glob("movie.*"))


def test_foxglove_bridge_advertises_its_channels(free_port):
    from websockets.sync.client import connect
    from fieldnav.core.bus import Bus, BusOptions
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ws_port = free_port()
    router = _fieldnav("router", "--listen", endpoint, stderr=subprocess.DEVNULL)
    bridge = None
    try:
        _wait_port(endpoint)
        bridge = _fieldnav("foxglove", "--connect", endpoint, "--port", str(ws_port), stderr=subprocess.PIPE, text=True)
        _wait_port(f"tcp/127.0.0.1:{ws_port}")
        with Bus("test", BusOptions(connect=[endpoint], mode="client")) as bus:
            pub = bus.publisher(bus.keys.poses())
            advertised: set[str] = set()
            with connect(f"ws://127.0.0.1:{ws_port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                         open_timeout=10) as ws:
                deadline = time.monotonic() + 20
                while time.monotonic() < deadline and not {"/field/poses", "/field/poses/scene"} <= advertised:
                    pub.put(_poses(pub.next_seq(), time.time_ns()))
                    try:
                        reply = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    if isinstance(reply, str):
                        op = json.loads(reply)
                        if op.get("op") == "advertise":
                            advertised |= {c["topic"] for c in op["channels"]}
    finally:
        if bridge is not None:
            bridge.send_signal(signal.SIGTERM)
            bridge.wait(timeout=10)
        router.send_signal(signal.SIGTERM)
        router.wait(timeout=10)
    assert {"/field/poses", "/field/poses/scene"} <= advertised, advertised
    assert bridge.returncode == 0


def test_the_foxglove_layout_in_docs_is_the_one_the_bridge_makes():
    from fieldnav.apps.foxglove_bridge import layout
    committed = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    assert committed == json.loads(layout()), "regenerate: fieldnav foxglove --write-layout docs/foxglove-layout.json"
    text = json.dumps(committed)
    for topic in ("/camera/cam0/frame/image", "/field/poses/scene", "/robot/1/trace.theta_ref_rad"):
        assert topic in text


def test_the_demo_records_run_mcap_and_its_run_folder_can_be_made_again(tmp_path):
    run = tmp_path / "run"
    demo = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--out", str(run)],
                          capture_output=True, text=True, timeout=180)
    assert demo.returncode == 0, demo.stderr[-3000:]
    recording = mcapfile.read(run / "run.mcap")
    assert recording.complete and recording.metadata["scene"].endswith("demo.toml")
    assert {"camera/cam0/frame", "field/poses", "robot/1/cmd", "robot/1/truth"} <= set(recording.keys())
    again = tmp_path / "again"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "runfolder", str(run / "run.mcap"), "--out", str(again)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    live, replayed = (json.loads((d / "summary.json").read_text()) for d in (run, again))
    assert replayed["reached"] and replayed["collisions"] == live["collisions"] == 0
    # The recorder starts a moment after the loop, so its path misses the first few centimetres at most.
    assert 0.8 * live["path_mm"] <= replayed["path_mm"] <= live["path_mm"] + 1.0
