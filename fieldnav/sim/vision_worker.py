"""The camera and vision for the lockstep runner: inline, or pipelined on the other core.

In the live system the camera and vision are their own processes, and the planner
gets frame k's poses a vision delay after frame k was taken. The lockstep runner
keeps that schedule on its simulated clock; when the delay is at least one frame
period (the ``thesis-lab`` and ``ssl`` presets) the poses of frame k are not needed
before frame k+1 is taken, so a worker process can see frame k while the runner
plans, steps the firmware and drives the robot to frame k+1.

The runner draws what moved (Renderer.draw_moving: a few small windows); the worker
composes the frame from them onto its own renderer's static scene (the same scene
and seed make the same one) and runs the same VisionPipeline on the frames in the
same order, so its answers are identical to seeing inline: only the wall time
changes. Frames are composed on one canvas per noise layer (FrameCanvas), so that
a frame restores only the windows the canvas's previous frame drew over.

The worker is forked once per process and serves every run after that (a fork
costs every page either process writes afterwards). Forking is safe only while no
other runtime's threads run in the process (a fork copies no other thread, and a
lock one of them held would stay held in the child); in a process with, say, a
Zenoh session and no worker yet, vision runs inline.
"""
from __future__ import annotations

import atexit
import multiprocessing
import os
import pickle
import select
import signal
import socket
import struct
import time

import cv2
import numpy as np

from fieldnav.core.messages import FieldPoses, decoder, encode
from fieldnav.core.scene import Scene
from fieldnav.services.field_emu.ball import BallState
from fieldnav.services.field_emu.render import CanvasBank, FramePatches, Renderer
from fieldnav.services.vision.config import MarkerConfig, VisionConfig
from fieldnav.services.vision.pipeline import VisionPipeline

RENDERER_CACHE_SIZE = 8    # scenes whose renderer a process keeps
# Each side polls the socket this long before it sleeps on it. A sleeping process
# takes 15-120 µs to wake on this VM (a round trip: 30-250 µs, a fifth of a frame's
# work), a polling one ~1 µs; a run hands over twice a frame. Between polls it yields
# its core: where both sides share one (another program busy on the other core), the
# poller would otherwise hold the core the other side needs to answer.
POLL_BEFORE_SLEEP_S = 0.002
_LENGTH = struct.Struct("<I")            # each message's length in bytes, before it

_decode_poses = decoder(FieldPoses).decode

# Messages to the worker, each one Channel message: a kind byte, then its body.
RUN, FRAME, MOMENT, STOP = b"R", b"F", b"M", b"S"
_FRAME_HEAD = struct.Struct("<qqii")     # stamp_ns, seq, noise layer, number of windows
_WINDOW = struct.Struct("<iiii")         # u0, v0, u1, v1
_MOMENT_HEAD = struct.Struct("<qqdi?")   # stamp_ns, seq, t_s, number of robots, a ball follows
_ROBOT_POSE = struct.Struct("<dddi")     # x_mm, y_mm, theta_rad, robot id
_BALL = struct.Struct("<ddd")            # x_mm, y_mm, radius_mm


def frame_message(patches: FramePatches, stamp_ns: int, seq: int) -> list:
    """A frame for the worker, in parts: its head, the windows' rectangles, then their
    pixels. (Pickled, the arrays cost ~60 µs a frame to send, a tenth of the frame's
    work; this way a few µs.)"""
    parts = [FRAME, _FRAME_HEAD.pack(stamp_ns, seq, patches.layer, len(patches.windows))]
    parts += [_WINDOW.pack(*rect) for rect, _ in patches.windows]
    parts += [np.ascontiguousarray(pixels).data for _, pixels in patches.windows]
    return parts


def read_frame_message(message: bytes | bytearray) -> tuple[FramePatches, int, int]:
    stamp_ns, seq, layer, count = _FRAME_HEAD.unpack_from(message, 1)
    at = 1 + _FRAME_HEAD.size
    rects = [_WINDOW.unpack_from(message, at + k * _WINDOW.size) for k in range(count)]
    at += count * _WINDOW.size
    windows = []
    for u0, v0, u1, v1 in rects:
        size = (v1 - v0) * (u1 - u0) * 3
        windows.append(((u0, v0, u1, v1), np.frombuffer(message, np.uint8, size, at).reshape(v1 - v0, u1 - u0, 3)))
        at += size
    return FramePatches(layer, windows), stamp_ns, seq
