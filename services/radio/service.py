"""``fieldnav radio``: wheel commands in, radio packets out on a serial port.

Keeps only the newest command per robot and never sends a stale one: if the planner
stops, the radio goes quiet and the firmware's failsafe stops the wheels. Frames
carry every robot of the link with a fresh command, and are spaced so that the
link's air time (9600 baud) is never oversubscribed. A port that vanishes is
reopened when it comes back. The bytes sent go out on ``radio/<link>/tx``, link
statistics on ``radio/<link>/stats``.
"""
from __future__ import annotations

import argparse
import logging
import time
from collections import deque

import numpy as np
import serial

from fieldnav.bus import Bus, BusOptions, Latest, add_bus_arguments, resolve_mode
from fieldnav.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.messages import LinkStats, RadioTx, WheelCommand
from fieldnav.services.radio.packet import encode_frame, frame_bytes

CMD_STALE_S = 0.35        # a command older than this (from its camera frame) is never sent
REPEAT_PERIOD_S = 0.1     # a fresh command is re-sent this often, against loss on the air
REOPEN_PERIOD_S = 0.5     # how often a vanished port is tried again
WAIT_PERIOD_S = 0.02
LATENCY_WINDOW = 500      # latency samples kept for the statistics


def air_time_s(n_bytes: int, baud: int) -> float:
    """Seconds a frame occupies the channel: 10 bits per byte (8N1)."""
    return n_bytes * 10.0 / baud


