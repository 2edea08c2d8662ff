"""The operator's device controls over the bus, on real processes: the emulated field's camera
stopped, started and refusing a real source (``camera/<cam>/control``), and the radio's
serial port reopened on another pty or baud, a missing port refused with the old one kept
(``radio/<link>/control``). The console's page sends these same queries
(tests/test_console.py drives them from the browser)."""
from __future__ import annotations

import os
import pty
import signal
import subprocess
import sys
import termios
import time
import tty
from pathlib import Path

import pytest

from fieldnav.core import control
from fieldnav.core.bus import Bus, BusOptions
from fieldnav.core.messages import WheelCommand
from helpers import SampleCounter, wait_until

REPO = Path(__file__).resolve().parents[1]
FIELDNAV = [sys.executable, "-m", "fieldnav"]
ANSWER_TIMEOUT_S = 5.0   # a loaded machine answers in well under this


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    return proc.communicate(timeout=15)[1]


def test_field_emu_camera_stops_starts_and_refuses_a_real_source(free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        frames = SampleCounter(bus.session, bus.keys.frame("cam0"))
        proc = subprocess.Popen(FIELDNAV + ["field-emu", "--connect", endpoint, "--scene", str(REPO / "scenes/demo.toml"),
                                            "--cam", "cam0", "--fps", "10"], stderr=subprocess.PIPE, text=True)
        key = bus.keys.camera_control("cam0")
        ask = lambda **kw: control.ask(bus, key, control.camera_control(**kw), ANSWER_TIMEOUT_S)
        try:
            assert wait_until(lambda: frames.count >= 3, 30.0, 0.05), "the emulated camera never sent a frame"
            state = ask()
            assert state.applied and state.values == {"cam": "cam0", "running": True, "source": "emulated"}
            stopped = ask(running=False)
            assert stopped.applied and stopped.values["running"] is False
            time.sleep(0.3)                       # a frame already on its way
            assert frames.during(1.5) == 0, "frames went on after the camera was stopped"
            started = ask(running=True)
            assert started.applied and started.values["running"] is True
            assert wait_until(lambda: frames.during(0.5) > 0, 10.0), "frames did not come back after start"
            refused = ask(source="0", running=False)
            assert not refused.applied and "emulated field" in refused.reason and "camera process" in refused.reason
            # Applied as a whole or not at all: the stop that came with the refused source was not applied.
            assert refused.values == {"cam": "cam0", "running": True, "source": "emulated"}
            assert frames.during(0.5) > 0
            assert ask(source="emulated").applied
            # Another camera's key is not this one's: nothing answers there.
            assert control.ask(bus, bus.keys.camera_control("cam9"), control.camera_control(), 1.0) is None
        finally:
            err = _stop(proc)
    assert proc.returncode == 0, err[-2000:]
    assert "camera cam0 stopped" in err and "camera cam0 started" in err


def _pty(tmp_path: Path, name: str) -> tuple[int, int, Path]:
    """A real pseudo-terminal: (master, slave, a link to the slave) as the radio's port."""
    master, slave = pty.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    link = tmp_path / name
    link.symlink_to(os.ttyname(slave))
    return master, slave, link


def _drain(master: int) -> int:
    n = 0
    while True:
        try:
            chunk = os.read(master, 65536)
        except (BlockingIOError, OSError):
            return n
        if not chunk:
            return n
        n += len(chunk)


def test_radio_reopens_its_port_with_new_options_and_keeps_the_old_one_when_refused(tmp_path, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    a_master, a_slave, a_link = _pty(tmp_path, "a.pty")
    b_master, b_slave, b_link = _pty(tmp_path, "b.pty")
    bytes_on = {"a": 0, "b": 0}
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        proc = subprocess.Popen(FIELDNAV + ["radio", "--connect", endpoint, "--link", "radio0", "--port", str(a_link),
                                            "--baud", "9600", "--robots", "1"], stderr=subprocess.PIPE, text=True)
        pub = bus.publisher(bus.keys.cmd(1))
        key = bus.keys.radio_control("radio0")
        ask = lambda **kw: control.ask(bus, key, control.serial_control(**kw), ANSWER_TIMEOUT_S)

        def drive(seconds: float) -> dict:
            """Commands at 20 Hz for a while; the bytes each pty received meanwhile."""
            got = {"a": 0, "b": 0}
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                pub.put(WheelCommand(seq=pub.next_seq(), stamp_ns=time.time_ns(), robot_id=1, vl_mm_s=80, vr_mm_s=80))
                got["a"] += _drain(a_master)
                got["b"] += _drain(b_master)
                time.sleep(0.05)
            for k in got:
                bytes_on[k] += got[k]
            return got

        try:
            assert wait_until(lambda: drive(0.2)["a"] > 0, 30.0), "the radio never wrote to its port"
            state = ask()
            assert state.applied and state.values == {"link": "radio0", "port": str(a_link), "baud": 9600, "open": True}

            missing = tmp_path / "unplugged.pty"
            refused = ask(port=str(missing))
            assert not refused.applied and str(missing) in refused.reason and f"still on {a_link}" in refused.reason
            assert refused.values["port"] == str(a_link)
            assert drive(0.6)["a"] > 0, "the old port was not kept after a refused switch"

            too_slow = ask(baud=300)      # an exit pair no longer fits in the firmware's window
            assert not too_slow.applied and "exit pair" in too_slow.reason and too_slow.values["baud"] == 9600

            moved = ask(port=str(b_link), baud=19200)
            assert moved.applied and moved.values == {"link": "radio0", "port": str(b_link), "baud": 19200, "open": True}
            drive(0.3)                                     # a frame written just before the switch
            after = drive(1.0)
            assert after["b"] > 0 and after["a"] == 0, after
            # pyserial set the line speed on the new port (the slave's termios, shared by every fd of it).
            assert termios.tcgetattr(b_slave)[4] == termios.B19200

            faster = ask(baud=38400)                       # same port, another speed: set on the open port
            assert faster.applied and faster.values["port"] == str(b_link) and faster.values["baud"] == 38400
            assert termios.tcgetattr(b_slave)[4] == termios.B38400
            assert drive(0.6)["b"] > 0
        finally:
            err = _stop(proc)
            for fd in (a_master, a_slave, b_master, b_slave):
                os.close(fd)
    assert proc.returncode == 0, err[-2000:]
    assert f"serial port {b_link} open at 19200 baud" in err and "now at 38400 baud" in err
