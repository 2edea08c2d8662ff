"""Vision for the lockstep runner: inline, or pipelined on the other core.

In the live system vision is its own process, and the planner gets frame k's poses a
vision delay after frame k was taken. The lockstep runner keeps that schedule on its
simulated clock; when the delay is at least one frame period (the ``thesis`` and
``ssl`` presets) the poses of frame k are not needed before frame k+1 is rendered, so
a worker process can see frame k while the main process renders the next frame and
steps the firmware. Frames go through an anonymous shared mapping that the fork
inherits, drawn there directly by the renderer, poses come back msgpack encoded.
Each slot remembers which static background (noise layer) it holds, and a frame
goes to a free slot that holds its own layer, so the renderer restores only the
windows the slot's last frame drew over. The worker runs the same VisionPipeline on
the same frames in the same order, so its answers are identical to seeing inline:
only the wall time changes.

The worker is forked once per process and serves every run after that (a fork
costs every page either process writes afterwards). Forking is safe only while no
other runtime's threads run in the process (a fork copies no other thread, and a
lock one of them held would stay held in the child); in a process with, say, a
Zenoh session and no worker yet, vision runs inline.
"""
from __future__ import annotations

import atexit
import mmap
import multiprocessing
import os
import time

import cv2
import numpy as np

from fieldnav.messages import FieldPoses, decoder, encode
from fieldnav.services.field_emu.render import FrameCanvas, Renderer
from fieldnav.services.vision.config import VisionConfig
from fieldnav.services.vision.pipeline import VisionPipeline

# Shared frame buffers: two per noise layer of the renderer's bank (8), so that a
# frame nearly always finds a free one holding its layer. Anonymous pages are
# committed only when first drawn on.
FRAME_SLOTS = 16

# Each side polls the pipe this long before it sleeps on it. A sleeping process
# takes 15-120 µs to wake on this VM (a round trip through the pipe: 30-250 µs, a
# fifth of a frame's work), a polling one ~1 µs; a run hands over twice a frame.
POLL_BEFORE_SLEEP_S = 0.002

_decode_poses = decoder(FieldPoses).decode


def _when_readable(conn) -> None:
    """Returns once conn has data (or is closed): polling first, then sleeping."""
    deadline = time.perf_counter() + POLL_BEFORE_SLEEP_S
    while not conn.poll():
        if time.perf_counter() > deadline:
            conn.poll(None)
            return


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


class InlineVision:
    """Sees each frame when it is submitted."""

    def __init__(self, config: VisionConfig, robot_ids: list[int], mm_per_px: float, shape: tuple) -> None:
        self.pipeline = VisionPipeline(config, robot_ids=robot_ids)
        self.mm_per_px = mm_per_px
        self._canvas = FrameCanvas(np.empty(shape, np.uint8))   # seen before the next frame is drawn
        self._answers: dict[int, FieldPoses] = {}

    def canvas(self, renderer: Renderer, layer: int) -> FrameCanvas:
        return self._canvas

    def submit(self, image: np.ndarray, stamp_ns: int, seq: int) -> int:
        self._answers[seq] = self.pipeline.process(image, stamp_ns=stamp_ns, seq=seq, mm_per_px=self.mm_per_px)
        return seq

    def result(self, ticket: int) -> FieldPoses:
        return self._answers.pop(ticket)

    def close(self) -> None:
        self._answers.clear()


def _serve(conn, slots: np.ndarray) -> None:
    """The worker: ("run", config, robot_ids, mm_per_px) starts a run with a fresh
    pipeline; (slot, stamp_ns, seq) sees the frame in that slot; None ends."""
    cv2.setNumThreads(1)
    pipeline, mm_per_px = None, 0.0
    try:
        while _when_readable(conn) or (job := conn.recv()) is not None:
            if job[0] == "run":
                _, config, robot_ids, mm_per_px = job
                pipeline = VisionPipeline(config, robot_ids=robot_ids)
                continue
            slot, stamp_ns, seq = job
            conn.send_bytes(encode(pipeline.process(slots[slot], stamp_ns=stamp_ns, seq=seq, mm_per_px=mm_per_px)))
    except (EOFError, BrokenPipeError):
        pass  # the runner is gone (ended or killed): so is the reason to see
    finally:
        conn.close()


