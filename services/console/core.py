"""The console's bus side: what it hears, what it draws, what it sends.

Everything here runs on Zenoh's threads or the console's own render thread, never on
the web server's event loop: callbacks only store the newest message under a lock,
and the render thread hands finished JPEGs to the loop through the ``on_frame``
callback the web side gives (which uses ``loop.call_soon_threadsafe``).

Which processes are alive comes from the liveliness tokens (liveness.py); the cameras'
and radios' state (running, source, port, baud) from their answers to an empty
control query, asked every CONTROL_POLL_S on the wildcard keys, and to each change.

Camera frames are heavy (640x480x3 bytes at 10 fps); the console subscribes to them
only while a page is watching, so a console nobody looks at costs the loop almost
nothing (``fieldnav bench console`` measures both).
"""
from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Callable

import cv2
import numpy as np
import zenoh

from fieldnav.core import control
from fieldnav.core.bus import Bus, BusOptions
from fieldnav.core.keys import ALIVE
from fieldnav.core.messages import (CameraFrame, ControllerTrace, FieldPoses, LauncherStatus, LinkStats, ParamsAnswer,
                                    RadioTx, RobotTruth, WheelCommand, decoder)
from fieldnav.runfolder.annotate import draw_controller_overlay
from fieldnav.runfolder.field_to_image import FieldToImage
from fieldnav.services.console.liveness import ProcessBoard
from fieldnav.services.vision.colour_classes import channel_tables, classify_by_hsv
from fieldnav.services.vision.config import COLOUR_CLASSES, ColourThreshold, load_vision_config

log = logging.getLogger("fieldnav.console")

JPEG_QUALITY = 75             # ~25 kB a 640x480 frame: 10 fps is 250 kB/s per page
PREVIEW_JPEG_QUALITY = 70
RENDER_WAIT_S = 0.2           # the render thread checks for a stop this often
LATENCY_WINDOW = 50           # capture->serial samples averaged per robot (5 s at 10 Hz)
PARAMS_TIMEOUT_S = 2.0
# A camera switching to a stream waits for it to answer (the camera service gives up
# after its STREAM_OPEN_TIMEOUT_MS, 5 s); a serial port opens at once or not at all.
CAMERA_TIMEOUT_S = 8.0
SERIAL_TIMEOUT_S = 2.0
CONTROL_POLL_S = 1.0          # cameras' and radios' state (running, source, port, baud) asked this often
POLL_TIMEOUT_S = 1.0
STATE_FRESH_S = 3.0           # a camera or radio that last answered longer ago is shown as unknown
HALT_REPEAT_S = 1.0           # a held halt is sent again this often

# False colours of the segmentation preview, BGR, by class (vision.toml's paint, brighter).
CLASS_BGR = {"rear_patch": (60, 220, 60), "front_patch": (255, 140, 40), "goal": (0, 160, 255),
             "obstacle": (60, 60, 255)}
UNCLASSIFIED_BGR = (40, 40, 40)
_frame_decoder = decoder(CameraFrame)

@dataclass
class RobotView:
    """The newest of everything about one robot."""

    cmd: WheelCommand | None = None
    trace: ControllerTrace | None = None
    truth: RobotTruth | None = None
    link: str = ""
    latency_ms: deque = field(default_factory=lambda: deque(maxlen=LATENCY_WINDOW))
    halted: bool = False       # as the console asked (planner and radio keep their own)


def thresholds_from_values(values: dict) -> dict[str, dict[str, int]]:
    """Vision's answer values (``<class>.<field>``, possibly under ``threshold.``) as
    {class: {hue_min, hue_max, sat_min, val_min}}, over the packaged defaults."""
    config = load_vision_config()
    out = {name: {f: getattr(getattr(config, name), f) for f in ("hue_min", "hue_max", "sat_min", "val_min")}
           for name in COLOUR_CLASSES}
    for key, value in values.items():
        parts = key.split(".")
        if len(parts) >= 2 and parts[-2] in out and parts[-1] in out[parts[-2]]:
            try:
                out[parts[-2]][parts[-1]] = int(value)
            except (TypeError, ValueError):
                pass
    return out


