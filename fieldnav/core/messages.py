"""Every message that crosses a process boundary, in one place.

Messages are msgspec Structs encoded as msgpack maps (msgspec's default), so any
msgpack client can read them by field name (DESIGN.md §2). Every message carries

- ``seq``: a per-publisher counter, so receivers can see loss and reordering;
- ``stamp_ns``: wall-clock nanoseconds of the camera frame the message derives
  from, carried unchanged downstream, so latency is measurable end to end.

Units are in the field names: millimetres, radians (counter-clockwise from +x),
mm/s.  The field frame has its origin at the field centre, x right, y up.
"""
from __future__ import annotations

import math
from typing import Literal

import msgspec

# Command control meanings shared by planner, radio packet and firmware
# (thesis 3.4: "the control byte can ask the robot program to stop"): the modes of
# enum proto_mode in firmware/include/protocol.h but the reserved one
# (tests/test_firmware_constants.py checks that they agree).
Ctrl = Literal["drive", "stop", "exit"]


class CameraFrame(msgspec.Struct, kw_only=True):
    """One overhead camera image, BGR, 8 bits per channel, row-major."""

    seq: int
    stamp_ns: int
    cam: str
    width: int
    height: int
    data: bytes
    encoding: str = "bgr8"
    # Known scale of an emulated orthographic camera; 0 when unknown (real camera).
    mm_per_px: float = 0.0
    # Seconds since the emulated scene started (moving obstacles); 0 for a real camera.
    scene_time_s: float = 0.0


class RobotPose(msgspec.Struct, kw_only=True):
    id: int
    x_mm: float
    y_mm: float
    theta_rad: float
    confidence: float = 1.0
    # A robot that the frame did not show is reported missing, never as a stale pose.
    missing: bool = False
    vx_mm_s: float = 0.0
    vy_mm_s: float = 0.0
    omega_rad_s: float = 0.0


class Goal(msgspec.Struct, kw_only=True):
    x_mm: float
    y_mm: float
    radius_mm: float = 30.0


class Ball(msgspec.Struct, kw_only=True):
    """The orange ball as seen: told from the orange goal by its size (vision config [ball])."""

    x_mm: float
    y_mm: float
    radius_mm: float = 21.5


class Obstacle(msgspec.Struct, kw_only=True):
    """An obstacle as seen: centroid, equivalent radius and outer contour (field mm)."""

    x_mm: float
    y_mm: float
    radius_mm: float
    contour_mm: list[list[float]] = msgspec.field(default_factory=list)


class FieldPoses(msgspec.Struct, kw_only=True):
    """What vision saw in one frame (key ``field/poses``)."""

    seq: int
    stamp_ns: int
    cam: str = "cam0"
    robots: list[RobotPose] = msgspec.field(default_factory=list)
    goal: Goal | None = None
    obstacles: list[Obstacle] = msgspec.field(default_factory=list)
    mm_per_px: float = 0.0
    # Vision's processing time for this frame, so downstream can budget latency.
    process_ns: int = 0
    valid: bool = True
    ball: Ball | None = None


class WheelCommand(msgspec.Struct, kw_only=True):
    """Wheel velocity references for one robot (key ``robot/<id>/cmd``)."""

    seq: int
    stamp_ns: int
    robot_id: int
    vl_mm_s: float
    vr_mm_s: float
    ctrl: Ctrl = "drive"
    valid: bool = True


class ControllerTrace(msgspec.Struct, kw_only=True):
    """The controller's internal variables for one decision (key ``robot/<id>/trace``).

    The thesis logged these to text files to plot figures 4.15 and 4.16.
    Angles are radians, counter-clockwise positive (the thesis drew clockwise).
    """

    seq: int
    stamp_ns: int
    robot_id: int
    variant: str = ""
    goal_fr: float = 0.0
    goal_ftheta: float = 0.0
    obs_fr: float = 0.0
    obs_ftheta: float = 0.0
    goal_dist_mm: float = 0.0
    obs_dist_mm: float = math.inf
    theta_dtg_rad: float = 0.0
    theta_oa_rad: float = 0.0
    weight_oa: float = 0.0
    weight_gtr: float = 1.0
    theta_ref_rad: float = 0.0
    v_mm_s: float = 0.0
    vl_mm_s: float = 0.0
    vr_mm_s: float = 0.0
    obs_point_mm: list[float] | None = None


