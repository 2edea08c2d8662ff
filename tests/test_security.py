"""A bus that trusts no one: Zenoh's TLS with mutual authentication, user/password and
the router's access rules generated from the topic table, tried from outside on a real
router process — strangers cannot connect, and a role can say only what the topic
table gives it. The secured demo runs to its goal while a vision-role client tries to
drive the robot.
"""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from fieldnav.apps.keys import init_keys
from fieldnav.apps.launcher import endpoint_host_port, wait_for_port
from fieldnav.core.access import ROLES, Credentials, acl_config
from fieldnav.core.bus import Bus, BusOptions, zenoh_config
from fieldnav.core.control import declare_answering_queryable
from fieldnav.core.messages import (CameraControl, CameraFrame, FieldPoses, GoalRequest, HaltRequest, ParamsAnswer,
                                    RobotTruth, SerialControl, WheelCommand, encode)
from fieldnav.core.processes import command_line
from fieldnav.core.topics import TOPICS
from fieldnav.core.topology import TopologyError, load_topology

REPO = Path(__file__).resolve().parents[1]
FIELDNAV = [sys.executable, "-m", "fieldnav"]


@pytest.fixture(scope="module")
def keys(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("keys") / "k"
    init_keys(folder)
    return folder


# --- keys and rules (no network) ---

def test_keys_init_makes_private_files_and_one_certificate_per_role(keys):
    assert stat.S_IMODE(keys.stat().st_mode) == 0o700
    for path in keys.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    for role in ROLES:
        cert = x509.load_pem_x509_certificate((keys / f"{role}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == role
        assert Credentials(role, keys).password()
    users = [line.split(":")[0] for line in (keys / "passwords.txt").read_text().split()]
    assert users == list(ROLES)
    with pytest.raises(FileExistsError):
        init_keys(keys)


def _allowed(acl: dict, role: str, message: str, flow: str) -> set[str]:
    rules = {r["id"]: r for r in acl["rules"]}
    policy = next(p for p in acl["policies"] if p["subjects"] == [role])
    return {k for rid in policy["rules"] for k in rules[rid]["key_exprs"]
            if message in rules[rid]["messages"] and flow in rules[rid]["flows"] and rules[rid]["permission"] == "allow"}


def test_the_rules_give_each_key_to_exactly_its_publishers_in_the_topic_table():
    acl = acl_config("lab")
    assert acl["default_permission"] == "deny" and acl["enabled"]
    for topic in TOPICS:
        message = "query" if topic.reply else "put"
        key = topic.key("lab")
        speakers = {role for role in ROLES if role != "router" and key in _allowed(acl, role, message, "ingress")}
        assert speakers == set(topic.publishers), topic.name
    who = lambda name: {r for r in ROLES if r != "router" and
                        next(t for t in TOPICS if t.name == name).key("lab") in
                        _allowed(acl, r, "query" if name.endswith("params") else "put", "ingress")}
    assert who("cmd") == {"planner"}
    assert who("params") == who("halt") == who("goal") == {"operator"}
    assert who("poses") == {"vision", "fusion"} and who("cam_poses") == {"vision"} and who("truth") == {"robot-emu"} and who("frame") == {"field-emu", "camera"}
    # A subject is the certificate's name AND the password's user.
    assert all(s["cert_common_names"] == s["usernames"] == [s["id"]] for s in acl["subjects"])


def test_a_secured_topology_passes_each_process_its_role_and_needs_tls(tmp_path):
    topology = load_topology(REPO / "deploy" / "secure.toml")
    assert topology.security is not None and topology.router.startswith("tls/")
    for process in topology.processes:
        argv = command_line(topology, process, tmp_path)
        assert argv[argv.index("--credentials") + 1] == str(topology.security.keys)
        assert argv[argv.index("--role") + 1] in ROLES
    text = (REPO / "deploy" / "secure.toml").read_text().replace("tls/127.0.0.1", "tcp/127.0.0.1")
    text = text.replace('"../scenes/', f'"{REPO}/scenes/')
    (tmp_path / "open.toml").write_text(text)
    with pytest.raises(TopologyError, match="tls/HOST:PORT"):
        load_topology(tmp_path / "open.toml")


# --- a real secured router (integration) ---

@pytest.fixture(scope="module")
def secured_router(keys, tmp_path_factory, free_port):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    log = tmp_path_factory.mktemp("router") / "router.log"
    with log.open("wb") as out:
        router = subprocess.Popen(FIELDNAV + ["router", "--listen", endpoint, "--role", "router", "--credentials", str(keys)],
                                  stdout=out, stderr=subprocess.STDOUT)
    assert wait_for_port(*endpoint_host_port(endpoint), timeout_s=10), log.read_text()
    yield endpoint
    router.terminate()
    router.wait(timeout=10)


def _options(endpoint: str, role: str, keys: Path) -> BusOptions:
    return BusOptions(connect=[endpoint], mode="client", role=role, keys_dir=str(keys))


def _plain_config(endpoint: str, **entries) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    for path, value in entries.items():
        config.insert_json5(path.replace("__", "/"), json.dumps(value))
    return config


def _connects(config: zenoh.Config) -> bool:
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        return False
    session.close()
    return True


def test_strangers_cannot_connect(secured_router, keys):
    host, port = endpoint_host_port(secured_router)
    planner_password = Credentials("planner", keys).password()
    attempts = {
        "tcp, no credentials": _plain_config(f"tcp/{host}:{port}"),
        "tls, no credentials": _plain_config(secured_router),
        "tls, the CA and the planner's password but no certificate": _plain_config(
            secured_router, transport__link__tls__root_ca_certificate=str(keys / "ca.pem"),
            transport__auth__usrpwd__user="planner", transport__auth__usrpwd__password=planner_password),
    }
    wrong_password = zenoh_config(_options(secured_router, "planner", keys))
    wrong_password.insert_json5("transport/auth/usrpwd/password", '"guess"')
    attempts["the planner's certificate, a guessed password"] = wrong_password
    no_password = zenoh_config(_options(secured_router, "planner", keys))
    no_password.insert_json5("transport/auth/usrpwd/user", "null")
    no_password.insert_json5("transport/auth/usrpwd/password", "null")
    attempts["the planner's certificate, no password"] = no_password
    let_in = [name for name, config in attempts.items() if _connects(config)]
    assert let_in == []
    assert _connects(zenoh_config(_options(secured_router, "planner", keys)))   # the real planner gets in
    print(f"\nstrangers refused: {len(attempts)} of {len(attempts)}")


def _stamp() -> int:
    return time.time_ns()


# key, message, the role allowed to publish it, a role allowed to hear it, the wrong roles that try
ATTEMPTS = [
    ("robot/1/cmd", lambda seq=1: WheelCommand(seq=seq, stamp_ns=_stamp(), robot_id=1, vl_mm_s=-300.0, vr_mm_s=300.0),
     "planner", "radio", ["vision", "observer", "operator", "robot-emu", "field-emu", "camera", "radio"]),
    ("field/poses", lambda seq=1: FieldPoses(seq=seq, stamp_ns=_stamp()), "vision", "planner",
     ["planner", "field-emu", "operator", "observer"]),
    ("robot/1/truth", lambda seq=1: RobotTruth(seq=seq, stamp_ns=_stamp(), robot_id=1, x_mm=0, y_mm=0, theta_rad=0,
                                         vl_mm_s=0, vr_mm_s=0), "robot-emu", "field-emu",
     ["field-emu", "vision", "planner", "operator"]),
    ("camera/cam0/frame", lambda seq=1: CameraFrame(seq=seq, stamp_ns=_stamp(), cam="cam0", width=1, height=1,
                                              data=bytes(3)), "field-emu", "vision",
     ["vision", "planner", "observer", "operator"]),
    ("control/halt", lambda seq=1: HaltRequest(seq=seq, stamp_ns=_stamp()), "operator", "planner",
     ["vision", "planner", "radio", "observer"]),
    ("robot/1/goal", lambda seq=1: GoalRequest(seq=seq, stamp_ns=_stamp(), robot_id=1, x_mm=0, y_mm=0), "operator", "planner",
     ["vision", "planner", "observer"]),
]


@pytest.mark.parametrize("key, make, publisher, listener, wrong", ATTEMPTS, ids=[a[0] for a in ATTEMPTS])
def test_only_the_table_s_publisher_gets_through(secured_router, keys, key, make, publisher, listener, wrong):
    """All sessions open at once and take turns, so the wrong roles' messages (seq >= 1000)
    would arrive exactly when the table's publisher's (seq < 1000) do, were they let through."""
    heard: list[int] = []
    sessions = [Bus(role, _options(secured_router, role, keys)) for role in [listener, publisher, *wrong]]
    try:
        for bus in sessions:
            bus.__enter__()
        rx, speaker, intruders = sessions[0], sessions[1], sessions[2:]
        rx.subscribe(key, lambda k, msg: heard.append(msg.seq))
        time.sleep(0.5)
        for turn in range(10):
            for n, intruder in enumerate(intruders):
                intruder.session.put(key, encode(make(1000 + 10 * n + turn)))
            speaker.session.put(key, encode(make(turn)))
            time.sleep(0.05)
        time.sleep(0.3)
    finally:
        for bus in sessions:
            bus.close()
    assert heard, f"the table's publisher {publisher} was not heard on {key}: the test proves nothing"
    assert [seq for seq in heard if seq >= 1000] == [], f"a wrong role got through on {key}"
    print(f"\n{key}: {len(wrong)} wrong roles x 10 messages denied, {publisher} heard {len(heard)} of 10")


def test_a_stolen_certificate_with_another_role_s_password_is_nobody(secured_router, keys):
    heard: list[str] = []
    mixed = zenoh_config(_options(secured_router, "vision", keys))
    mixed.insert_json5("transport/auth/usrpwd/user", '"planner"')
    mixed.insert_json5("transport/auth/usrpwd/password", json.dumps(Credentials("planner", keys).password()))
    with Bus("radio", _options(secured_router, "radio", keys)) as rx:
        rx.subscribe("robot/1/cmd", lambda k, msg: heard.append(k))
        time.sleep(0.3)
        session = zenoh.open(mixed)
        try:
            for _ in range(5):
                session.put("robot/1/cmd", encode(ATTEMPTS[0][1]()))
                time.sleep(0.05)
        finally:
            session.close()
        time.sleep(0.3)
    assert heard == []


def test_a_role_hears_only_what_the_table_lets_it_subscribe(secured_router, keys):
    heard: list[str] = []
    with Bus("vision", _options(secured_router, "vision", keys)) as snoop, \
            Bus("planner", _options(secured_router, "planner", keys)) as planner:
        snoop.subscribe("robot/*/cmd", lambda k, msg: heard.append(k))
        time.sleep(0.3)
        for _ in range(10):
            planner.session.put("robot/1/cmd", encode(ATTEMPTS[0][1]()))
            time.sleep(0.03)
        time.sleep(0.3)
    assert heard == []


def test_only_the_operator_s_params_query_is_answered(secured_router, keys):
    asked: list[str] = []

    def answer(query: zenoh.Query) -> None:
        asked.append(str(query.key_expr))
        query.reply(query.key_expr, encode(ParamsAnswer(seq=1, stamp_ns=_stamp(), service="planner", applied=True)))

    def replies(role: str) -> int:
        with Bus(role, _options(secured_router, role, keys)) as asker:
            return sum(1 for r in asker.session.get("params/planner", timeout=1.5) if r.ok is not None)

    with Bus("planner", _options(secured_router, "planner", keys)) as planner:
        queryable = planner.session.declare_queryable("params/planner", answer)
        time.sleep(0.3)
        try:
            assert [replies(role) for role in ("vision", "observer", "radio")] == [0, 0, 0]
            assert asked == []
            assert replies("operator") == 1
        finally:
            queryable.undeclare()


DEVICE_QUERIES = [("camera/cam0/control", "camera/*/control", "field-emu", CameraControl),
                  ("camera/cam0/control", "camera/*/control", "camera", CameraControl),
                  ("radio/radio0/control", "radio/*/control", "radio", SerialControl)]


@pytest.mark.parametrize("key, every, answerer, request_type", DEVICE_QUERIES,
                         ids=[f"{q[2]}:{q[0]}" for q in DEVICE_QUERIES])
def test_only_the_operator_starts_stops_and_switches_devices(secured_router, keys, key, every, answerer,
                                                           request_type):
    """The console's device queries through the router's rules: the operator's is answered, on the
    device's own key even when asked on the wildcard (the console's poll), nobody else's arrives."""
    asked: list[str] = []

    def handle(request):
        asked.append(type(request).__name__)
        return ParamsAnswer(seq=request.seq, stamp_ns=_stamp(), service=answerer, applied=True)

    def replies(role: str, on: str) -> list[str]:
        with Bus(role, _options(secured_router, role, keys)) as asker:
            request = request_type(seq=1, stamp_ns=_stamp())
            return [str(r.ok.key_expr) for r in asker.session.get(on, payload=encode(request), timeout=1.5)
                    if r.ok is not None]

    with Bus(answerer, _options(secured_router, answerer, keys)) as device:
        declare_answering_queryable(device, key, request_type, handle)
        time.sleep(0.3)
        assert [replies(role, key) for role in ("vision", "planner", "observer")] == [[], [], []]
        assert asked == []
        assert replies("operator", key) == [key]
        assert replies("operator", every) == [key]
        assert asked == [request_type.__name__] * 2


# --- the secured demo, with an intruder holding vision's credentials (integration) ---

def test_secured_demo_reaches_the_goal_while_vision_s_credentials_try_to_drive(tmp_path, free_port):
    """`fieldnav demo --topology deploy/secure.toml` on a fresh machine (no keys yet): it makes
    the keys, runs secured; meanwhile a client with the vision role's certificate and password
    floods robot/1/cmd with a spin. The robot's firmware never tracks the spin and reaches the goal."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    env = {**os.environ, "XDG_DATA_HOME": str(tmp_path / "data")}
    keys = tmp_path / "data" / "fieldnav" / "keys" / "secure"
    demo = subprocess.Popen(FIELDNAV + ["demo", "--topology", str(REPO / "deploy" / "secure.toml"),
                                        "--connect", endpoint, "--out", str(tmp_path / "run")],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop = threading.Event()
    sent = [0]
    refs: list[tuple[float, float]] = []

    def intrude() -> None:
        while not (keys / "passwords.txt").exists() or not wait_for_port(*endpoint_host_port(endpoint), 0.2):
            if stop.wait(0.1):
                return
        with Bus("intruder", _options(endpoint, "vision", keys)) as intruder, \
                Bus("watch", _options(endpoint, "observer", keys)) as watch:
            watch.subscribe("robot/1/truth", lambda k, t: refs.append((t.ref_vl_mm_s, t.ref_vr_mm_s)))
            while not stop.is_set():
                intruder.session.put("robot/1/cmd", encode(ATTEMPTS[0][1]()))
                sent[0] += 1
                stop.wait(0.01)

    thread = threading.Thread(target=intrude, daemon=True)
    thread.start()
    try:
        out, err = demo.communicate(timeout=240)
    finally:
        stop.set()
        thread.join(timeout=10)
        if demo.poll() is None:
            demo.kill()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert demo.returncode == 0, err[-3000:]
    assert summary["reached"] and summary["collisions"] == 0
    assert "created keys" in err and (keys / "ca.pem").exists()
    assert sent[0] > 100 and len(refs) > 100
    assert (-300.0, 300.0) not in refs          # the firmware never tracked the intruder's spin
    print(f"\nintruder sent {sent[0]} commands with vision's credentials; none reached the robot; "
          f"reached in {summary['time_s']} s")


def test_demo_takes_connect_listen_and_ns_like_up():
    from fieldnav.apps.demo import demo_topology
    secure = REPO / "deploy" / "secure.toml"
    chosen = demo_topology(secure)                       # a free port, the topology's tls scheme kept
    assert chosen.router.startswith("tls/127.0.0.1:") and chosen.router != "tls/127.0.0.1:7447"
    listened = demo_topology(secure, listen="tls/0.0.0.0:17999", namespace="teamB")
    router = next(p for p in listened.processes if p.service == "router")
    assert router.options["listen"] == "tls/0.0.0.0:17999"
    assert listened.router == "tls/127.0.0.1:17999" and listened.namespace == "teamB"
    connected = demo_topology(secure, connect="tls/127.0.0.1:18000")
    assert connected.router == "tls/127.0.0.1:18000"
