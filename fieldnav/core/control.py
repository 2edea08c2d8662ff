"""The control plane's client side, and the answering side the services share.

The operator (``fieldnav planner set``, ``fieldnav vision set``, the console, scripts)
tunes, stops and redirects the system through six rows of the topic table
(fieldnav/core/topics.py): ``params/planner`` and ``params/vision`` are Zenoh queries
carrying a ``ParamsChange`` answered with a ``ParamsAnswer``; ``camera/<cam>/control``
(a ``CameraControl``: start, stop, source) and ``radio/<link>/control`` (a
``SerialControl``: port, baud) are queries answered the same way; ``control/halt``
carries a ``HaltRequest``; ``robot/<id>/goal`` a ``GoalRequest``. Keys come from the topic
table through ``Keys`` (``bus.keys.params()``, ``.vision_params()``, ``.halt()``,
``.goal(id)``), so a namespace is honoured.

Client API (``session`` is a ``zenoh.Session`` or a ``fieldnav.core.bus.Bus``)::

    ask_params(session, key, values, timeout_s=2.0) -> ParamsAnswer | None
        Send ``values`` (e.g. {"max_speed_mm_s": 80} or {"navigator": "classical"})
        as a query on ``key`` and return the first well-formed answer, or None when
        nothing answered within ``timeout_s``. Never raises for a missing or
        malformed answer; ``answer.applied`` says whether the change is in force,
        ``answer.reason`` why not (naming the parameter), ``answer.values`` what is
        in force now. Blocks up to ``timeout_s``: call it off a GUI's event loop.

    ask(session, key, camera_control(running=False)) -> ParamsAnswer | None
    ask(session, key, serial_control(port="/dev/ttyUSB1", baud=19200)) -> ParamsAnswer | None
        The same for any request Struct: ``camera_control(running, source)`` stops,
        starts or switches a camera, ``serial_control(port, baud)`` reopens a radio's
        port; with no argument they only ask what is in force. ``ask_all`` returns
        every answer, one per service on a wildcard key (``camera/*/control``).

    send_halt(session, key, halt=True, robot_ids=()) -> HaltRequest
        Stop (halt=True) or resume (halt=False) the robots in ``robot_ids``, or every
        robot when it is empty. Planner and radio keep a halted robot stopped until
        a resume for it (or a resume of all) arrives. Returns what was sent.
        A halt is a sample, not a state kept on the bus: a planner or radio that
        (re)starts later has not seen it. Requests are idempotent, so a client that
        holds robots halted should repeat its halt (e.g. once a second) until it
        resumes them.

    send_goal(session, key, robot_id, x_mm, y_mm) -> GoalRequest
        A new target for one robot, in field millimetres (origin at the field
        centre); the planner follows the newest one per robot. Goals outside
        ±GOAL_LIMIT_MM are refused by the planner (counted drop, logged).

CLI: ``set_command(argv, service=..., topic=..., example=...)`` is ``fieldnav planner
set`` and ``fieldnav vision set``; ``parse_assignment("k=v")`` reads one KEY=VALUE (TOML
values, bare words as strings).

Service side::

    declare_params_queryable(bus, key, handle) -> queryable
        Answer every ``ParamsChange`` on ``key`` with ``handle(change)`` (a
        ParamsAnswer). Undecodable queries get a rejected answer naming the problem,
        and an exception in ``handle`` becomes a rejected answer, never the end of
        the service.

    declare_answering_queryable(bus, key, request_type, handle, current) -> queryable
        The same for another request type (``CameraControl``, ``SerialControl``).

Keep the returned queryable (or rely on ``Bus.close`` undeclaring it) for as long as
the service answers.
"""
from __future__ import annotations

import argparse
import itertools
import logging
import sys
import time
import tomllib
from typing import Callable, Iterable

import msgspec
import zenoh

from fieldnav.core.messages import (CameraControl, GoalRequest, HaltRequest, ParamsAnswer, ParamsChange,
                                    SerialControl, decoder, encode)

log = logging.getLogger("fieldnav.core.control")

DEFAULT_TIMEOUT_S = 2.0       # a planner answers in a few ms; this covers a loaded machine
GOAL_LIMIT_MM = 10_000.0      # |x|, |y| of a goal request: the field is a few metres, 10 m is surely a typo

_seq = itertools.count(1)     # per-process counter for the requests this module sends
_answer_decoder = decoder(ParamsAnswer)
_change_decoder = decoder(ParamsChange)


