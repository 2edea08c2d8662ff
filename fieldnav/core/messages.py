"""Every message that crosses a process boundary, in one place.

Messages are msgspec Structs encoded as msgpack maps (msgspec's default), so any
msgpack client can read them by field name (DESIGN.md §2). Every message carries

- ``seq``: a per-publisher counter, so receivers can see loss and reordering;
- ``stamp_ns``: wall-clock nanoseconds of the camera frame the message derives
  from, carried unchanged downstream, so latency is measurable end to end.

Units are in the field names: millimetres, radians (counter-clockwise from +x),
mm/s.  The field frame has its origin at the field centre, x right, y up.

Every number carries its physical range here, once, as a msgspec ``Meta`` bound
(the ranges below): a decoder rejects a NaN, an infinity or an out-of-range value
as a ``msgspec.ValidationError`` naming the field, so ``Bus.subscribe`` drops it
before any service sees it. Constructing a message in code does not check (msgspec
validates on decode only); cross-field checks live in ``__post_init__``, which
decoding runs too.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

# --- The physical ranges (one place; tests/test_bad_values.py tries each edge) ---
POSITION_LIMIT_MM = 10_000.0     # |x|, |y| in the field frame: no field is 20 m across
RADIUS_LIMIT_MM = 5_000.0        # goal and obstacle radii, 0 < r <= this
# The largest wheel speed a command can ask for: the radio's velocity byte in cm/s
# (firmware/PROTOCOL.md: ±127 cm/s). Above it a command is refused, never saturated.
WHEEL_SPEED_LIMIT_MM_S = 1_270.0
# Measured speeds (emulator truth, vision's estimates) may overshoot a reference.
MEASURED_SPEED_LIMIT_MM_S = 5_000.0
ANGLE_LIMIT_RAD = 100.0          # headings are wrapped by their senders; this only rejects garbage
RATE_LIMIT_RAD_S = 1_000.0
ROBOT_ID_MIN, ROBOT_ID_MAX = 1, 255   # the radio's ADDR byte; 0 is never a robot
IMAGE_SIDE_LIMIT_PX = 10_000
LARGE = 1e9                      # a finite bound for diagnostic numbers with no physical range
# A stamp may be this far ahead of the receiver's clock (clock skew between hosts);
# a later one is dropped (Bus.subscribe), or a phantom would outlive its sender.
FUTURE_STAMP_LIMIT_S = 1.0

Mm = Annotated[float, Meta(ge=-POSITION_LIMIT_MM, le=POSITION_LIMIT_MM)]
RadiusMm = Annotated[float, Meta(gt=0.0, le=RADIUS_LIMIT_MM)]
WheelMmS = Annotated[float, Meta(ge=-WHEEL_SPEED_LIMIT_MM_S, le=WHEEL_SPEED_LIMIT_MM_S)]
MeasuredMmS = Annotated[float, Meta(ge=-MEASURED_SPEED_LIMIT_MM_S, le=MEASURED_SPEED_LIMIT_MM_S)]
Rad = Annotated[float, Meta(ge=-ANGLE_LIMIT_RAD, le=ANGLE_LIMIT_RAD)]
RadS = Annotated[float, Meta(ge=-RATE_LIMIT_RAD_S, le=RATE_LIMIT_RAD_S)]
RobotId = Annotated[int, Meta(ge=ROBOT_ID_MIN, le=ROBOT_ID_MAX)]
Seq = Annotated[int, Meta(ge=0)]
StampNs = Annotated[int, Meta(ge=0)]
Fraction = Annotated[float, Meta(ge=0.0, le=1.0)]
Finite = Annotated[float, Meta(ge=-LARGE, le=LARGE)]
NonNegative = Annotated[float, Meta(ge=0.0, le=LARGE)]
MmPerPx = Annotated[float, Meta(ge=0.0, le=1_000.0)]
Pixels = Annotated[int, Meta(ge=1, le=IMAGE_SIDE_LIMIT_PX)]
Count = Annotated[int, Meta(ge=0)]
Name = Annotated[str, Meta(max_length=64)]
Point = Annotated[list[Mm], Meta(min_length=2, max_length=2)]

# Command control meanings shared by planner, radio packet and firmware
# (thesis 3.4: "the control byte can ask the robot program to stop"): the modes of
# enum proto_mode in firmware/include/protocol.h but the reserved one
# (tests/test_firmware_constants.py checks that they agree).
Ctrl = Literal["drive", "stop", "exit"]
# Where a frame's mm_per_px came from (docs/vision.md, "Robust scale"); "" from a sender
# that does not say.
ScaleSource = Literal["", "calibration", "given", "patches", "none"]


class CameraFrame(msgspec.Struct, kw_only=True):
    """One overhead camera image, BGR, 8 bits per channel, row-major."""

    seq: Seq
    stamp_ns: StampNs
    cam: Name
    width: Pixels
    height: Pixels
    data: bytes
    encoding: Literal["bgr8", "jpeg"] = "bgr8"
    # Known scale of an emulated orthographic camera; 0 when unknown (real camera).
    mm_per_px: MmPerPx = 0.0
    # Seconds since the emulated scene started (moving obstacles); 0 for a real camera.
    scene_time_s: NonNegative = 0.0

    def __post_init__(self) -> None:
        # Raw pixels must fill the image; a compressed frame (a recording's "jpeg") is as long as it is.
        if self.encoding == "bgr8" and len(self.data) != self.width * self.height * 3:
            raise ValueError(f"CameraFrame: data holds {len(self.data)} bytes, "
                             f"not {self.width} x {self.height} x 3")


class CameraFrameView(CameraFrame, kw_only=True):
    """A ``CameraFrame`` decoded without copying its pixels: ``data`` is a read-only view
    into the received buffer (msgspec decodes a ``memoryview`` field in place). The same
    bytes on the wire; for receivers that only read the pixels (``Bus.subscribe(...,
    decode_as=CameraFrameView)``), a 0.9 MB copy less per frame (docs/latency.md)."""

    data: memoryview


class RobotPose(msgspec.Struct, kw_only=True):
    id: RobotId
    x_mm: Mm
    y_mm: Mm
    theta_rad: Rad
    confidence: Fraction = 1.0
    # A robot that the frame did not show is reported missing, never as a stale pose.
    missing: bool = False
    vx_mm_s: MeasuredMmS = 0.0
    vy_mm_s: MeasuredMmS = 0.0
    omega_rad_s: RadS = 0.0


class Goal(msgspec.Struct, kw_only=True):
    x_mm: Mm
    y_mm: Mm
    radius_mm: RadiusMm = 30.0


class Ball(msgspec.Struct, kw_only=True):
    """The orange ball as seen: told from the orange goal by its size (vision config [ball])."""

    x_mm: float
    y_mm: float
    radius_mm: float = 21.5


class Obstacle(msgspec.Struct, kw_only=True):
    """An obstacle as seen: centroid, equivalent radius and outer contour (field mm)."""

    x_mm: Mm
    y_mm: Mm
    radius_mm: RadiusMm
    contour_mm: list[Point] = msgspec.field(default_factory=list)


class FieldPoses(msgspec.Struct, kw_only=True):
    """What vision saw in one frame (key ``field/poses``)."""

    seq: Seq
    stamp_ns: StampNs
    cam: Name = "cam0"
    robots: list[RobotPose] = msgspec.field(default_factory=list)
    goal: Goal | None = None
    obstacles: list[Obstacle] = msgspec.field(default_factory=list)
    mm_per_px: MmPerPx = 0.0
    # Vision's processing time for this frame, so downstream can budget latency.
    process_ns: Count = 0
    valid: bool = True
    # Wall-clock ns at which vision received the frame and published these poses, so the
    # loop's latency splits per hop (docs/latency.md); 0 when not measured.
    vision_in_ns: int = 0
    published_ns: int = 0
    ball: Ball | None = None
    # Where the camera's image ends on the field (its border mapped through its calibration,
    # field mm, in order round the outline; from fusion, its cameras' views joined): fusion
    # trusts a robot less as it nears the edge of a camera's sight, and a planner given no
    # field size takes the field inside it (services/planner/field_walls.py). Empty: not given.
    view_mm: Annotated[list[Point], Meta(max_length=256)] = msgspec.field(default_factory=list)
    # How mm_per_px is known: from a calibration, given (an operator's or the camera's
    # figure; both taken as exact, sigma 0), measured from the robots' patch spacing
    # ("patches": mm_per_px_sigma is its standard error, mm per pixel), or not at all
    # ("none": valid is false).
    scale_source: ScaleSource = ""
    mm_per_px_sigma: MmPerPx = 0.0


class WheelCommand(msgspec.Struct, kw_only=True):
    """Wheel velocity references for one robot (key ``robot/<id>/cmd``)."""

    seq: Seq
    stamp_ns: StampNs
    robot_id: RobotId
    vl_mm_s: WheelMmS
    vr_mm_s: WheelMmS
    ctrl: Ctrl = "drive"
    valid: bool = True
    # Wall-clock ns at which the planner heard the poses this command derives from, and
    # at which it published the command, so the loop's latency splits per hop
    # (docs/latency.md); 0 when not measured (stop commands, older senders).
    poses_in_ns: StampNs = 0
    published_ns: StampNs = 0


class ControllerTrace(msgspec.Struct, kw_only=True):
    """The controller's internal variables for one decision (key ``robot/<id>/trace``).

    The thesis logged these to text files to plot figures 4.15 and 4.16.
    Angles are radians, counter-clockwise positive (the thesis drew clockwise).
    """

    seq: Seq
    stamp_ns: StampNs
    robot_id: RobotId
    variant: Name = ""
    goal_fr: Finite = 0.0
    goal_ftheta: Finite = 0.0
    obs_fr: Finite = 0.0
    obs_ftheta: Finite = 0.0
    goal_dist_mm: NonNegative = 0.0
    obs_dist_mm: Annotated[float, Meta(ge=0.0)] = math.inf   # inf: no obstacle in sight
    theta_dtg_rad: Rad = 0.0
    theta_oa_rad: Rad = 0.0
    weight_oa: Finite = 0.0
    weight_gtr: Finite = 1.0
    theta_ref_rad: Rad = 0.0
    v_mm_s: WheelMmS = 0.0
    vl_mm_s: WheelMmS = 0.0
    vr_mm_s: WheelMmS = 0.0
    obs_point_mm: Point | None = None


class RobotTruth(msgspec.Struct, kw_only=True):
    """Emulator ground truth (key ``robot/<id>/truth``); wheel speeds are measured."""

    seq: Seq
    stamp_ns: StampNs
    robot_id: RobotId
    x_mm: Mm
    y_mm: Mm
    theta_rad: Rad
    vl_mm_s: MeasuredMmS
    vr_mm_s: MeasuredMmS
    # Firmware state, for diagnosis: references it is tracking and its error counters.
    ref_vl_mm_s: WheelMmS = 0.0
    ref_vr_mm_s: WheelMmS = 0.0
    failsafe: bool = False
    running: bool = True
    # The firmware parser's counters: frames accepted, and frames rejected by reason.
    link_frames_ok: Count = 0
    link_rejected: dict[Name, Count] = msgspec.field(default_factory=dict)


class RadioTx(msgspec.Struct, kw_only=True):
    """The bytes a radio put on the air (key ``radio/<link>/tx``)."""

    seq: Seq
    stamp_ns: StampNs
    link: Name
    data: Annotated[bytes, Meta(max_length=4096)]
    # Wall-clock time at which the bytes were written to the serial port.
    sent_ns: StampNs = 0
    robot_ids: list[RobotId] = msgspec.field(default_factory=list)
    # Wall-clock ns at which the radio heard each robot's command in this frame (in the
    # order of robot_ids; 0 for one it made itself), for the per-hop latency; empty when
    # not measured.
    received_ns: list[StampNs] = msgspec.field(default_factory=list)


class LinkStats(msgspec.Struct, kw_only=True):
    """Radio link statistics (key ``radio/<link>/stats``)."""

    seq: Seq
    stamp_ns: StampNs
    link: Name
    bytes_per_s: NonNegative = 0.0
    frames_per_s: NonNegative = 0.0
    frames_sent: Count = 0
    commands_dropped: Count = 0
    port_open: bool = False
    # Frame capture to bytes written on the port, over the stats window.
    latency_ms_p50: Finite = 0.0
    latency_ms_p99: Finite = 0.0


class ParamsChange(msgspec.Struct, kw_only=True):
    """A request to change a service's parameters live (keys ``params/<service>``): the
    thesis's control dialogs. For the planner, ``values`` maps parameter names
    (fieldnav/data/controller.toml) to new values and a ``navigator`` entry switches the
    navigator; for vision, threshold names (fieldnav/data/vision.toml). Sent as a Zenoh
    query; the service replies with a ``ParamsAnswer``."""

    seq: Seq
    stamp_ns: StampNs
    values: dict[Name, bool | int | float | str] = msgspec.field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_finite_values(self.values)


class ParamsAnswer(msgspec.Struct, kw_only=True):
    """A service's reply to a ``ParamsChange``, ``CameraControl`` or ``SerialControl``: applied
    as a whole, or rejected with the reason; ``values`` is what is in force after it."""

    seq: Seq                 # the request's seq
    stamp_ns: StampNs
    service: str
    applied: bool
    reason: str = ""         # why not, naming the parameter, when rejected
    values: dict[str, bool | int | float | str] = msgspec.field(default_factory=dict)   # what is in force now


# A camera source as the operator gives it: "emulated", a device index ("0"), a video
# file's path or a stream URL; a serial port: a device path or a pyserial URL.
SourceText = Annotated[str, Meta(min_length=1, max_length=1024)]
# Serial line speeds pyserial and the usual UARTs take (the radio's link budget is
# checked at the chosen rate by the radio itself).
Baud = Annotated[int, Meta(ge=50, le=4_000_000)]


class CameraControl(msgspec.Struct, kw_only=True):
    """Start, stop or switch one camera (key ``camera/<cam>/control``, a Zenoh query answered
    with a ``ParamsAnswer`` whose values are ``cam``, ``running``, ``source``): the thesis's
    start/stop camera and source choice (3.6.1.2). ``running`` false stops publishing
    frames, true resumes; ``source`` re-opens the capture on another source. Neither
    field: only the state in force is asked for."""

    seq: Seq
    stamp_ns: StampNs
    running: bool | None = None
    source: SourceText | None = None


class SerialControl(msgspec.Struct, kw_only=True):
    """Reopen a radio's serial port with other options (key ``radio/<link>/control``, a
    Zenoh query answered with a ``ParamsAnswer`` whose values are ``link``, ``port``,
    ``baud``, ``open``). A port that cannot be opened is refused and the old one kept.
    Neither field: only the options in force are asked for."""

    seq: Seq
    stamp_ns: StampNs
    port: SourceText | None = None
    baud: Baud | None = None


class HaltRequest(msgspec.Struct, kw_only=True):
    """Operator's stop (key ``control/halt``): ``halt`` true stops the robots and keeps them
    stopped until a request with ``halt`` false resumes them. No ids: every robot."""

    seq: Seq
    stamp_ns: StampNs
    halt: bool = True
    robot_ids: list[RobotId] = msgspec.field(default_factory=list)
    # Also end the program running on the robot (thesis 3.4's control byte): the radio
    # sends the firmware's exit, which it obeys only as a confirmed pair of frames.
    exit_program: bool = False


class GoalRequest(msgspec.Struct, kw_only=True):
    """A new target for one robot (key ``robot/<id>/goal``), set by the console or a script."""

    seq: Seq
    stamp_ns: StampNs
    robot_id: RobotId
    x_mm: Mm
    y_mm: Mm


def _check_finite_values(values: dict) -> None:
    """Parameter values are checked against their own table by the service; here only
    that no number is NaN or infinite (a NaN passes every ``<`` test a service makes)."""
    for name, value in values.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"values.{name}: {value!r} is not a finite number")


class ProcessState(msgspec.Struct, kw_only=True):
    """One child of a launcher, as ``fieldnav status`` shows it."""

    label: str                  # "vision:cam0"
    role: str                   # its role in the topic table
    host: str                   # the topology's host it runs on
    pid: int
    running: bool
    restarts: int = 0
    last_exit_code: int | None = None   # negative: killed by that signal
    last_error: str = ""        # the child's last output line before it last failed
    keys: list[str] = msgspec.field(default_factory=list)   # what it publishes (the topology's topics)


class LauncherStatus(msgspec.Struct, kw_only=True):
    """What one ``fieldnav up`` supervises (key ``up/<host>/status``)."""

    seq: int
    stamp_ns: int
    host: str
    topology: str
    processes: list[ProcessState] = msgspec.field(default_factory=list)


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