def moment_message(robots, t_s: float, ball, stamp_ns: int, seq: int) -> bytes:
    """What the worker needs to draw the frame itself: the instant, the robots' poses
    (objects with x_mm, y_mm, theta_rad, robot_id) and the ball's place, if any."""
    parts = [MOMENT, _MOMENT_HEAD.pack(stamp_ns, seq, t_s, len(robots), ball is not None)]
    parts += [_ROBOT_POSE.pack(r.x_mm, r.y_mm, r.theta_rad, r.robot_id) for r in robots]
    if ball is not None:
        parts.append(_BALL.pack(ball.x_mm, ball.y_mm, ball.radius_mm))
    return b"".join(parts)


def read_moment_message(message: bytes | bytearray) -> tuple[list, float, BallState | None, int, int]:
    stamp_ns, seq, t_s, count, has_ball = _MOMENT_HEAD.unpack_from(message, 1)
    at = 1 + _MOMENT_HEAD.size
    poses = [_ROBOT_POSE.unpack_from(message, at + k * _ROBOT_POSE.size) for k in range(count)]
    ball = None
    if has_ball:
        x_mm, y_mm, radius_mm = _BALL.unpack_from(message, at + count * _ROBOT_POSE.size)
        ball = BallState(x_mm, y_mm, radius_mm=radius_mm)
    return poses, t_s, ball, stamp_ns, seq


_RENDERERS: dict = {}      # what a Renderer draws once, kept across runs of the same scene
_CANVASES: dict[tuple, CanvasBank] = {}    # frame shape → its canvases, kept across runs


def cached_renderer(scene: Scene, marker: MarkerConfig, seed: int) -> Renderer:
    """A Renderer for this scene's static content, camera and seed, built once per process.

    Building one (static background, noise bank) costs as much as ~100 frames; the
    report and ``scenario run all`` run each scene with several variants.
    """
    key = (scene.camera, scene.goal, scene.goal_radius_mm, scene.obstacles, marker, seed)
    renderer = _RENDERERS.pop(key, None) or Renderer(scene, marker, seed=seed)
    _RENDERERS[key] = renderer                     # most recently used last
    while len(_RENDERERS) > RENDERER_CACHE_SIZE:
        _RENDERERS.pop(next(iter(_RENDERERS)))
    return renderer


def fork_is_safe() -> bool:
    """No thread of a foreign runtime (a Zenoh session's, say) is running in this process.

    Threads that name themselves (Zenoh's app-0, net-0, ...) may hold locks at the
    fork; numpy's BLAS workers, which keep the process's own name, are idle and are
    re-created by the child on use.
    """
    try:
        tasks = os.listdir("/proc/self/task")
        names = {open(f"/proc/self/task/{t}/comm").read().strip() for t in tasks}
        with open("/proc/self/comm") as f:
            return names == {f.read().strip()}
    except OSError:
        return False


class Channel:
    """One end of a socket pair that carries whole messages, each after its length.

    multiprocessing's Connection builds a selector for every poll (~12 µs on this VM)
    and reads through a buffer object (~11 µs); a run polls and reads twice a frame on
    each side. Here a poll is one poll(2) on a poller made once, and a message two reads
    into its own buffer.
    """

    def __init__(self, sock: socket.socket) -> None:
        self._sock = sock
        self._poller = select.poll()
        self._poller.register(sock, select.POLLIN)
        self._head = bytearray(_LENGTH.size)
        self.closed = False

    def send(self, *parts) -> None:
        """Sends the parts (bytes-like) as one message."""
        self._sock.sendall(b"".join([_LENGTH.pack(sum(memoryview(p).nbytes for p in parts)), *parts]))

    def ready(self) -> bool:
        """A message (or the end) is waiting to be read."""
        return bool(self._poller.poll(0))

    def recv(self) -> bytearray:
        """The next message, once it has come: polling first, then sleeping. EOFError once
        the other end is gone."""
        deadline = time.perf_counter() + POLL_BEFORE_SLEEP_S
        while not self._poller.poll(0):
            if time.perf_counter() > deadline:
                self._poller.poll()
                break
            os.sched_yield()
        self._read_into(memoryview(self._head))
        message = bytearray(_LENGTH.unpack(self._head)[0])
        self._read_into(memoryview(message))
        return message

    def _read_into(self, view: memoryview) -> None:
        got = 0
        while got < len(view):
            n = self._sock.recv_into(view[got:])
            if n == 0:
                raise EOFError("the other end of the vision channel is closed")
            got += n

    def close(self) -> None:
        self.closed = True
        self._sock.close()


