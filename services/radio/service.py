"""``fieldnav radio``: wheel commands in, radio packets out on a serial port.

Keeps only the newest command per robot and never sends a stale one: if the planner
stops, the radio goes quiet and the firmware's failsafe stops the wheels. Frames
carry every robot of the link with a fresh command, and are spaced so that the
link's air time (9600 baud) is never oversubscribed. A port that vanishes is
reopened when it comes back. The bytes sent go out on ``radio/<link>/tx``, link
statistics on ``radio/<link>/stats``. A ``control/halt`` (defence in depth behind the
planner's) sends stop for the halted robots at once and refuses their drive commands
until they are resumed. ``radio/<link>/control`` (a ``SerialControl`` query) reopens the
port with another device or baud: the new one is opened before the old is let go, so
a port that cannot be opened is refused with the reason and the old one kept.
"""
from __future__ import annotations

import argparse
import logging
import threading
import time
from collections import deque

import numpy as np
import serial

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, plain_loop, resolve_mode
from fieldnav.core.control import HaltState, declare_answering_queryable, rejected
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.messages import HaltRequest, LinkStats, ParamsAnswer, RadioTx, SerialControl, WheelCommand
from fieldnav.core.topology import Rates
from fieldnav.services.radio.packet import check_velocities
from fieldnav.services.radio.scheduler import CMD_STALE_S, LinkScheduler

REOPEN_PERIOD_S = 0.5     # how often a vanished port is tried again
WAIT_PERIOD_S = 0.02
LATENCY_WINDOW = 500      # latency samples kept for the statistics
# A command the channel can take at once is written from the Zenoh thread that delivers it
# (FIELDNAV_LOOP=plain: by the loop's thread, woken for it, as before; docs/latency.md).
SEND_ON_ARRIVAL = not plain_loop()


