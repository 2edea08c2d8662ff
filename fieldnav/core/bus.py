"""The Zenoh side of every service: sessions, typed publishers, checked subscribers.

Services are thin shells around pure algorithms; this module is the shell's wiring.
A subscriber decodes each sample strictly, checks it (the physical ranges declared in
messages.py, validity flag, freshness of its ``stamp_ns`` and that it is not from the
future) and hands only good messages on; anything else is dropped with a counted,
rate-limited log line naming the key and the reason, never a crash. A handler that
raises is counted and logged the same way: one bad message never ends a service.

With ``--role`` and ``--credentials`` a process authenticates as its role (TLS with mutual
authentication, user/password) and the router enforces the access rules generated
from the topic table (fieldnav/core/access.py).
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import re
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Generic, TypeVar

import msgspec
import zenoh

from fieldnav.core.access import Credentials, KeysError, security_config
from fieldnav.core.keys import ALIVE, Keys
from fieldnav.core.messages import FUTURE_STAMP_LIMIT_S, decoder, encode
from fieldnav.core.topics import topic_of

log = logging.getLogger("fieldnav.core.bus")

M = TypeVar("M", bound=msgspec.Struct)

DROP_LOG_INTERVAL_S = 2.0  # at most one log line per key and reason class this often
FUTURE_STAMP_LIMIT_NS = int(FUTURE_STAMP_LIMIT_S * 1e9)

# Every session declares a liveliness token ``<ns>/@alive/<role>/<label>/<host>/<pid>``;
# Zenoh drops it when the session closes or its process dies, so `fieldnav status`
# sees who is alive without anyone publishing a heartbeat. ``@alive`` is a verbatim
# chunk: no ``*``/``**`` on the data keys ever matches it. The launcher passes each
# child its role, label and host in these variables (a process started by hand
# falls back to its service name and the machine's host name).
ENV_ROLE, ENV_LABEL, ENV_HOST = "FIELDNAV_ROLE", "FIELDNAV_LABEL", "FIELDNAV_HOST"

# `fieldnav bench loop` measures the loop as it was before the latency work (docs/latency.md)
# against the current one, in the same run: FIELDNAV_LOOP=plain in a process's environment
# turns the measured changes off (here: the topic table's priorities and express flags,
# frames decoded in place).
ENV_LOOP = "FIELDNAV_LOOP"


def plain_loop() -> bool:
    return os.environ.get(ENV_LOOP) == "plain"


def _chunk(text: str) -> str:
    """One key chunk: no '/', nor characters Zenoh reserves for wildcards."""
    return "".join("_" if c in "/*$?#@" else c for c in text) or "_"


def alive_key(namespace: str, role: str, label: str, host: str, pid: int) -> str:
    key = "/".join([ALIVE, _chunk(role), _chunk(label), _chunk(host), str(pid)])
    return f"{namespace}/{key}" if namespace else key


def alive_fields(key: str, namespace: str = "") -> dict | None:
    """{role, label, host, pid} of a liveliness key, or None if it is not one."""
    parts = key.split("/")
    start = len(namespace.split("/")) if namespace else 0
    rest = parts[start:]
    if len(rest) != 5 or rest[0] != ALIVE:
        return None
    return {"role": rest[1], "label": rest[2], "host": rest[3], "pid": int(rest[4]) if rest[4].isdigit() else 0}


@dataclass
class BusOptions:
    """Where a process finds the rest of the system (DESIGN.md §2: --connect, --listen, --ns)."""

    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    mode: str = "peer"
    namespace: str = ""
    multicast_scouting: bool = False
    # Who this process is on a secured bus, and the folder holding its credentials
    # (fieldnav keys init); both None on an open bus.
    role: str | None = None
    keys_dir: str | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "BusOptions":
        return cls(connect=list(args.connect or []), listen=list(args.listen or []),
                   mode=args.mode, namespace=args.ns,
                   multicast_scouting=args.scouting, role=args.role, keys_dir=args.credentials)


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("zenoh")
    group.add_argument("--connect", action="append", metavar="ENDPOINT",
                       help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.5:7447 (repeatable)")
    group.add_argument("--listen", action="append", metavar="ENDPOINT",
                       help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    group.add_argument("--mode", choices=("peer", "client", "router"), default=None,
                       help="Zenoh mode (default: client when --connect is given, else peer)")
    group.add_argument("--ns", default="", metavar="NAME",
                       help="namespace prefix for every key (NAME/field/poses, ...)")
    group.add_argument("--scouting", action="store_true",
                       help="enable multicast scouting (off by default: endpoints are explicit)")
    group.add_argument("--role", metavar="ROLE",
                       help="authenticate as this role (fieldnav/core/access.py ROLES); needs --credentials")
    group.add_argument("--credentials", metavar="DIR",
                       help="folder of certificates and passwords (fieldnav keys init DIR)")


def resolve_mode(args: argparse.Namespace) -> None:
    if args.mode is None:
        args.mode = "client" if args.connect and not args.listen else "peer"


def zenoh_config(options: BusOptions) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(options.mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(options.multicast_scouting))
    if options.connect:
        config.insert_json5("connect/endpoints", json.dumps(options.connect))
    if options.listen:
        config.insert_json5("listen/endpoints", json.dumps(options.listen))
    if (options.role is None) != (options.keys_dir is None):
        raise KeysError("--role and --credentials go together (a role's credentials are in the keys folder)")
    if options.role is not None:
        credentials = Credentials(options.role, Path(options.keys_dir))
        for path, value in security_config(credentials, router=options.mode == "router",
                                           namespace=options.namespace).items():
            config.insert_json5(path, json.dumps(value))
    return config


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|\bnan\b|\binf\b")


def reason_class(reason: str) -> str:
    """A drop reason without its numbers: 'stale: 512 ms old' and 'stale: 513 ms old' are
    one class, so a flood of them is counted and logged as one."""
    return _NUMBER.sub("#", reason)


class BusError(RuntimeError):
    """A session could not open (unreachable router, missing or refused credentials);
    the message names the service and the cause. ``fieldnav`` prints it as one line."""


class DropLog:
    """Counts dropped inputs by (key, reason class) and logs them without flooding: at
    most one line per key and class every DROP_LOG_INTERVAL_S, whatever the numbers."""

    def __init__(self, service: str) -> None:
        self.service = service
        self.counts: Counter[tuple[str, str]] = Counter()
        self._last_log: dict[tuple[str, str], float] = {}
        self._lock = threading.Lock()

    def drop(self, key: str, reason: str, exc: BaseException | None = None) -> bool:
        """Counts one drop; True when this one was also logged (not rate-limited away)."""
        now = time.monotonic()
        cls = (key, reason_class(reason))
        with self._lock:
            self.counts[cls] += 1
            count = self.counts[cls]
            last = self._last_log.get(cls, -1e9)
            if now - last < DROP_LOG_INTERVAL_S:
                return False
            self._last_log[cls] = now
        log.warning("%s: dropped input on %s: %s (%d of this kind so far)", self.service, key, reason[:300], count,
                    exc_info=exc)
        return True

    def failed(self, where: str, exc: BaseException) -> None:
        """A handler or loop step that raised: counted and logged like a drop (with its
        traceback, rate-limited alike), so the service goes on with the next input."""
        self.drop(where, f"{type(exc).__name__} in handler: {exc}", exc)

    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())


class Publisher(Generic[M]):
    """Publishes the topic table's message type on one key, numbering messages with ``seq``."""

    def __init__(self, session: zenoh.Session, key: str, message_type: type[M], *, express: bool = False,
                 priority: zenoh.Priority = zenoh.Priority.DEFAULT) -> None:
        self.key = key
        self.message_type = message_type
        self._pub = session.declare_publisher(key, express=express, priority=priority)
        self.seq = 0
        self._matching: bool | None = None   # kept by a matching listener once asked
        self._matching_heard = False         # the listener has spoken: its word beats the first reading
        self._matching_lock = threading.Lock()
        self._matching_listener = None

    def has_subscribers(self) -> bool:
        """Whether any subscriber on the bus matches the key now (Zenoh's matching status):
        a publisher may skip encoding what nobody would receive. Zenoh tells a listener when
        it changes, so asking costs the caller nothing: a capture loop asks every frame, and
        the status itself is read from the session's routing tables under their lock."""
        if self._matching is None:
            # The listener first, then one reading; a change the listener reports while the
            # reading is under way is newer than the reading, which must not overwrite it.
            self._matching_listener = self._pub.declare_matching_listener(self._matching_changed)
            reading = self._pub.matching_status.matching
            with self._matching_lock:
                if not self._matching_heard:
                    self._matching = reading
        return bool(self._matching)

    def _matching_changed(self, status: zenoh.MatchingStatus) -> None:
        with self._matching_lock:
            self._matching, self._matching_heard = status.matching, True

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def put(self, message: M) -> None:
        if type(message) is not self.message_type:
            raise TypeError(f"{self.key} carries {self.message_type.__name__}, not {type(message).__name__}")
        self._pub.put(encode(message))