class SerialPort:
    """A serial port that may come and go: opens lazily, reopens after errors."""

    def __init__(self, port: str, baud: int, log: logging.Logger) -> None:
        self.port = port
        self.baud = baud
        self.log = log
        self.handle: serial.SerialBase | None = None
        self._next_try = 0.0
        self._reported_missing = False

    def write(self, data: bytes) -> bool:
        now = time.monotonic()
        if self.handle is None:
            if now < self._next_try:
                return False
            self._next_try = now + REOPEN_PERIOD_S
            try:
                self.handle = serial.serial_for_url(self.port, baudrate=self.baud, timeout=0, write_timeout=0.5)
                self.log.info("serial port %s open at %d baud", self.port, self.baud)
                self._reported_missing = False
            except (serial.SerialException, OSError, ValueError) as exc:
                if not self._reported_missing:
                    self.log.warning("serial port %s not available (%s); retrying every %.1f s",
                                     self.port, exc, REOPEN_PERIOD_S)
                    self._reported_missing = True
                return False
        try:
            self.handle.write(data)
            return True
        except (serial.SerialException, OSError) as exc:
            self.log.warning("serial port %s failed (%s); reopening", self.port, exc)
            self.close()
            return False

    def close(self) -> None:
        if self.handle is not None:
            try:
                self.handle.close()
            except (serial.SerialException, OSError):
                pass
            self.handle = None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav radio", description=__doc__.splitlines()[0])
    parser.add_argument("--link", default="radio0", help="link name (keys radio/<link>/...)")
    parser.add_argument("--port", required=True, help="serial device, pseudo-terminal path or pyserial URL")
    parser.add_argument("--baud", type=int, default=9600)
    parser.add_argument("--robots", default="1", help="comma-separated robot ids on this link")
    parser.add_argument("--max-hz", type=float, default=50.0, help="frames per second at most")
    parser.add_argument("--stats-hz", type=float, default=1.0, help="link statistics per second")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging(f"radio:{args.link}")
    try:
        robot_ids = [int(i) for i in args.robots.split(",") if i.strip()]
    except ValueError:
        log.error("--robots: expected comma-separated integers, got %r", args.robots)
        return 2
    stop = stop_event_on_signals()
    commands: Latest[WheelCommand] = Latest()
    port = SerialPort(args.port, args.baud, log)
    min_interval_s = max(1.0 / args.max_hz, air_time_s(frame_bytes(len(robot_ids)), args.baud))
    latencies_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)
    with Bus(f"radio:{args.link}", BusOptions.from_args(args)) as bus:
        wanted = {bus.keys.cmd(rid) for rid in robot_ids}

        def on_command(key: str, command: WheelCommand) -> None:
            if key not in wanted:
                return
            if bus.keys.cmd(command.robot_id) != key:
                bus.drops.drop(key, f"robot_id {command.robot_id} does not match the key")
                return
            commands.put(key, command)

        bus.subscribe(bus.keys.cmd("*"), WheelCommand, on_command, max_age_s=CMD_STALE_S)
        tx = bus.publisher(bus.keys.radio_tx(args.link))
        stats = bus.publisher(bus.keys.radio_stats(args.link))
        log.info("link %s for robots %s on %s; one frame every %.1f ms at most",
                 args.link, robot_ids, args.port, min_interval_s * 1e3)
        frame_seq = 0
        last_sent = 0.0
        last_sent_cmd: dict[int, tuple[int, float]] = {}   # robot -> (command seq, time sent)
        dropped = 0
        sent_frames = sent_bytes = 0
        window_start = time.monotonic()
        window_frames = window_bytes = 0
        next_stats = time.monotonic()
        try:
            while not stop.is_set():
                holdoff_s = min_interval_s - (time.monotonic() - last_sent)
                if holdoff_s > 0:  # the channel is still busy with the previous frame
                    stop.wait(holdoff_s)
                else:
                    commands.updated.wait(WAIT_PERIOD_S)
                now = time.monotonic()
                if now - last_sent >= min_interval_s:
                    now_ns = time.time_ns()
                    due = []
                    for command in commands.snapshot().values():
                        if now_ns - command.stamp_ns > CMD_STALE_S * 1e9:
                            continue
                        previous = last_sent_cmd.get(command.robot_id)
                        is_new = previous is None or previous[0] != command.seq
                        if is_new or now - previous[1] >= REPEAT_PERIOD_S:
                            due.append((command, is_new))
                    commands.updated.clear()
                    if due:
                        frame_seq = (frame_seq + 1) & 0xFF
                        data = encode_frame([(c.robot_id, c.vl_mm_s, c.vr_mm_s, c.ctrl) for c, _ in due],
                                            frame_seq)
                        if port.write(data):
                            sent_ns = time.time_ns()
                            last_sent = now
                            sent_frames += 1
                            sent_bytes += len(data)
                            window_frames += 1
                            window_bytes += len(data)
                            for command, is_new in due:
                                last_sent_cmd[command.robot_id] = (command.seq, now)
                                if is_new:
                                    latencies_ms.append((sent_ns - command.stamp_ns) / 1e6)
                            tx.put(RadioTx(seq=tx.next_seq(), stamp_ns=min(c.stamp_ns for c, _ in due),
                                           link=args.link, data=data, sent_ns=sent_ns,
                                           robot_ids=[c.robot_id for c, _ in due]))
                        else:
                            dropped += sum(1 for _, is_new in due if is_new)
                            for command, _ in due:
                                last_sent_cmd[command.robot_id] = (command.seq, now)
                if now >= next_stats:
                    elapsed = max(1e-6, now - window_start)
                    lat = np.array(latencies_ms) if latencies_ms else np.zeros(1)
                    stats.put(LinkStats(seq=stats.next_seq(), stamp_ns=time.time_ns(), link=args.link,
                                        bytes_per_s=window_bytes / elapsed, frames_per_s=window_frames / elapsed,
                                        frames_sent=sent_frames, commands_dropped=dropped,
                                        port_open=port.handle is not None,
                                        latency_ms_p50=float(np.percentile(lat, 50)),
                                        latency_ms_p99=float(np.percentile(lat, 99))))
                    window_start, window_frames, window_bytes = now, 0, 0
                    next_stats = now + 1.0 / args.stats_hz
        finally:
            port.close()
    log.info("stopped after %d frames, %d bytes", sent_frames, sent_bytes)
    return 0
