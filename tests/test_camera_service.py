"""`fieldnav camera`: real OpenCV capture from a video file, retry after the stream
ends or the source is missing, frames over Zenoh stamped at capture, never stale."""
from __future__ import annotations

import logging
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from fieldnav.core.bus import Bus, BusOptions
from fieldnav.core.messages import CameraFrame
from fieldnav.core import control
from fieldnav.services.camera.service import FALLBACK_FILE_FPS, CameraSource, file_period_s, is_live, parse_source
from helpers import wait_until

W, H, N_FRAMES = 64, 48, 5
VIDEO_FPS = 4       # not the 10 fps a camera used to be paced at: the file's own rate must be read


def write_video(path: Path, fps: float, levels, size=(W, H)) -> Path:
    """A small real video file (MJPG in AVI), one flat grey level per frame."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert writer.isOpened()
    for level in levels:
        writer.write(np.full((size[1], size[0], 3), level, np.uint8))
    writer.release()
    return path


@pytest.fixture
def video(tmp_path) -> Path:
    return write_video(tmp_path / "clip.avi", VIDEO_FPS, [40 * i + 20 for i in range(N_FRAMES)])


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_file_plays_once_at_its_own_rate_and_says_end_of_file(video, caplog):
    clock = FakeClock()
    source = CameraSource(str(video), logging.getLogger("test.camera"), retry_s=1.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="test.camera"):
        levels = [int(source.read().mean()) for _ in range(N_FRAMES)]
        assert levels == pytest.approx([20, 60, 100, 140, 180], abs=4)  # the file's frames, in order
        assert source.period_s == pytest.approx(1 / VIDEO_FPS)           # the file's rate, not a default
        assert source.read() is None and source.ended and not source.is_open
        clock.t += 5.0
        assert source.read() is None                                      # once: never reopened
    assert f"end of file '{video}': {N_FRAMES} frames played" in caplog.text
    assert source.failures == 0 and "WARNING" not in caplog.text         # an end, not a failure
    source.close()


def test_a_looped_file_plays_again_at_once(video, caplog):
    source = CameraSource(str(video), logging.getLogger("test.camera"), clock=FakeClock(), loop=True)
    with caplog.at_level(logging.INFO, logger="test.camera"):
        levels = [int(source.read().mean()) for _ in range(3 * N_FRAMES)]
    # No read without a frame at the seam, no retry wait: the first frame follows the last.
    assert levels == pytest.approx([20, 60, 100, 140, 180] * 3, abs=4)
    assert source.passes == 2 and source.failures == 0 and not source.ended
    assert caplog.text.count("playing it again (--loop)") == 1          # said once, not per pass
    source.close()


def test_a_file_without_a_rate_plays_at_the_fallback_rate():
    class NoRate:
        def get(self, prop):
            return 0.0
    assert file_period_s(NoRate()) == pytest.approx(1 / FALLBACK_FILE_FPS)


def test_missing_source_is_retried_at_the_retry_interval(tmp_path, caplog):
    clock = FakeClock()
    opened = []

    def open_capture(spec):
        opened.append(spec)
        return cv2.VideoCapture(spec)
    source = CameraSource(str(tmp_path / "unplugged.avi"), logging.getLogger("test.camera"), retry_s=2.0,
                          clock=clock, open_capture=open_capture)
    with caplog.at_level(logging.WARNING, logger="test.camera"):
        for _ in range(5):
            assert source.read() is None
        clock.t += 2.0
        assert source.read() is None
    assert len(opened) == 2
    assert "unplugged.avi': cannot open; retrying every 2 s" in caplog.text


def test_source_kinds():
    assert parse_source("0") == 0 and parse_source("clip.avi") == "clip.avi"
    assert is_live(0) and is_live("rtsp://cam.local/stream") and not is_live("clip.avi")


def _camera(endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fieldnav", "camera", "--connect", endpoint, *args],
                            stderr=subprocess.PIPE, text=True)


def _level_index(m: CameraFrame) -> int:
    """Which frame of the fixture's video a message carries (levels 20, 60, 100, ...)."""
    return int(round(np.frombuffer(m.data, np.uint8).mean() / 40 - 0.5))