class FrameSeer:
    """One run's vision in this process: composes each frame and sees it."""

    def __init__(self, scene: Scene, seed: int, config: VisionConfig, robot_ids: list[int]) -> None:
        self.renderer = cached_renderer(scene, config.marker, seed)
        self.pipeline = VisionPipeline(config, robot_ids=robot_ids)
        # The robots start where the scene puts them (thesis 3.3.1: "knowing the initial positions
        # of all robots"): the first frame binds each id to its robot, patches or not.
        for start in scene.robots:
            if start.id in robot_ids:
                self.pipeline.tracker.seed(start.id, start.x_mm, start.y_mm, start.theta_rad, stamp_ns=0)
        self.mm_per_px = scene.camera.mm_per_px
        self._shape = (scene.camera.height_px, scene.camera.width_px, 3)
        self._canvases = _CANVASES.setdefault(self._shape, CanvasBank(self._shape))

    def see(self, patches: FramePatches, stamp_ns: int, seq: int) -> FieldPoses:
        image = self.renderer.compose(patches, out=self._canvases)
        return self.pipeline.process(image, stamp_ns=stamp_ns, seq=seq, mm_per_px=self.mm_per_px)

    def draw_and_see(self, robots, t_s: float, ball, stamp_ns: int, seq: int) -> FieldPoses:
        return self.see(self.renderer.draw_moving(robots, t_s, ball), stamp_ns, seq)


class InlineVision:
    """Sees each frame when it is submitted."""

    def __init__(self, scene: Scene, seed: int, config: VisionConfig, robot_ids: list[int]) -> None:
        self._seer = FrameSeer(scene, seed, config, robot_ids)
        self._answers: dict[int, FieldPoses] = {}

    def submit(self, patches: FramePatches, stamp_ns: int, seq: int) -> int:
        self._answers[seq] = self._seer.see(patches, stamp_ns, seq)
        return seq

    def submit_moment(self, robots, t_s: float, ball, stamp_ns: int, seq: int) -> int:
        self._answers[seq] = self._seer.draw_and_see(robots, t_s, ball, stamp_ns, seq)
        return seq

    def result(self, ticket: int) -> FieldPoses:
        return self._answers.pop(ticket)

    def close(self) -> None:
        self._answers.clear()


def _serve(conn: Channel, runner_end: Channel) -> None:
    """The worker: RUN (scene, seed, config, robot_ids) starts a run; FRAME composes
    and sees a frame; STOP ends."""
    runner_end.close()   # the fork's copy of it: with it open, the runner's exit would go unseen
    # Ctrl-C reaches the whole process group: the runner decides when the worker ends
    # (it drains the run and stops it at exit), so the worker does not die mid-answer.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    seer = None
    try:
        while True:
            message = conn.recv()
            kind = message[:1]
            if kind == FRAME:
                conn.send(encode(seer.see(*read_frame_message(message))))
            elif kind == MOMENT:
                conn.send(encode(seer.draw_and_see(*read_moment_message(message))))
            elif kind == RUN:
                seer = FrameSeer(*pickle.loads(message[1:]))
            else:
                break
    except (EOFError, BrokenPipeError):
        pass  # the runner is gone (ended or killed): so is the reason to see
    finally:
        conn.close()


class VisionWorker:
    """A forked process that composes and sees frames, kept for the runs that follow.

    Forking costs more than the fork: afterwards every page either process writes is
    copied first (some 6000 pages, 20 MiB, in the demo scene's run: 15 % of the run's
    time). So one worker serves every run of the process; a run starts it on a fresh
    pipeline. Colour tables it maps from the disk cache (colour_classes.py), as any process does.
    """

    def __init__(self) -> None:
        context = multiprocessing.get_context("fork")
        runner_end, worker_end = (Channel(sock) for sock in socket.socketpair())
        self.conn = runner_end
        self._process = context.Process(target=_serve, name="lockstep-vision", daemon=True,
                                        args=(worker_end, runner_end))
        self._process.start()
        worker_end.close()

    def alive(self) -> bool:
        return self._process.is_alive() and not self.conn.closed

    def close(self) -> None:
        try:
            self.conn.send(STOP)
        except OSError:
            pass
        self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self.conn.close()


