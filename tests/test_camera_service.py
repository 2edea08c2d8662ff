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
from fieldnav.services.camera.service import CameraSource, is_live, parse_source

W, H, N_FRAMES = 64, 48, 5


@pytest.fixture
def video(tmp_path) -> Path:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (W, H))
    assert writer.isOpened()
    for i in range(N_FRAMES):
        writer.write(np.full((H, W, 3), 40 * i + 20, np.uint8))
    writer.release()
    return path


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_file_plays_then_ends_with_a_log_line_and_reopens_after_the_retry_time(video, caplog):
    clock = FakeClock()
    source = CameraSource(str(video), logging.getLogger("test.camera"), retry_s=1.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="test.camera"):
        levels = [int(source.read().mean()) for _ in range(N_FRAMES)]
        assert levels == pytest.approx([20, 60, 100, 140, 180], abs=4)  # the file's frames, in order
        assert source.read() is None and not source.is_open  # ended
        assert "no frame (camera unplugged or stream ended); reopening in 1 s" in caplog.text
        clock.t += 0.5
        assert source.read() is None  # not yet: no busy reopening
        clock.t += 0.6
        again = source.read()
    assert again is not None and int(again.mean()) == pytest.approx(20, abs=4)  # from the start
    assert source.failures == 1
    source.close()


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


def test_camera_service_publishes_the_file_and_survives_its_end(video, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    received: list[CameraFrame] = []
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        bus.subscribe(bus.keys.frame("cam3"), lambda _k, m: received.append(m))
        proc = subprocess.Popen([sys.executable, "-m", "fieldnav", "camera", "--connect", endpoint,
                                 "--source", str(video), "--cam", "cam3", "--fps", "20", "--mm-per-px", "2.5"],
                                stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 20
            # At least one whole pass of the file after an end and a reopen.
            while time.monotonic() < deadline and len(received) < 2 * N_FRAMES + 2:
                time.sleep(0.05)
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err[-2000:]
    assert len(received) >= 2 * N_FRAMES + 2, err[-2000:]
    first = received[0]
    assert (first.width, first.height, first.encoding, first.cam) == (W, H, "bgr8", "cam3")
    assert len(first.data) == W * H * 3 and first.mm_per_px == 2.5
    assert [m.seq for m in received] == sorted({m.seq for m in received})
    stamps = [m.stamp_ns for m in received]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # each frame once, stamped when read
    levels = [int(round(np.frombuffer(m.data, np.uint8).mean() / 40 - 0.5)) for m in received]  # frame index
    # After the stream ends (a gap of about RETRY_S without frames) the file plays again
    # from its first frame, in order.
    restarts = [i for i in range(1, len(levels)) if levels[i] < levels[i - 1]]
    assert restarts, f"the file never played again: {levels}"
    start = restarts[0]
    assert (stamps[start] - stamps[start - 1]) / 1e9 > 0.8, "no pause while the ended stream was reopened"
    # Newest frame only: under load a frame may be skipped, but never repeated or reordered.
    end = restarts[1] if len(restarts) > 1 else len(levels)
    replay = levels[start:end]
    assert replay[0] == 0 and replay == sorted(set(replay)), levels
    assert "stream ended" in err
