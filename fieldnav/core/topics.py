"""The topic table: every key on the bus, the message it carries, its rate, who speaks.

One row per key pattern (openpilot's ``services.py`` is the model). Everything that
needs to know what flows where is derived from this table: the key builders
(``keys.py``), the type a subscriber decodes (``Bus.subscribe``), ``fieldnav up
--print``, the demo's watcher, and the access rules, console, recorder and status
tools that build on them.

A pattern's ``{placeholders}`` stand for one key segment each: ``{robot}`` a robot
id, ``{cam}`` a camera name, ``{link}`` a radio link name. Roles are the process
kinds of the process table (``processes.py``) plus ``operator`` (whoever tunes and
stops the system: ``fieldnav planner set``, the console), ``observer`` (tools that
only listen: the demo's watcher, recorders) and ``launcher`` (``fieldnav up``).

Adding a topic is one row here, and a message Struct in ``messages.py``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import msgspec

from fieldnav.core import messages as m

OPERATOR = "operator"
OBSERVER = "observer"
LAUNCHER = "launcher"   # `fieldnav up`, reporting on the processes it supervises


@dataclass(frozen=True)
class Topic:
    name: str                        # short name, for tables and code: "cmd"
    pattern: str                     # key under the namespace: "robot/{robot}/cmd"
    message: type[msgspec.Struct]    # what every sample on it decodes to
    rate: str                        # nominal rate: a topology [rates] field, or how it is paced
    publishers: tuple[str, ...]      # roles that may publish it
    subscribers: tuple[str, ...]     # roles that may subscribe to it
    summary: str
    # A query key instead of a stream: publishers send `message` as a Zenoh query,
    # subscribers declare the queryable and answer with `reply`.
    reply: type[msgspec.Struct] | None = None
    # Zenoh's quality of service for its publishers (Bus.publisher): the priority's name in
    # zenoh.Priority, and express (sent at once, never batched with others). The loop's
    # keys (poses, commands) go ahead of the 0.9 MB frames at every hop (docs/latency.md).
    priority: str = "data"
    express: bool = False

    @property
    def placeholders(self) -> tuple[str, ...]:
        return tuple(re.findall(r"{(\w+)}", self.pattern))

    def key(self, namespace: str = "", **values: object) -> str:
        """The concrete key; a placeholder left out becomes ``*`` (every instance)."""
        unknown = set(values) - set(self.placeholders)
        if unknown:
            raise KeyError(f"topic {self.name!r} ({self.pattern}) has no placeholder {sorted(unknown)[0]!r}")
        key = self.pattern.format(**{p: values.get(p, "*") for p in self.placeholders})
        return f"{namespace}/{key}" if namespace else key

    def matches(self, key: str) -> bool:
        """Whether a key under the namespace (wildcards allowed) is one of this topic's."""
        ours, theirs = self.pattern.split("/"), key.split("/")
        return len(ours) == len(theirs) and all(
            a == b or (a.startswith("{") and "/" not in b) for a, b in zip(ours, theirs))


TOPICS: tuple[Topic, ...] = (
    Topic("frame", "camera/{cam}/frame", m.CameraFrame, "camera_fps",
          ("field-emu", "camera"), ("vision", OBSERVER, OPERATOR),
          "one overhead camera image, BGR", priority="data_low"),
    Topic("poses", "field/poses", m.FieldPoses, "per frame",
          ("vision", "fusion"), ("planner", OBSERVER, OPERATOR),
          "robots, goal and obstacles seen in one frame (of every camera, when fused)",
          priority="real_time", express=True),
    Topic("cam_poses", "field/poses/{cam}", m.FieldPoses, "per frame",
          ("vision",), ("fusion", OBSERVER, OPERATOR),
          "what one camera saw, in the field frame from its own calibration, for fusion",
          priority="real_time", express=True),
    Topic("cmd", "robot/{robot}/cmd", m.WheelCommand, "per poses",
          ("planner",), ("radio", OBSERVER, OPERATOR),
          "wheel velocity references for one robot", priority="real_time", express=True),
    Topic("trace", "robot/{robot}/trace", m.ControllerTrace, "per poses",
          ("planner",), (OBSERVER, OPERATOR),
          "the controller's internal variables for one decision"),
    Topic("truth", "robot/{robot}/truth", m.RobotTruth, "truth_hz",
          ("robot-emu",), ("field-emu", OBSERVER, OPERATOR),
          "an emulated robot's ground truth and firmware state"),
    Topic("radio_tx", "radio/{link}/tx", m.RadioTx, "radio_max_hz",
          ("radio",), ("robot-emu", OBSERVER, OPERATOR),
          "the bytes a radio put on the air"),
    Topic("radio_stats", "radio/{link}/stats", m.LinkStats, "stats_hz",
          ("radio",), (OBSERVER, OPERATOR),
          "radio link statistics"),
    Topic("params", "params/planner", m.ParamsChange, "on demand",
          (OPERATOR,), ("planner",),
          "live changes of the planner's parameters or navigator (query; answered)", reply=m.ParamsAnswer),
    Topic("vision_params", "params/vision", m.ParamsChange, "on demand",
          (OPERATOR,), ("vision",),
          "live changes of vision's thresholds (query; answered)", reply=m.ParamsAnswer),
    Topic("camera_control", "camera/{cam}/control", m.CameraControl, "on demand",
          (OPERATOR,), ("field-emu", "camera"),
          "start, stop or switch the source of one camera (query; answered)", reply=m.ParamsAnswer),
    Topic("radio_control", "radio/{link}/control", m.SerialControl, "on demand",
          (OPERATOR,), ("radio",),
          "reopen one radio's serial port with another port or baud (query; answered)", reply=m.ParamsAnswer),
    Topic("halt", "control/halt", m.HaltRequest, "on demand",
          (OPERATOR,), ("planner", "radio", OBSERVER),
          "the operator's stop and resume", priority="interactive_high", express=True),
    Topic("goal", "robot/{robot}/goal", m.GoalRequest, "on demand",
          (OPERATOR,), ("planner", OBSERVER),
          "a new target for one robot"),
    Topic("up_status", "up/{host}/status", m.LauncherStatus, "1 Hz",
          (LAUNCHER,), (OBSERVER, OPERATOR),
          "one launcher's children: running, restarts, last error"),
)

BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}


class UnknownTopic(LookupError):
    pass


def topic_of(key: str, namespace: str = "") -> Topic:
    """The table row a key (with its namespace, wildcards allowed) belongs to."""
    prefix = f"{namespace}/" if namespace else ""
    if not key.startswith(prefix):
        raise UnknownTopic(f"key {key!r} is not under namespace {namespace!r}")
    relative = key[len(prefix):]
    for topic in TOPICS:
        if topic.matches(relative):
            return topic
    raise UnknownTopic(f"key {key!r} is in no row of the topic table (fieldnav/core/topics.py)")


def published_by(role: str) -> list[Topic]:
    return [t for t in TOPICS if role in t.publishers]


def subscribed_by(role: str) -> list[Topic]:
    return [t for t in TOPICS if role in t.subscribers]