class RobotTruth(msgspec.Struct, kw_only=True):
    """Emulator ground truth (key ``robot/<id>/truth``); wheel speeds are measured."""

    seq: int
    stamp_ns: int
    robot_id: int
    x_mm: float
    y_mm: float
    theta_rad: float
    vl_mm_s: float
    vr_mm_s: float
    # Firmware state, for diagnosis: references it is tracking and its error counters.
    ref_vl_mm_s: float = 0.0
    ref_vr_mm_s: float = 0.0
    failsafe: bool = False
    running: bool = True
    # The firmware parser's counters: frames accepted, and frames rejected by reason.
    link_frames_ok: int = 0
    link_rejected: dict[str, int] = msgspec.field(default_factory=dict)


class RadioTx(msgspec.Struct, kw_only=True):
    """The bytes a radio put on the air (key ``radio/<link>/tx``)."""

    seq: int
    stamp_ns: int
    link: str
    data: bytes
    # Wall-clock time at which the bytes were written to the serial port.
    sent_ns: int = 0
    robot_ids: list[int] = msgspec.field(default_factory=list)


class LinkStats(msgspec.Struct, kw_only=True):
    """Radio link statistics (key ``radio/<link>/stats``)."""

    seq: int
    stamp_ns: int
    link: str
    bytes_per_s: float = 0.0
    frames_per_s: float = 0.0
    frames_sent: int = 0
    commands_dropped: int = 0
    port_open: bool = False
    # Frame capture to bytes written on the port, over the stats window.
    latency_ms_p50: float = 0.0
    latency_ms_p99: float = 0.0


class ParamsChange(msgspec.Struct, kw_only=True):
    """A request to change a service's parameters live (keys ``params/<service>``): the
    thesis's control dialogs. For the planner, ``values`` maps parameter names
    (fieldnav/data/controller.toml) to new values and a ``navigator`` entry switches the
    navigator; for vision, threshold names (fieldnav/data/vision.toml). Sent as a Zenoh
    query; the service replies with a ``ParamsAnswer``."""

    seq: int
    stamp_ns: int
    values: dict[str, bool | int | float | str] = msgspec.field(default_factory=dict)


class ParamsAnswer(msgspec.Struct, kw_only=True):
    """A service's reply to a ``ParamsChange``: applied as a whole, or rejected with the reason."""

    seq: int                 # the request's seq
    stamp_ns: int
    service: str
    applied: bool
    reason: str = ""         # why not, naming the parameter, when rejected
    values: dict[str, bool | int | float | str] = msgspec.field(default_factory=dict)   # what is in force now


class HaltRequest(msgspec.Struct, kw_only=True):
    """Operator's stop (key ``control/halt``): ``halt`` true stops the robots and keeps them
    stopped until a request with ``halt`` false resumes them. No ids: every robot."""

    seq: int
    stamp_ns: int
    halt: bool = True
    robot_ids: list[int] = msgspec.field(default_factory=list)


class GoalRequest(msgspec.Struct, kw_only=True):
    """A new target for one robot (key ``robot/<id>/goal``), set by the console or a script."""

    seq: int
    stamp_ns: int
    robot_id: int
    x_mm: float
    y_mm: float


def _encode_extra(value):
    """numpy scalars and arrays, which OpenCV and numpy code hands back, as plain msgpack."""
    tolist = getattr(value, "tolist", None)
    if tolist is not None:
        return tolist()
    raise NotImplementedError(f"cannot encode {type(value).__name__} in a message")


_encoder = msgspec.msgpack.Encoder(enc_hook=_encode_extra)


def encode(message: msgspec.Struct) -> bytes:
    return _encoder.encode(message)


def decoder(message_type: type) -> msgspec.msgpack.Decoder:
    """A strict decoder for one message type; raises msgspec.DecodeError on bad input."""
    return msgspec.msgpack.Decoder(message_type)