def _session(session) -> zenoh.Session:
    """A Bus or a bare zenoh.Session, as a zenoh.Session."""
    return getattr(session, "session", session)


def _answers(session, key: str, request: msgspec.Struct, timeout_s: float, first_only: bool) -> list[ParamsAnswer]:
    answers = []
    for reply in _session(session).get(key, payload=encode(request), timeout=timeout_s):
        if reply.ok is None:
            log.warning("error reply on %s: %s", key, reply.err.payload.to_string() if reply.err else "?")
            continue
        try:
            answers.append(_answer_decoder.decode(reply.ok.payload.to_bytes()))
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            log.warning("undecodable answer on %s: %s", key, exc)
            continue
        if first_only:
            break
    return answers


def ask(session, key: str, request: msgspec.Struct, timeout_s: float = DEFAULT_TIMEOUT_S) -> ParamsAnswer | None:
    """The first well-formed answer to a control query (any request Struct), or None."""
    answers = _answers(session, key, request, timeout_s, first_only=True)
    return answers[0] if answers else None


def ask_all(session, key: str, request: msgspec.Struct, timeout_s: float = DEFAULT_TIMEOUT_S) -> list[ParamsAnswer]:
    """Every answer within timeout_s: on a wildcard key (``camera/*/control``) one per service."""
    return _answers(session, key, request, timeout_s, first_only=False)


def ask_params(session, key: str, values: dict, timeout_s: float = DEFAULT_TIMEOUT_S) -> ParamsAnswer | None:
    """The service's answer to a parameter change, or None when none came within timeout_s."""
    return ask(session, key, ParamsChange(seq=next(_seq), stamp_ns=time.time_ns(), values=dict(values)), timeout_s)


def camera_control(running: bool | None = None, source: str | None = None) -> CameraControl:
    """A start (running=True), stop (False) and/or source switch; nothing given asks the state."""
    return CameraControl(seq=next(_seq), stamp_ns=time.time_ns(), running=running, source=source)


def serial_control(port: str | None = None, baud: int | None = None) -> SerialControl:
    """New serial options for a radio; nothing given asks the options in force."""
    return SerialControl(seq=next(_seq), stamp_ns=time.time_ns(), port=port, baud=baud)


def send_halt(session, key: str, halt: bool = True, robot_ids: Iterable[int] = (),
              exit_program: bool = False) -> HaltRequest:
    """Publish a stop (halt=True) or resume (halt=False) for robot_ids, or for every robot;
    ``exit_program`` also ends the program on those robots (only with halt=True)."""
    if exit_program and not halt:
        raise ValueError("exit_program needs halt=True: a robot program is ended only while halted")
    request = HaltRequest(seq=next(_seq), stamp_ns=time.time_ns(), halt=bool(halt),
                          robot_ids=[int(r) for r in robot_ids], exit_program=bool(exit_program))
    # express: a stop must not wait in a batch behind other samples
    _session(session).put(key, encode(request), express=True, priority=zenoh.Priority.INTERACTIVE_HIGH)
    return request


def send_goal(session, key: str, robot_id: int, x_mm: float, y_mm: float) -> GoalRequest:
    """Publish a new target for one robot (field mm)."""
    request = GoalRequest(seq=next(_seq), stamp_ns=time.time_ns(), robot_id=int(robot_id),
                          x_mm=float(x_mm), y_mm=float(y_mm))
    _session(session).put(key, encode(request), express=True)
    return request


def rejected(change_seq: int, service: str, reason: str, values: dict) -> ParamsAnswer:
    return ParamsAnswer(seq=change_seq, stamp_ns=time.time_ns(), service=service, applied=False,
                        reason=reason, values=dict(values))


def declare_params_queryable(bus, key: str, handle: Callable[[ParamsChange], ParamsAnswer],
                             current: Callable[[], dict] = dict):
    """Answer ParamsChange queries on key with handle(change); ``current()`` gives the
    values in force for answers to queries that never reached ``handle``."""
    return declare_answering_queryable(bus, key, ParamsChange, handle, current)