class SerialPort:
    """A serial port that may come and go: opens lazily, reopens after errors."""

    def __init__(self, port: str, baud: int, log: logging.Logger) -> None:
        self.port = port
        self.baud = baud
        self.log = log
        self.handle: serial.SerialBase | None = None
        self._next_try = 0.0
        self._reported_missing = False
        self._lock = threading.RLock()   # reopen() comes on Zenoh's thread, writes on the radio's

    def open(self) -> bool:
        """Tries to open the port (at most every REOPEN_PERIOD_S); says once when it cannot."""
        now = time.monotonic()
        if self.handle is not None:
            return True
        if now < self._next_try:
            return False
        self._next_try = now + REOPEN_PERIOD_S
        try:
            self.handle = serial.serial_for_url(self.port, baudrate=self.baud, timeout=0, write_timeout=0.5)
            self.log.info("serial port %s open at %d baud", self.port, self.baud)
            self._reported_missing = False
            return True
        except (serial.SerialException, OSError, ValueError) as exc:
            if not self._reported_missing:
                self.log.warning("serial port %s cannot be opened (%s); retrying every %.1f s",
                                 self.port, exc, REOPEN_PERIOD_S)
                self._reported_missing = True
            return False

    def write(self, data: bytes) -> bool:
        with self._lock:
            if self.handle is None and not self.open():
                return False
            try:
                self.handle.write(data)
                return True
            except (serial.SerialException, OSError) as exc:
                self.log.warning("serial port %s failed (%s); reopening", self.port, exc)
                self.close()
                return False

    def reopen(self, port: str, baud: int) -> str | None:
        """The port on another device or at another baud; None when done, else why not (the
        old port stays in use). The new device is opened before the old one is closed."""
        with self._lock:
            if port == self.port and self.handle is not None:
                try:
                    self.handle.baudrate = baud     # pyserial sets the line speed on the open port
                except (serial.SerialException, OSError, ValueError) as exc:
                    return f"{port} refuses {baud} baud ({exc}); still at {self.baud} baud"
                self.baud = baud
                self.log.info("serial port %s now at %d baud", port, baud)
                return None
        try:
            handle = serial.serial_for_url(port, baudrate=baud, timeout=0, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as exc:
            return f"cannot open {port} ({getattr(exc, 'strerror', None) or exc}); still on {self.port}"
        with self._lock:
            self.close()
            self.handle, self.port, self.baud = handle, port, baud
            self._reported_missing = False
        self.log.info("serial port %s open at %d baud (on the operator's request)", port, baud)
        return None

    def close(self) -> None:
        with self._lock:
            if self.handle is not None:
                try:
                    self.handle.close()
                except (serial.SerialException, OSError):
                    pass
                self.handle = None


def halt_stop(robot_id: int, ctrl: str = "stop") -> WheelCommand:
    """The stop (or exit) the radio sends by itself for a halted robot (seq 0: not the planner's)."""
    return WheelCommand(seq=0, stamp_ns=time.time_ns(), robot_id=robot_id, vl_mm_s=0.0, vr_mm_s=0.0, ctrl=ctrl)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="fieldnav radio", description=__doc__.splitlines()[0],
        epilog="fieldnav radio encode --id ID --vl MM_S --vr MM_S: print one radio frame as hex "
               "(fieldnav radio encode --help)")
    parser.add_argument("--link", default="radio0", help="link name (keys radio/<link>/...; default: %(default)s)")
    parser.add_argument("--port", required=True, help="serial device, pseudo-terminal path or pyserial URL")
    parser.add_argument("--baud", type=int, default=9600, help="serial line speed (default: %(default)s)")
    add_robots_argument(parser, "robot ids on this link (default: 1)")
    parser.add_argument("--max-hz", type=float, default=Rates().radio_max_hz,
                        help="frames per second at most (default: %(default)g)")
    parser.add_argument("--stats-hz", type=float, default=1.0,
                        help="link statistics per second (default: %(default)g)")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging(f"radio:{args.link}")
    robot_ids = args.robots
    stop = stop_event_on_signals()
    try:
        scheduler = LinkScheduler(robot_ids, baud=args.baud, max_hz=args.max_hz,
                                  repeats_between_commands=not plain_loop(), gathers_commands_of_a_frame=not plain_loop())
    except ValueError as exc:        # the baud rate leaves no time for an exit pair
        parser.error(str(exc))
    lock = threading.Lock()          # the scheduler is fed by Zenoh's thread and read by ours
    arrived = threading.Event()
    port = SerialPort(args.port, args.baud, log)
    port.open()     # say now, not at the first command, when the port is not there
    latencies_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
    halts = HaltState(robot_ids)
    heard_ns: dict[int, tuple[int, int]] = {}   # robot id -> (stamp_ns, wall-clock ns heard) of its last command

    def on_halt(request: HaltRequest) -> None:
        with lock:
            newly = halts.apply(request)
            ending = halts.targets(request) if request.halt and request.exit_program else set()
            for rid in sorted(newly | ending):
                scheduler.offer(halt_stop(rid, "exit" if rid in ending else "stop"), time.monotonic())
        arrived.set()

    with Bus(f"radio:{args.link}", BusOptions.from_args(args)) as bus:

        def on_command(key: str, command: WheelCommand) -> None:
            arrived_ns = time.time_ns()
            if bus.keys.cmd(command.robot_id) != key:
                bus.drops.drop(key, f"robot_id {command.robot_id} does not match the key")
                return
            try:
                check_velocities(command.vl_mm_s, command.vr_mm_s)
            except ValueError as exc:   # refused here, so it never spoils a frame for the others
                bus.drops.drop(key, str(exc))
                return
            with lock:
                if command.ctrl == "drive" and halts.is_halted(command.robot_id):
                    refused = True
                else:
                    refused = False
                    scheduler.offer(command, time.monotonic())
                    heard_ns[command.robot_id] = (command.stamp_ns, arrived_ns)
            if refused:
                bus.drops.drop(key, f"robot {command.robot_id} is halted: drive refused")
                return
            if SEND_ON_ARRIVAL:
                send_on_arrival()
            arrived.set()

        tx = bus.publisher(bus.keys.radio_tx(args.link))
        stats = bus.publisher(bus.keys.radio_stats(args.link))
        sent_frames = sent_bytes = window_frames = window_bytes = 0
        window_start = next_stats = time.monotonic()
        sending = threading.Lock()    # one frame at a time, from the loop or from a command's arrival

        def send_due(now: float) -> None:
            """The frame the scheduler has now, if any, onto the port and radio/<link>/tx (under ``sending``)."""
            nonlocal sent_frames, sent_bytes, window_frames, window_bytes
            with lock:
                try:
                    frame = scheduler.next_frame(now, time.time_ns())
                except ValueError as exc:   # a command the encoder refuses: drop them, keep the link
                    scheduler.pending.clear()
                    bus.drops.failed("radio frame", exc)
                    frame = None
            if frame is None:
                return
            if not port.write(frame.data):
                with lock:
                    scheduler.failed(frame)
                return
            sent_ns = time.time_ns()
            with lock:
                scheduler.sent(frame, now)
                received = [heard[1] if (heard := heard_ns.get(c.robot_id)) and heard[0] == c.stamp_ns
                            else 0 for c in frame.commands]
            sent_frames += 1
            sent_bytes += len(frame.data)
            window_frames += 1
            window_bytes += len(frame.data)
            latencies_ms.extend((sent_ns - c.stamp_ns) / 1e6 for c, new in zip(frame.commands, frame.new) if new)
            tx.put(RadioTx(seq=tx.next_seq(), stamp_ns=min(c.stamp_ns for c in frame.commands),
                           link=args.link, data=frame.data, sent_ns=sent_ns,
                           robot_ids=[c.robot_id for c in frame.commands], received_ns=received))

        def send_on_arrival() -> None:
            """A command the channel can take now goes out from the thread that brought it: no
            other thread to wake on the way (docs/latency.md); else the loop sends it when due."""
            if not sending.acquire(blocking=False):
                return
            try:
                now = time.monotonic()
                with lock:
                    due = scheduler.holdoff_s(now) <= 0
                if due:
                    send_due(now)
            finally:
                sending.release()

        bus.subscribe(bus.keys.cmd("*"), on_command, max_age_s=CMD_STALE_S)
        bus.subscribe(bus.keys.halt(), lambda key, request: on_halt(request))

        def serial_options() -> dict:
            return {"link": args.link, "port": port.port, "baud": port.baud, "open": port.handle is not None}

        def on_serial_control(request: SerialControl) -> ParamsAnswer:
            new_port, new_baud = request.port or port.port, request.baud or port.baud
            if (new_port, new_baud) != (port.port, port.baud):
                try:   # the link budget at the new rate (an exit pair must still fit)
                    LinkScheduler(robot_ids, baud=new_baud, max_hz=args.max_hz)
                except ValueError as exc:
                    return rejected(request.seq, bus.service, str(exc), serial_options())
                reason = port.reopen(new_port, new_baud)
                if reason:
                    return rejected(request.seq, bus.service, reason, serial_options())
                with lock:
                    scheduler.baud = new_baud
            return ParamsAnswer(seq=request.seq, stamp_ns=time.time_ns(), service=bus.service, applied=True,
                                values=serial_options())

        declare_answering_queryable(bus, bus.keys.radio_control(args.link), SerialControl, on_serial_control,
                                    serial_options)
        log.info("link %s for robots %s on %s; one frame every %.1f ms at most",
                 args.link, robot_ids, args.port, scheduler.min_interval_s * 1e3)
        try:
            while not stop.is_set():
                with lock:
                    holdoff_s = scheduler.holdoff_s(time.monotonic())
                if holdoff_s > 0:
                    stop.wait(holdoff_s)
                else:
                    arrived.wait(WAIT_PERIOD_S)
                arrived.clear()
                now = time.monotonic()
                with sending:   # the counters and latencies are the arrival thread's too
                    send_due(now)
                    if now >= next_stats:
                        elapsed = max(1e-6, now - window_start)
                        lat = np.array(latencies_ms) if latencies_ms else np.zeros(1)
                        stats.put(LinkStats(seq=stats.next_seq(), stamp_ns=time.time_ns(), link=args.link,
                                            bytes_per_s=window_bytes / elapsed, frames_per_s=window_frames / elapsed,
                                            frames_sent=sent_frames, commands_dropped=scheduler.dropped,
                                            port_open=port.handle is not None,
                                            latency_ms_p50=float(np.percentile(lat, 50)),
                                            latency_ms_p99=float(np.percentile(lat, 99))))
                        window_start, window_frames, window_bytes = now, 0, 0
                        next_stats = now + 1.0 / args.stats_hz
        finally:
            port.close()
    log.info("stopped after %d frames, %d bytes, %d commands dropped", sent_frames, sent_bytes, scheduler.dropped)
    return 0
