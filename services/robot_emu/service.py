"""``fieldnav robot-emu``: the robots of one radio link, emulated with their own firmware.

Every robot on a link hears the same bytes, as on the real 433 MHz channel. The
bytes come from this process's end of a pseudo-terminal (the radio service writes
to the other end with pyserial), or, across machines, from ``radio/<link>/tx``.
They go through an optional noisy channel into each robot's firmware C code, which
runs its 10 ms PI loop against the motor model; ground truth goes out on
``robot/<id>/truth``.
"""
from __future__ import annotations

import argparse
import os
import threading
import time
import tty
from pathlib import Path

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.messages import RadioTx, RobotTruth
from fieldnav.core.scene import SceneError, load_scene
from fieldnav.services.robot_emu.noisy_link import NoisyLink
from fieldnav.services.robot_emu.robot import TICK_S, EmulatedRobot  # the firmware's timer period (thesis 3.6.2)


READ_CHUNK_BYTES = 4096
REJECTION_COUNTERS = ("bad_crc", "bad_length", "truncated", "bad_ctrl", "exit_unconfirmed")


class PseudoTerminal:
    """The robot's end of an emulated serial line: a pty whose other end is at ``link_path``."""

    def __init__(self, link_path: Path) -> None:
        self.master, self.slave = os.openpty()
        # Raw mode: no echo, no newline translation; the firmware must see the bytes as sent.
        tty.setraw(self.slave)
        tty.setraw(self.master)
        os.set_blocking(self.master, False)
        self.link_path = link_path
        link_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = link_path.with_suffix(".tmp")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(os.ttyname(self.slave))
        os.replace(tmp, link_path)

    def read_available(self) -> bytes:
        chunks = []
        while True:
            try:
                chunk = os.read(self.master, READ_CHUNK_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # EIO while no writer has the other end open
                break
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks)

    def close(self) -> None:
        try:
            if self.link_path.is_symlink() and os.readlink(self.link_path) == os.ttyname(self.slave):
                self.link_path.unlink()
        except OSError:
            pass
        os.close(self.master)
        os.close(self.slave)


class ZenohAir:
    """Bytes taken from ``radio/<link>/tx``, for a robot emulator on another machine."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending = bytearray()

    def on_tx(self, _key: str, message: RadioTx) -> None:
        with self._lock:
            self._pending += message.data

    def read_available(self) -> bytes:
        with self._lock:
            data = bytes(self._pending)
            self._pending.clear()
        return data

    def close(self) -> None:
        pass


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav robot-emu", description=__doc__.splitlines()[0])
    parser.add_argument("--scene", required=True, help="scene file with the robots' start poses")
    parser.add_argument("--link", default="radio0", help="radio link name")
    add_robots_argument(parser, "robot ids on this link (default: 1)")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--pty", help="create a pseudo-terminal and put its serial end at this path")
    source.add_argument("--from-zenoh", action="store_true", help="read the air bytes from radio/<link>/tx")
    parser.add_argument("--truth-hz", type=float, default=50.0, help="ground-truth publications per second")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noisy channel")
    parser.add_argument("--bit-flip-rate", type=float, default=0.0, help="probability per bit")
    parser.add_argument("--drop-rate", type=float, default=0.0, help="probability per byte")
    parser.add_argument("--truncate-rate", type=float, default=0.0, help="probability per chunk")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging(f"robot-emu:{args.link}")
    try:
        scene = load_scene(args.scene)
    except SceneError as exc:
        log.error("%s", exc)
        return 2
    ids = args.robots
    starts = {r.id: r for r in scene.robots}
    missing = [i for i in ids if i not in starts]
    if missing:
        log.error("%s: robot %d has no start pose in the scene (robots: %s)", args.scene, missing[0],
                  ", ".join(str(i) for i in starts))
        return 2
    robots = [EmulatedRobot(i, starts[i].x_mm, starts[i].y_mm, starts[i].theta_rad) for i in ids]
    channel = None
    if args.bit_flip_rate or args.drop_rate or args.truncate_rate:
        channel = NoisyLink(args.bit_flip_rate, args.drop_rate, args.truncate_rate, seed=args.seed)

    stop = stop_event_on_signals()
    with Bus(f"robot-emu:{args.link}", BusOptions.from_args(args)) as bus:
        if args.from_zenoh:
            air = ZenohAir()
            bus.subscribe(bus.keys.radio_tx(args.link), air.on_tx)
            log.info("reading link %s from %s", args.link, bus.keys.radio_tx(args.link))
        else:
            air = PseudoTerminal(Path(args.pty or f"/tmp/fieldnav-{args.link}.pty"))
            log.info("serial end of link %s at %s -> %s", args.link, air.link_path, os.ttyname(air.slave))
        publishers = {r.robot_id: bus.publisher(bus.keys.truth(r.robot_id)) for r in robots}
        truth_every = max(1, round(1.0 / (args.truth_hz * TICK_S)))
        tick = 0
        next_tick = time.monotonic()
        try:
            while not stop.is_set():
                try:
                    data = air.read_available()
                    if data and channel is not None:
                        data = channel.apply(data)
                    for robot in robots:
                        if data:
                            robot.feed(data)
                        robot.step(TICK_S)
                    tick += 1
                    if tick % truth_every == 0:
                        stamp_ns = time.time_ns()
                        for robot in robots:
                            pub = publishers[robot.robot_id]
                            pub.put(truth_message(robot, pub.next_seq(), stamp_ns))
                except Exception as exc:   # one failed tick is counted; the robots keep being emulated
                    bus.drops.failed(f"robot-emu tick ({args.link})", exc)
                next_tick += TICK_S
                delay = next_tick - time.monotonic()
                if delay < -0.1:  # the machine stalled: resume from now rather than racing
                    next_tick = time.monotonic()
                elif delay > 0:
                    stop.wait(delay)
        finally:
            air.close()
    log.info("stopped after %.1f s emulated", robots[0].time_s if robots else 0.0)
    return 0


def truth_message(robot: EmulatedRobot, seq: int, stamp_ns: int) -> RobotTruth:
    counters = robot.counters()
    return RobotTruth(seq=seq, stamp_ns=stamp_ns, robot_id=robot.robot_id,
                      x_mm=robot.x_mm, y_mm=robot.y_mm, theta_rad=robot.theta_rad,
                      vl_mm_s=robot.vl_mm_s, vr_mm_s=robot.vr_mm_s,
                      ref_vl_mm_s=robot.ref_vl_mm_s, ref_vr_mm_s=robot.ref_vr_mm_s,
                      failsafe=robot.failsafe, running=robot.running,
                      link_frames_ok=counters["frames_ok"],
                      link_rejected={k: v for k, v in counters.items() if k in REJECTION_COUNTERS and v})