def declare_answering_queryable(bus, key: str, request_type: type, handle: Callable[[msgspec.Struct], ParamsAnswer],
                                current: Callable[[], dict] = dict):
    """Answer every ``request_type`` query on key (a wildcard-free key or one with ``*``)
    with handle(request); undecodable queries and a raising ``handle`` get a rejected
    answer naming the problem, with ``current()`` as the values in force."""
    service = getattr(bus, "service", "service")
    request_decoder = _change_decoder if request_type is ParamsChange else decoder(request_type)
    name = request_type.__name__
    own_key = key if "*" not in key else None

    def on_query(query: zenoh.Query) -> None:
        try:
            payload = query.payload
            if payload is None:
                answer = rejected(0, service, f"the query carried no {name}", current())
            else:
                try:
                    change = request_decoder.decode(payload.to_bytes())
                except (msgspec.DecodeError, msgspec.ValidationError) as exc:
                    answer = rejected(0, service, f"undecodable {name}: {exc}", current())
                else:
                    try:
                        answer = handle(change)
                    except Exception as exc:  # a change must never end the service
                        log.exception("%s: handling %r failed", service, change)
                        answer = rejected(change.seq, service, f"internal error: {exc!r}", current())
            # On the queryable's own key: a query on `camera/*/control` learns which camera answered.
            query.reply(own_key or query.key_expr, encode(answer))
        except Exception:  # the reply itself failed (client gone): log, keep serving
            log.exception("%s: cannot answer the query on %s", service, key)

    return _session(bus).declare_queryable(key, on_query)


class HaltState:
    """Which of one service's robots are halted: pure, shared by planner and radio.

    A halt with no ids halts every robot; with ids, those (others are untouched). A
    resume with no ids resumes every robot; with ids, those. Ids this service does not
    drive are ignored.
    """

    def __init__(self, robot_ids: Iterable[int]) -> None:
        self.robot_ids = tuple(robot_ids)
        self.halted: set[int] = set()

    def targets(self, request: HaltRequest) -> set[int]:
        """This service's robots a request names (all of them when it names none)."""
        return set(self.robot_ids) if not request.robot_ids else set(request.robot_ids) & set(self.robot_ids)

    def apply(self, request: HaltRequest) -> set[int]:
        """Take a request; returns the robots it halted that were not halted before."""
        targets = self.targets(request)
        if request.halt:
            newly = targets - self.halted
            self.halted |= targets
            return newly
        self.halted -= targets
        return set()

    def is_halted(self, robot_id: int) -> bool:
        return robot_id in self.halted


def parse_assignment(text: str) -> tuple[str, object]:
    """``max_speed_mm_s=100`` -> ('max_speed_mm_s', 100); values are TOML, bare words are strings."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise ValueError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return name.strip(), parsed


def format_values(values: dict) -> str:
    return "\n".join(f"{name} = {value!r}" for name, value in sorted(values.items()))


def set_command(argv: list[str], *, service: str, topic: str, example: str) -> int:
    """``fieldnav <service> set KEY=VALUE ... --connect E``: ask, print the answer.

    Exit 0 only when the change was applied (the values in force are printed); else one
    line on stderr and exit 1 (refused, or nothing answered) or 2 (usage, no route)."""
    from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode

    prog = f"fieldnav {service} set"
    parser = argparse.ArgumentParser(prog=prog, description=f"Change {service} parameters live (answered).")
    parser.add_argument("assignments", nargs="+", metavar="KEY=VALUE", help=f"e.g. {example}")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                        help="seconds to wait for the answer (default: %(default)g)")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    try:
        change = dict(parse_assignment(a) for a in args.assignments)
    except ValueError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    if not args.connect and not args.scouting:
        print(f"{prog}: no --connect ENDPOINT given and scouting is off: there is no {service} to ask",
              file=sys.stderr)
        return 2
    logging.getLogger("zenoh").setLevel(logging.ERROR)
    try:
        with Bus(f"{service}-set", BusOptions.from_args(args)) as bus:
            key = bus.keys.of(topic)
            answer = ask_params(bus, key, change, args.timeout)
    except RuntimeError as exc:   # Bus's one-line "cannot open a Zenoh session (...): why"
        why = str(exc).rpartition("): ")[2].split("!")[0]
        print(f"{prog}: cannot reach {', '.join(args.connect or ['a peer'])}: {why}", file=sys.stderr)
        return 2
    if answer is None:
        print(f"{prog}: no {service} answered on {key} within {args.timeout:g} s", file=sys.stderr)
        return 1
    if not answer.applied:
        print(f"{prog}: refused: {answer.reason}", file=sys.stderr)
        return 1
    print(f"applied on {key}: {change}")
    print(format_values(answer.values))
    return 0