def test_camera_service_plays_a_file_once_at_its_rate_and_ends_with_end_of_file(video, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    received: list[CameraFrame] = []
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        bus.subscribe(bus.keys.frame("cam3"), lambda _k, m: received.append(m))
        proc = _camera(endpoint, "--source", str(video), "--cam", "cam3", "--mm-per-px", "2.5")
        try:
            _, err = proc.communicate(timeout=30)     # it ends by itself at the end of the file
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, err[-2000:]
    assert "end of file" in err and "stopped at the end of file" in err and "WARNING" not in err, err[-2000:]
    first = received[0]
    assert (first.width, first.height, first.encoding, first.cam) == (W, H, "bgr8", "cam3")
    assert len(first.data) == W * H * 3 and first.mm_per_px == 2.5
    # Each frame once, in order; the first may be missed while the subscription is matched.
    levels = [_level_index(m) for m in received]
    assert levels == list(range(levels[0], N_FRAMES)) and levels[0] <= 1, levels
    stamps = [m.stamp_ns for m in received]
    # At the file's 4 fps, never faster: the frames span at least their intervals in the file
    # (a load can only stretch it). At the old 10 fps they would have taken 0.4 s.
    span_s = (stamps[-1] - stamps[0]) / 1e9
    assert span_s >= 0.9 * (len(stamps) - 1) / VIDEO_FPS, span_s


def test_camera_service_loops_a_file_with_loop(video, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    received: list[CameraFrame] = []
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        bus.subscribe(bus.keys.frame("cam3"), lambda _k, m: received.append(m))
        proc = _camera(endpoint, "--source", str(video), "--cam", "cam3", "--loop")
        try:
            assert wait_until(lambda: len(received) >= 2 * N_FRAMES + 2, 30.0, 0.05), len(received)
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err[-2000:]
    assert "playing it again (--loop)" in err and "WARNING" not in err, err[-2000:]
    levels = [_level_index(m) for m in received]
    assert [m.seq for m in received] == sorted({m.seq for m in received})
    restarts = [i for i in range(1, len(levels)) if levels[i] < levels[i - 1]]
    assert restarts, f"the file never played again: {levels}"
    # A whole pass between two seams, from the first frame to the last, in order.
    start = restarts[0]
    assert levels[start:start + N_FRAMES] == list(range(N_FRAMES)), levels


def test_camera_service_is_stopped_started_and_switched_from_the_bus(video, tmp_path, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    other = write_video(tmp_path / "other.avi", 8, [250] * 4, size=(32, 24))
    received: list[CameraFrame] = []
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        bus.subscribe(bus.keys.frame("cam3"), lambda _k, m: received.append(m))
        proc = _camera(endpoint, "--source", str(video), "--cam", "cam3", "--loop")
        key = bus.keys.camera_control("cam3")
        ask = lambda **kw: control.ask(bus, key, control.camera_control(**kw), 10.0)

        def count_during(seconds: float) -> int:
            before = len(received)
            time.sleep(seconds)
            return len(received) - before

        try:
            assert wait_until(lambda: len(received) >= 2, 30.0, 0.05), "no frame from the camera service"
            assert ask().values == {"cam": "cam3", "running": True, "source": str(video)}
            stopped = ask(running=False)
            assert stopped.applied and stopped.values["running"] is False
            time.sleep(0.3)
            assert count_during(1.5) == 0, "frames went on after the camera was stopped"
            assert ask(running=True).applied
            assert wait_until(lambda: count_during(0.5) > 0, 10.0), "frames did not come back after start"

            missing = ask(source=str(tmp_path / "gone.avi"))
            assert not missing.applied and missing.reason == f"file not found: {tmp_path / 'gone.avi'}"
            no_device = ask(source="7")
            assert not no_device.applied and no_device.reason == "no such device 7"
            emulated = ask(source="emulated")
            assert not emulated.applied and "field-emu" in emulated.reason
            assert missing.values["source"] == no_device.values["source"] == str(video)
            assert count_during(0.6) > 0, "a refused source stopped the old one"

            switched = ask(source=str(other))
            assert switched.applied and switched.values["source"] == str(other)
            assert wait_until(lambda: received[-1].width == 32, 10.0, 0.05), "frames of the new source never came"
            last = received[-1]
            assert (last.width, last.height) == (32, 24) and np.frombuffer(last.data, np.uint8).mean() > 240
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err[-2000:]
    assert f"camera source switched to '{other}'" in err


def test_a_missing_file_is_named_at_start(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "camera", "--source", str(tmp_path / "none.avi")],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert f"--source {tmp_path / 'none.avi'}: file not found" in proc.stderr and "Traceback" not in proc.stderr