CLOSE_TIMEOUT_S = 5.0   # longest a process waits for its Zenoh session to close
_SESSIONS_LEFT_OPEN = threading.Event()


def sessions_left_open() -> bool:
    """Whether a session of this process did not close in time: the command then exits
    without the interpreter's shutdown, which would wait on it (fieldnav/apps/cli.py)."""
    return _SESSIONS_LEFT_OPEN.is_set()


class Bus:
    """One Zenoh session for one service, with its key namespace and drop counters."""

    def __init__(self, service: str, options: BusOptions, *, label: str | None = None,
                 host: str | None = None, role: str | None = None) -> None:
        self.service = service
        self._identity = (label, host, role)   # for the liveliness token; else from the environment
        self.options = options
        self.keys = Keys(options.namespace)
        self.drops = DropLog(service)
        self._session: zenoh.Session | None = None
        self._subscribers: list = []
        self._alive_token = None

    def __enter__(self) -> "Bus":
        try:
            self._session = zenoh.open(zenoh_config(self.options))
        except KeysError as exc:
            raise BusError(f"{self.service}: {exc}") from None
        except zenoh.ZError as exc:
            raise BusError(f"{self.service}: cannot open a Zenoh session "
                               f"(connect={self.options.connect}, listen={self.options.listen}): {exc}") from None
        self.alive_key = alive_key(self.keys.namespace,
                                   self._identity[2] or os.environ.get(ENV_ROLE) or self.service.split(":")[0],
                                   self._identity[0] or os.environ.get(ENV_LABEL) or self.service,
                                   self._identity[1] or os.environ.get(ENV_HOST) or socket.gethostname(),
                                   os.getpid())
        try:
            self._alive_token = self._session.liveliness().declare_token(self.alive_key)
        except zenoh.ZError as exc:   # status cannot see this process; the process still works
            log.warning("%s: no liveliness token on %s: %s", self.service, self.alive_key, exc)
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Undeclares and closes the session, waiting CLOSE_TIMEOUT_S at most: Zenoh's close
        has stalled behind a blocked transport (a CI run saw field-emu and a launcher
        not stop). A close not done by then is left to finish on its own thread, said in
        the log, and the command exits without waiting for it (``sessions_left_open``)."""
        if self._session is None:
            return
        session, subscribers, token = self._session, self._subscribers, self._alive_token
        self._session, self._subscribers, self._alive_token = None, [], None

        def close_all() -> None:
            for declared in [*subscribers, *([token] if token is not None else [])]:
                try:
                    declared.undeclare()
                except Exception:  # the session may already be gone; closing matters more
                    pass
            session.close()

        closer = threading.Thread(target=close_all, name=f"{self.service}-close", daemon=True)
        closer.start()
        closer.join(CLOSE_TIMEOUT_S)
        if closer.is_alive():
            log.warning("%s: Zenoh session still closing after %g s; exiting without waiting for it",
                        self.service, CLOSE_TIMEOUT_S)
            _SESSIONS_LEFT_OPEN.set()

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise RuntimeError("bus is not open")
        return self._session

    def message_type(self, key: str) -> type[msgspec.Struct]:
        """What the topic table says ``key`` carries (KeyError-like UnknownTopic if nothing)."""
        return topic_of(key, self.keys.namespace).message

    def publisher(self, key: str, *, express: bool = False) -> Publisher:
        """A publisher of the type the topic table gives for key, at the table's priority
        and express flag (FIELDNAV_LOOP=plain: Zenoh's defaults, express only if asked)."""
        topic = topic_of(key, self.keys.namespace)
        if plain_loop():
            return Publisher(self.session, key, topic.message, express=express)
        return Publisher(self.session, key, topic.message, express=express or topic.express,
                         priority=getattr(zenoh.Priority, topic.priority.upper()))

    def subscribe(self, key: str, on_message: Callable[[str, M], None], *,
                  max_age_s: float | None = None, clock_ns: Callable[[], int] = time.time_ns,
                  decode_as: type[msgspec.Struct] | None = None) -> None:
        """Calls on_message(key, message) for every good message on key (may be a wildcard),
        decoded as the type the topic table gives for that key (or as ``decode_as``, a
        subclass of it with the same fields: messages.CameraFrameView reads the pixels in
        place).

        Drops, with a counted reason: undecodable bytes and values outside the ranges
        messages.py declares, messages flagged invalid, messages stamped more than
        FUTURE_STAMP_LIMIT_S ahead of the clock passed in, and (with max_age_s) those
        older than that. A handler that raises is counted too; the session goes on.
        """
        message_type = self.message_type(key)
        if decode_as is not None:
            if not issubclass(decode_as, message_type):
                raise TypeError(f"{key} carries {message_type.__name__}; {decode_as.__name__} is not one")
            message_type = decode_as
        decode = decoder(message_type).decode
        max_age_ns = None if max_age_s is None else int(max_age_s * 1e9)

        def callback(sample: zenoh.Sample) -> None:
            sample_key = str(sample.key_expr)
            try:
                message = decode(sample.payload.to_bytes())
            except (msgspec.DecodeError, msgspec.ValidationError) as exc:
                self.drops.drop(sample_key, f"undecodable {message_type.__name__}: {exc}")
                return
            if getattr(message, "valid", True) is False:
                self.drops.drop(sample_key, "flagged invalid by its sender")
                return
            age_ns = clock_ns() - message.stamp_ns
            if age_ns < -FUTURE_STAMP_LIMIT_NS:
                self.drops.drop(sample_key, f"from the future: stamped {-age_ns / 1e9:.1f} s ahead "
                                            f"(limit {FUTURE_STAMP_LIMIT_S:g} s)")
                return
            if max_age_ns is not None and age_ns > max_age_ns:
                self.drops.drop(sample_key, f"stale: {age_ns / 1e6:.0f} ms old (limit {max_age_s * 1e3:.0f} ms)")
                return
            try:
                on_message(sample_key, message)
            except Exception as exc:  # a bug in a handler must be visible but must not kill the session thread
                self.drops.failed(sample_key, exc)

        self._subscribers.append(self.session.declare_subscriber(key, callback))


class Latest(Generic[M]):
    """The newest message per key, with a wake-up for whoever waits on it.

    Where only the latest value matters (poses, commands, frames) older ones are
    replaced, never queued, so a slow consumer never works on stale data.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._values: dict[str, M] = {}
        self._fresh: set[str] = set()
        self.updated = threading.Event()

    def put(self, key: str, message: M) -> None:
        with self._lock:
            self._values[key] = message
            self._fresh.add(key)
        self.updated.set()

    def take_fresh(self) -> dict[str, M]:
        """The messages that arrived since the last call, newest per key."""
        with self._lock:
            fresh = {k: self._values[k] for k in self._fresh}
            self._fresh.clear()
            self.updated.clear()
        return fresh

    def snapshot(self) -> dict[str, M]:
        with self._lock:
            return dict(self._values)