def segmentation_image(bgr: np.ndarray, thresholds: dict[str, dict[str, int]]) -> np.ndarray:
    """The frame through vision's colour classes (colour_classes.py), one false colour a class."""
    names = list(thresholds)
    classes = tuple(ColourThreshold(**thresholds[n]) for n in names)
    bits = classify_by_hsv(bgr, channel_tables(classes))
    out = np.empty_like(bgr)
    out[:] = UNCLASSIFIED_BGR
    for k, name in enumerate(names):
        out[(bits & (1 << k)) != 0] = CLASS_BGR.get(name, (255, 255, 255))
    return out


def decode_frame(frame: CameraFrame) -> np.ndarray | None:
    if frame.encoding != "bgr8" or len(frame.data) != frame.width * frame.height * 3:
        return None
    return np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)


class ConsoleCore:
    def __init__(self, options: BusOptions, *, sensor_range_mm: float, sensor_half_angle_rad: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.bus = Bus("console", options)
        self.clock = clock
        self.sensor_range_mm = sensor_range_mm
        self.sensor_half_angle_rad = sensor_half_angle_rad
        self._lock = threading.Lock()
        self.robots: dict[int, RobotView] = {}
        self.poses: FieldPoses | None = None
        self.stats: dict[str, LinkStats] = {}
        self.frames: dict[str, CameraFrame] = {}
        self.cams: dict[str, float] = {}           # camera -> last frame seen (monotonic)
        # Processes from the liveliness tokens; cameras' and radios' state from their answers.
        self.board = ProcessBoard(self.bus.keys.namespace)
        self.cameras: dict[str, AnsweredState] = {}
        self.radios: dict[str, AnsweredState] = {}
        self.bus_reachable = False
        self._liveliness = None
        self._poll_thread: threading.Thread | None = None
        self.frame_event = threading.Event()
        self._frame_sub = None
        self._stop = threading.Event()
        self._render_thread: threading.Thread | None = None
        # Set by the web side; called from the render thread.
        self.on_frame: Callable[[str, bytes], None] = lambda cam, jpeg: None
        self.on_preview: Callable[[str, bytes], None] = lambda cam, jpeg: None
        self.on_annotated: Callable[[str, np.ndarray, CameraFrame], None] = lambda cam, image, frame: None
        # Called from Zenoh's threads, for the capture (the variable log, the motion history).
        self.on_poses_hook: Callable[[FieldPoses], None] = lambda poses: None
        self.on_trace_hook: Callable[[ControllerTrace], None] = lambda trace: None
        self.preview_thresholds: dict[str, dict[str, int]] | None = None
        # The halts this console holds, repeated every HALT_REPEAT_S (control.py: a halt is a
        # sample, so a planner or radio that restarts learns of it only from a repeat).
        self._held_all = False
        self._held: set[int] = set()
        self._repeat_thread: threading.Thread | None = None
        self.streaming = False

    # -- lifecycle ----------------------------------------------------------------

    def open(self) -> "ConsoleCore":
        self.bus.__enter__()
        keys = self.bus.keys
        self.bus.subscribe(keys.poses(), self._on_poses)
        self.bus.subscribe(keys.cmd("*"), self._on_cmd)
        self.bus.subscribe(keys.trace("*"), self._on_trace)
        self.bus.subscribe(keys.truth("*"), self._on_truth)
        self.bus.subscribe(keys.radio_stats("*"), self._on_stats)
        self.bus.subscribe(keys.radio_tx("*"), self._on_tx)
        self.bus.subscribe(keys.of("up_status", host="*"), self._on_launcher)
        self.board.own_key = self.bus.alive_key
        alive = f"{keys.namespace}/{ALIVE}/**" if keys.namespace else f"{ALIVE}/**"
        # history: the tokens declared before this console came, then every change.
        self._liveliness = self.bus.session.liveliness().declare_subscriber(alive, self._on_token, history=True)
        self.bus_reachable = self._reachable()
        self._poll_thread = threading.Thread(target=self._poll_controls, name="console-poll", daemon=True)
        self._poll_thread.start()
        self._render_thread = threading.Thread(target=self._render_loop, name="console-render", daemon=True)
        self._render_thread.start()
        self._repeat_thread = threading.Thread(target=self._repeat_halts, name="console-halts", daemon=True)
        self._repeat_thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self.frame_event.set()
        for thread in (self._render_thread, self._repeat_thread, self._poll_thread):
            if thread is not None:
                thread.join(timeout=2.0)
        self.set_streaming(False)
        if self._liveliness is not None:
            try:
                self._liveliness.undeclare()
            except Exception:   # the session may already be closing
                pass
            self._liveliness = None
        self.bus.close()

    def set_streaming(self, on: bool) -> None:
        """Subscribe to camera frames only while someone watches them."""
        with self._lock:
            if on and self._frame_sub is None and not self._stop.is_set():
                key = self.bus.keys.frame("*")
                self._frame_sub = self.bus.session.declare_subscriber(key, self._on_frame_sample)
            elif not on and self._frame_sub is not None:
                try:
                    self._frame_sub.undeclare()
                except Exception:   # session already closing
                    pass
                self._frame_sub = None
            self.streaming = on

    # -- Zenoh callbacks (Zenoh's threads: store and return) -----------------------

    def _on_token(self, sample) -> None:
        with self._lock:
            self.board.token(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT, self.clock())

    def _on_launcher(self, key: str, status: LauncherStatus) -> None:
        with self._lock:
            self.board.launcher(status, self.clock())

    def _robot(self, rid: int) -> RobotView:
        view = self.robots.get(rid)
        if view is None:
            view = self.robots[rid] = RobotView()
        return view

    def _on_poses(self, key: str, poses: FieldPoses) -> None:
        with self._lock:
            self.poses = poses
        self.on_poses_hook(poses)

    def _on_cmd(self, key: str, cmd: WheelCommand) -> None:
        with self._lock:
            self._robot(cmd.robot_id).cmd = cmd

    def _on_trace(self, key: str, trace: ControllerTrace) -> None:
        with self._lock:
            self._robot(trace.robot_id).trace = trace
        self.on_trace_hook(trace)

    def _on_truth(self, key: str, truth: RobotTruth) -> None:
        with self._lock:
            self._robot(truth.robot_id).truth = truth

    def _on_stats(self, key: str, stats: LinkStats) -> None:
        with self._lock:
            self.stats[stats.link] = stats

    def _on_tx(self, key: str, tx: RadioTx) -> None:
        if not tx.sent_ns or not tx.stamp_ns:
            return
        latency_ms = (tx.sent_ns - tx.stamp_ns) / 1e6
        with self._lock:
            for rid in tx.robot_ids:
                view = self._robot(rid)
                view.link = tx.link
                view.latency_ms.append(latency_ms)

    def _on_frame_sample(self, sample) -> None:
        try:
            frame = _frame_decoder.decode(sample.payload.to_bytes())
        except Exception as exc:  # a bad frame must not end the subscription
            self.bus.drops.drop(str(sample.key_expr), f"undecodable CameraFrame: {exc}")
            return
        with self._lock:
            self.frames[frame.cam] = frame
            self.cams[frame.cam] = self.clock()
        self.frame_event.set()

    # -- the render thread --------------------------------------------------------

    def annotate(self, frame: CameraFrame) -> np.ndarray | None:
        """A copy of the frame with figure 3.17's overlay for every robot seen in it."""
        raw = decode_frame(frame)
        if raw is None:
            return None
        image = raw.copy()
        with self._lock:
            poses = self.poses
            traces = {rid: v.trace for rid, v in self.robots.items()}
        mm_per_px = frame.mm_per_px or (poses.mm_per_px if poses else 0.0)
        if not mm_per_px > 0:
            return image   # a real camera before calibration: no mapping to draw with
        mapping = FieldToImage(frame.width, frame.height, mm_per_px)
        for pose in (poses.robots if poses else []):
            seen = None if pose.missing else (pose.x_mm, pose.y_mm, pose.theta_rad)
            draw_controller_overlay(image, mapping, seen, traces.get(pose.id),
                                    sensor_range_mm=self.sensor_range_mm,
                                    sensor_half_angle_rad=self.sensor_half_angle_rad)
        return image

    def _render_loop(self) -> None:
        done: dict[str, int] = {}
        while not self._stop.is_set():
            if not self.frame_event.wait(RENDER_WAIT_S):
                continue
            self.frame_event.clear()
            with self._lock:
                fresh = [f for cam, f in self.frames.items() if done.get(cam) != f.seq]
            for frame in fresh:
                done[frame.cam] = frame.seq
                try:
                    self._render_one(frame)
                except Exception:   # one bad frame must not stop the live view
                    log.exception("rendering a frame of %s failed", frame.cam)

    def _render_one(self, frame: CameraFrame) -> None:
        image = self.annotate(frame)
        if image is None:
            return
        self.on_annotated(frame.cam, image, frame)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            self.on_frame(frame.cam, jpeg.tobytes())
        thresholds = self.preview_thresholds
        if thresholds is not None:
            raw = decode_frame(frame)
            ok, jpeg = cv2.imencode(".jpg", segmentation_image(raw, thresholds),
                                    [cv2.IMWRITE_JPEG_QUALITY, PREVIEW_JPEG_QUALITY])
            if ok:
                self.on_preview(frame.cam, jpeg.tobytes())

    # -- what the page shows ------------------------------------------------------

    def raw_frame(self, cam: str | None = None) -> CameraFrame | None:
        with self._lock:
            if cam and cam in self.frames:
                return self.frames[cam]
            return next(iter(self.frames.values()), None)

    def snapshot(self) -> dict:
        """The state the page draws, as plain JSON-able data."""
        now = self.clock()
        with self._lock:
            poses = self.poses
            robots = {}
            for rid, v in sorted(self.robots.items()):
                lat = list(v.latency_ms)
                robots[str(rid)] = {
                    "id": rid, "link": v.link, "halted": v.halted,
                    "mode": v.cmd.ctrl if v.cmd else None,
                    "cmd": {"vl": v.cmd.vl_mm_s, "vr": v.cmd.vr_mm_s} if v.cmd else None,
                    "truth": ({"vl": v.truth.vl_mm_s, "vr": v.truth.vr_mm_s, "x": v.truth.x_mm, "y": v.truth.y_mm,
                               "theta": v.truth.theta_rad, "failsafe": v.truth.failsafe,
                               "running": v.truth.running, "frames_ok": v.truth.link_frames_ok,
                               "rejected": v.truth.link_rejected} if v.truth else None),
                    "trace": ({f: _finite(getattr(v.trace, f)) for f in _TRACE_NUMBERS} | {"variant": v.trace.variant}
                              if v.trace else None),
                    "latency_ms": {"median": float(np.median(lat)), "max": max(lat)} if lat else None,
                }
            stats = {name: {f: getattr(s, f) for f in s.__struct_fields__} for name, s in self.stats.items()}
            cameras = {cam: st.values | {"last_frame_s": _age(now, self.cams.get(cam))}
                       for cam, st in self.cameras.items() if now - st.heard_at < STATE_FRESH_S}
            radios = {link: st.values for link, st in self.radios.items() if now - st.heard_at < STATE_FRESH_S}
            cams = sorted(set(self.cams) | set(cameras))
            cam_info = {cam: {"width": f.width, "height": f.height, "mm_per_px": f.mm_per_px}
                        for cam, f in self.frames.items()}
            processes = self.board.snapshot(now)
        field_map = None
        if poses is not None:
            field_map = {
                "robots": [{"id": p.id, "x": p.x_mm, "y": p.y_mm, "theta": p.theta_rad, "missing": p.missing}
                           for p in poses.robots],
                "goal": {"x": poses.goal.x_mm, "y": poses.goal.y_mm, "r": poses.goal.radius_mm} if poses.goal else None,
                "obstacles": [{"x": o.x_mm, "y": o.y_mm, "r": o.radius_mm,
                               "contour": o.contour_mm[::max(1, len(o.contour_mm) // 40)]} for o in poses.obstacles],
                "seq": poses.seq,
            }
        return {"robots": robots, "links": stats, "cams": cams, "cam_info": cam_info, "processes": processes,
                "cameras": cameras, "radios": radios, "field": field_map,
                "mm_per_px": poses.mm_per_px if poses else 0.0, "bus": self.bus_reachable, "streaming": self.streaming}

    # -- what the operator sends (control.py, the control plane's client) ----------

    def halt(self, halt: bool, robot_ids: list[int] = (), exit_program: bool = False) -> None:
        control.send_halt(self.bus, self.bus.keys.halt(), halt=halt, robot_ids=robot_ids, exit_program=exit_program)
        with self._lock:
            targets = list(robot_ids) or list(self.robots)
            for rid in targets:
                self._robot(rid).halted = halt
            if not robot_ids:
                self._held_all, self._held = halt, set()
            elif halt:
                self._held |= set(robot_ids)
            else:
                if self._held_all:   # resuming some of all: hold the others by id
                    self._held_all, self._held = False, set(self.robots)
                self._held -= set(robot_ids)

    def _repeat_halts(self) -> None:
        while not self._stop.wait(HALT_REPEAT_S):
            with self._lock:
                held_all, held = self._held_all, sorted(self._held)
            try:
                if held_all:
                    control.send_halt(self.bus, self.bus.keys.halt(), halt=True)
                elif held:
                    control.send_halt(self.bus, self.bus.keys.halt(), halt=True, robot_ids=held)
            except Exception:   # the session is closing
                log.debug("repeating a halt failed", exc_info=True)

    def goal(self, robot_id: int, x_mm: float, y_mm: float) -> None:
        control.send_goal(self.bus, self.bus.keys.goal(robot_id), robot_id, x_mm, y_mm)

    def ask(self, service: str, values: dict) -> ParamsAnswer | None:
        """Blocks up to PARAMS_TIMEOUT_S: the web side calls it on a worker thread."""
        key = self.bus.keys.params() if service == "planner" else self.bus.keys.vision_params()
        return control.ask_params(self.bus, key, values, timeout_s=PARAMS_TIMEOUT_S)

    def camera(self, cam: str, running: bool | None = None, source: str | None = None) -> ParamsAnswer | None:
        """Start, stop or switch one camera (blocks up to CAMERA_TIMEOUT_S: call it off the loop)."""
        answer = control.ask(self.bus, self.bus.keys.camera_control(cam), control.camera_control(running, source),
                             timeout_s=CAMERA_TIMEOUT_S)
        if answer is not None:
            with self._lock:
                self.cameras[cam] = newest_state(self.cameras.get(cam), answer, self.clock())
        return answer

    def radio(self, link: str, port: str | None = None, baud: int | None = None) -> ParamsAnswer | None:
        """New serial options for one radio (blocks up to SERIAL_TIMEOUT_S)."""
        answer = control.ask(self.bus, self.bus.keys.radio_control(link), control.serial_control(port, baud),
                             timeout_s=SERIAL_TIMEOUT_S)
        if answer is not None:
            with self._lock:
                self.radios[link] = newest_state(self.radios.get(link), answer, self.clock())
        return answer

    def _reachable(self) -> bool:
        """Whether this session reaches a router or a peer: the rest of the system, if any."""
        info = self.bus.session.info
        return bool(info.routers_zid() or info.peers_zid())

    def _poll_controls(self) -> None:
        """Every camera's and radio's state, asked on the wildcard keys; the bus's reachability."""
        keys = self.bus.keys
        while not self._stop.is_set():
            try:
                self.bus_reachable = self._reachable()
                cameras = control.ask_all(self.bus, keys.camera_control("*"), control.camera_control(),
                                          timeout_s=POLL_TIMEOUT_S)
                radios = control.ask_all(self.bus, keys.radio_control("*"), control.serial_control(),
                                         timeout_s=POLL_TIMEOUT_S)
            except Exception:   # the session is closing, or the router is gone for a moment
                log.debug("polling the cameras and radios failed", exc_info=True)
                self.bus_reachable = False
            else:
                now = self.clock()
                with self._lock:
                    for answer in cameras:
                        if isinstance(cam := answer.values.get("cam"), str):
                            self.cameras[cam] = newest_state(self.cameras.get(cam), answer, now)
                    for answer in radios:
                        if isinstance(link := answer.values.get("link"), str):
                            self.radios[link] = newest_state(self.radios.get(link), answer, now)
            self._stop.wait(CONTROL_POLL_S)


@dataclass(frozen=True)
class AnsweredState:
    """A camera's or radio's state as its service last said it."""

    heard_at: float     # console clock, s: when the console last heard from the service
    stamp_ns: int       # the service's stamp on the answer these values come from
    values: dict        # what is in force, with the answering service's name


def newest_state(held: AnsweredState | None, answer: ParamsAnswer, now: float) -> AnsweredState:
    """The state after an answer arrives. The poll's query and an operator's change run
    at once, so an answer the service gave before a change can arrive after it: the
    service's own stamps order them, and an older answer only says the service is there."""
    if held is not None and answer.stamp_ns < held.stamp_ns:
        return replace(held, heard_at=now)
    return AnsweredState(now, answer.stamp_ns, dict(answer.values) | {"service": answer.service})


_TRACE_NUMBERS = tuple(f for f in ControllerTrace.__struct_fields__ if f not in ("seq", "stamp_ns", "robot_id", "variant", "obs_point_mm"))


def _age(now: float, then: float | None) -> float | None:
    return None if then is None else round(now - then, 2)


def _finite(value):
    return value if isinstance(value, (int, float)) and math.isfinite(value) else None