class VisionWorker:
    """A forked vision process and its shared frame slots, kept for the runs that follow.

    Forking costs more than the fork: afterwards every page either process writes is
    copied first (some 6000 pages, 20 MiB, in the demo scene's run: 15 % of the run's
    time). So one worker serves every run of the process; a run starts it on a fresh
    pipeline. Colour tables the runner built before the fork come with it.
    """

    def __init__(self, shape: tuple) -> None:
        self.shape = tuple(shape)
        context = multiprocessing.get_context("fork")
        self._memory = mmap.mmap(-1, FRAME_SLOTS * int(np.prod(self.shape)))   # MAP_SHARED | MAP_ANONYMOUS
        self.slots = np.ndarray((FRAME_SLOTS, *self.shape), dtype=np.uint8, buffer=self._memory)
        self.canvases = [FrameCanvas(self.slots[k]) for k in range(FRAME_SLOTS)]
        self.conn, child = context.Pipe()
        self._process = context.Process(target=_serve, name="lockstep-vision", daemon=True,
                                        args=(child, self.slots))
        self._process.start()
        child.close()

    def alive(self) -> bool:
        return self._process.is_alive() and not self.conn.closed

    def close(self) -> None:
        try:
            self.conn.send(None)
        except OSError:
            pass
        self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self.conn.close()
        del self.slots, self.canvases
        self._memory.close()


_shared: VisionWorker | None = None


def shared_worker(shape: tuple) -> VisionWorker | None:
    """This process's vision worker for frames of this shape; forked on first use, if
    forking is safe here (None if not)."""
    global _shared
    if _shared is not None and (_shared.shape != tuple(shape) or not _shared.alive()):
        stop_shared_worker()
    if _shared is None and fork_is_safe():
        _shared = VisionWorker(shape)
    return _shared


def stop_shared_worker() -> None:
    global _shared
    if _shared is not None:
        worker, _shared = _shared, None
        worker.close()


atexit.register(stop_shared_worker)


class ParallelVision:
    """One run's vision on the shared worker; result() waits for a frame's poses when they are due."""

    def __init__(self, worker: VisionWorker, config: VisionConfig, robot_ids: list[int], mm_per_px: float) -> None:
        self._worker = worker
        self._conn = worker.conn
        self._slots, self._canvases = worker.slots, worker.canvases
        self._conn.send(("run", config, list(robot_ids), mm_per_px))
        self._sent: list[tuple[int, int]] = []     # (ticket, slot) whose answers are not read yet, oldest first
        self._answers: dict[int, FieldPoses] = {}
        self._next_ticket = 0
        self._next_slot: int | None = None   # the slot canvas() gave out, for submit()

    def canvas(self, renderer: Renderer, layer: int) -> FrameCanvas:
        """Where to draw the next frame: a free shared-memory slot, one that holds this
        renderer's background with this noise layer if there is one, so it needs no copy."""
        self._next_slot = self._free_slot(renderer, layer)
        return self._canvases[self._next_slot]

    def _free_slot(self, renderer: Renderer | None, layer: int) -> int:
        while len(self._sent) >= FRAME_SLOTS:      # every slot in use: its oldest frame must be done first
            self._read_oldest()
        busy = {slot for _, slot in self._sent}
        free = [k for k in range(FRAME_SLOTS) if k not in busy]
        return next((k for k in free if self._canvases[k].holds(renderer, layer)),
                    next((k for k in free if self._canvases[k].renderer is None), free[0]))

    def submit(self, image: np.ndarray, stamp_ns: int, seq: int) -> int:
        """Hands a frame to the worker: one drawn on canvas(), or any other (copied in)."""
        slot = self._next_slot if self._next_slot is not None else self._free_slot(None, -1)
        self._next_slot = None
        if not np.shares_memory(image, self._slots[slot]):
            self._slots[slot][...] = image
            self._canvases[slot].renderer = None   # holds no known background any more
        ticket, self._next_ticket = self._next_ticket, self._next_ticket + 1
        self._conn.send((slot, stamp_ns, seq))
        self._sent.append((ticket, slot))
        return ticket

    def _read_oldest(self) -> None:
        ticket, _ = self._sent.pop(0)
        _when_readable(self._conn)
        self._answers[ticket] = _decode_poses(self._conn.recv_bytes())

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


def make_vision(config: VisionConfig, robot_ids: list[int], mm_per_px: float, shape: tuple,
                pipelined: bool) -> InlineVision | ParallelVision:
    """Vision for one run; pipelined only where asked for and where a worker exists or
    forking is safe.

    Pipelining sets OpenCV to one thread in this process: the runner's parallelism is
    the second process, and OpenCV's own worker threads would not survive a fork (the
    child would wait for them for ever).
    """
    if pipelined:
        cv2.setNumThreads(1)   # also stops the pool threads OpenCV may have started
        VisionPipeline(config, robot_ids=robot_ids)   # builds its colour table before a fork, for the worker
        worker = shared_worker(shape)
        if worker is not None:
            return ParallelVision(worker, config, robot_ids, mm_per_px)
    return InlineVision(config, robot_ids, mm_per_px, shape)