_shared: VisionWorker | None = None


def shared_worker() -> VisionWorker | None:
    """This process's vision worker; forked on first use, if forking is safe here (None if not)."""
    global _shared
    if _shared is not None and not _shared.alive():
        stop_shared_worker()
    if _shared is None and fork_is_safe():
        _shared = VisionWorker()
    return _shared


def stop_shared_worker() -> None:
    global _shared
    if _shared is not None:
        worker, _shared = _shared, None
        worker.close()


atexit.register(stop_shared_worker)


class ParallelVision:
    """One run's vision on the shared worker; result() waits for a frame's poses when they are due.

    A frame given as a moment is drawn by whichever side has the time: by the worker
    when its last answer was waiting for the runner (the runner is the slower side),
    by the runner when the runner had to wait for it. Both sides' renderers are of
    the same scene and seed, so the frame is the same either way; only who spends the
    drawing's ~0.1-0.3 ms changes, and the two sides' work per frame evens out.
    """

    def __init__(self, worker: VisionWorker, scene: Scene, seed: int, config: VisionConfig,
                 robot_ids: list[int]) -> None:
        self._worker = worker
        self._conn = worker.conn
        self._conn.send(RUN, pickle.dumps((scene, seed, config, list(robot_ids))))
        self._renderer = cached_renderer(scene, config.marker, seed)   # for the frames drawn here
        self._sent: list[int] = []                 # tickets whose answers are not read yet, oldest first
        self._answers: dict[int, FieldPoses] = {}
        self._next_ticket = 0
        self._worker_draws = True

    def submit(self, patches: FramePatches, stamp_ns: int, seq: int) -> int:
        """Hands a frame (what moved in it) to the worker."""
        self._conn.send(*frame_message(patches, stamp_ns, seq))
        return self._ticket()

    def submit_moment(self, robots, t_s: float, ball, stamp_ns: int, seq: int) -> int:
        """Hands the frame of this instant to the worker: drawn here or there (see the class)."""
        if self._worker_draws:
            self._conn.send(moment_message(robots, t_s, ball, stamp_ns, seq))
            return self._ticket()
        return self.submit(self._renderer.draw_moving(robots, t_s, ball), stamp_ns, seq)

    def _ticket(self) -> int:
        ticket, self._next_ticket = self._next_ticket, self._next_ticket + 1
        self._sent.append(ticket)
        return ticket

    def _read_oldest(self) -> None:
        ticket = self._sent.pop(0)
        self._worker_draws = self._conn.ready()
        self._answers[ticket] = _decode_poses(self._conn.recv())

    def result(self, ticket: int) -> FieldPoses:
        while ticket not in self._answers:
            self._read_oldest()
        return self._answers.pop(ticket)

    def close(self) -> None:
        """Ends the run: reads the answers still coming, so the worker is ready for the next
        run; a worker that cannot answer (an interrupted or failed run) is stopped."""
        try:
            while self._sent:
                self._read_oldest()
        except (OSError, EOFError):
            if self._worker is _shared:
                stop_shared_worker()
        self._answers.clear()


def make_vision(scene: Scene, seed: int, config: VisionConfig, robot_ids: list[int],
                pipelined: bool) -> InlineVision | ParallelVision:
    """Vision for one run of a scene (whose camera carries the preset's noise);
    pipelined only where asked for and where a worker exists or forking is safe.

    Pipelining sets OpenCV to one thread in this process: the runner's parallelism is
    the second process, and OpenCV's own worker threads would not survive a fork (the
    child would wait for them for ever).
    """
    if pipelined:
        cv2.setNumThreads(1)   # also stops the pool threads OpenCV may have started
        worker = shared_worker()
        if worker is not None:
            return ParallelVision(worker, scene, seed, config, robot_ids)
    return InlineVision(scene, seed, config, robot_ids)
