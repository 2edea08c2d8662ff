"""The operator console in a real headless Chromium (Playwright) against the live demo.

The demo topology runs with the launcher on a free router port, its console on a free
HTTP port (demo.toml asks for port 0; the console writes its URL to its run folder),
and one more camera, ``cam1``: the camera service playing a small video file written
here, looped. The test watches the emulated robot's ground truth, the frames and the
radio's bytes on the bus and the ptys itself, so what it asserts is what the system
did, not only what the page says.
"""
from __future__ import annotations

import dataclasses
import math
import os
import pty
import shutil
import signal
import time
import tty
from pathlib import Path

import cv2
import numpy as np
import pytest

from fieldnav.apps.launcher import Launcher
from fieldnav.core.bus import Bus, BusOptions, Latest
from fieldnav.core.messages import RobotTruth, WheelCommand
from fieldnav.core.processes import pty_path
from fieldnav.core.topology import load_topology
from helpers import SampleCounter, wait_until as _wait

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
STILL_MM_S = 5.0          # the "still": both measured wheel speeds below this
STOP_BOUND_S = 1.0        # a Stop slower than this waited for something (the goal: 0.3 s)
ROBOT = 1
VIDEO_SIZE, OTHER_VIDEO_SIZE = (80, 60), (32, 24)    # the real camera's file, and the one switched to


def _browser_or_skip():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("the playwright package is not installed (pip install -e '.[test]')")
    path = shutil.which("chromium") or (CHROMIUM if Path(CHROMIUM).exists() else None)
    if path is None:
        pytest.skip("no Chromium at /usr/bin/chromium (apt-get install -y chromium)")
    return sync_playwright, path




class System:
    """The running demo, a bus session of the test's own, and the page."""

    def __init__(self, launcher, bus, page, run_dir, errors):
        self.launcher, self.bus, self.page, self.run_dir, self.errors = launcher, bus, page, run_dir, errors
        self.truths: Latest[RobotTruth] = Latest()
        self.cmds: Latest[WheelCommand] = Latest()
        bus.subscribe(bus.keys.truth(ROBOT), self.truths.put)
        bus.subscribe(bus.keys.cmd(ROBOT), self.cmds.put)

    def truth(self) -> RobotTruth | None:
        return self.truths.snapshot().get(self.bus.keys.truth(ROBOT))

    def cmd(self) -> WheelCommand | None:
        return self.cmds.snapshot().get(self.bus.keys.cmd(ROBOT))

    def still(self) -> bool:
        t = self.truth()
        return t is not None and abs(t.vl_mm_s) < STILL_MM_S and abs(t.vr_mm_s) < STILL_MM_S

    def driving(self) -> bool:
        t = self.truth()
        return t is not None and (abs(t.vl_mm_s) + abs(t.vr_mm_s)) / 2 > 30

    def distance_to(self, x_mm, y_mm) -> float:
        t = self.truth()
        return math.hypot(t.x_mm - x_mm, t.y_mm - y_mm)

    def api_goal(self, x_mm, y_mm) -> None:
        response = self.page.request.post(self.page.url.split("?")[0] + "api/goal",
                                          data={"robot": ROBOT, "x_mm": x_mm, "y_mm": y_mm})
        assert response.ok, response.text()

    def far_goal(self) -> tuple[float, float]:
        """A goal across the field from the robot, clear of the obstacle at (-120, 0)."""
        t = self.truth()
        return (-650.0, 450.0) if t.x_mm > 0 else (650.0, 450.0)


def write_video(path: Path, size, level: int, fps: float = 10.0, frames: int = 20) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert writer.isOpened()
    for i in range(frames):
        writer.write(np.full((size[1], size[0], 3), (level + 5 * i) % 256, np.uint8))
    writer.release()
    return path


def demo_with_a_real_camera(folder: Path, video: Path) -> Path:
    """deploy/demo.toml and a camera process (cam1) looping a video file."""
    text = (REPO / "deploy" / "demo.toml").read_text().replace('"../scenes/', f'"{REPO}/scenes/')
    text += f'\n[[processes]]\nservice = "camera"\ncam = "cam1"\nsource = "{video}"\nloop = true\n'
    path = folder / "demo-two-cameras.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def system(tmp_path_factory, free_port):
    sync_playwright, chromium = _browser_or_skip()

    run_dir = tmp_path_factory.mktemp("console-run")
    video = write_video(run_dir / "field.avi", VIDEO_SIZE, 60)
    topology = dataclasses.replace(load_topology(demo_with_a_real_camera(run_dir, video)),
                                   router=f"tcp/127.0.0.1:{free_port()}")
    url_file = run_dir / "console" / "console.url"
    with Launcher(topology, run_dir, echo=False) as launcher, \
            Bus("test-console", BusOptions(connect=[topology.router], mode="client")) as bus, \
            sync_playwright() as p:
        assert _wait(url_file.exists, 30.0, 0.1), "the console never wrote its URL"
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1300, "height": 1000})
            errors: list[str] = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            system = System(launcher, bus, page, run_dir / "console", errors)
            system.launch_dir, system.video = run_dir, video
            page.goto(url_file.read_text().strip())
            assert _wait(system.driving, 40.0, 0.05), "the robot never started driving"
            yield system
        finally:
            browser.close()


def test_page_loads_without_errors_and_the_live_view_moves(system):
    page = system.page
    page.wait_for_function("Number(document.getElementById('live').dataset.frames || 0) >= 3", timeout=15000)
    first = page.locator("#live").get_attribute("src")
    page.wait_for_function(f"document.getElementById('live').src !== {first!r}", timeout=5000)
    # The new frame decodes a moment after its src changes (longer on a loaded machine).
    page.wait_for_function("document.getElementById('live').complete && "
                           "document.getElementById('live').naturalWidth > 0", timeout=5000)
    assert page.locator("#live").evaluate("img => img.naturalWidth") == 640
    assert "connected" in page.locator("#conn").inner_text()
    assert page.locator(f"#robot-{ROBOT}").is_visible()
    # The map draws the robot: some dark robot pixels on its canvas.
    assert page.locator("#map").evaluate(
        "c => { const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        " let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i] < 60 && d[i+3] > 0) n++; return n; }") > 100
    assert system.errors == []


def test_stop_halts_the_robot_and_resume_drives_on(system):
    page = system.page
    goal = system.far_goal()
    system.api_goal(*goal)
    assert _wait(system.driving, 10.0), "the robot was not driving before Stop"
    # From the click itself as the page saw it (wall clock, one machine), not from when
    # Playwright began checking the button was clickable.
    page.evaluate("document.getElementById('stop-all').addEventListener("
                  "'click', () => { window.stopClickedAtMs = Date.now(); }, {capture: true})")
    page.get_by_role("button", name="Stop all robots").click()
    assert _wait(system.still, 3.0, 0.002), "the robot never stood still after Stop"
    stop_s = time.time() - page.evaluate("window.stopClickedAtMs") / 1e3
    print(f"\nconsole Stop: click -> wheels under {STILL_MM_S:g} mm/s in {stop_s * 1e3:.0f} ms")
    # Halted until Resume: it stays still for 2 s (the planner keeps commanding on every frame).
    held = time.monotonic()
    while time.monotonic() - held < 2.0:
        assert system.still(), f"the robot moved while halted: {system.truth()}"
        time.sleep(0.02)
    before = system.distance_to(*goal)
    page.get_by_role("button", name="Resume", exact=True).click()
    assert _wait(system.driving, 5.0), "the robot did not drive on after Resume"
    assert _wait(lambda: system.distance_to(*goal) < before - 100, 10.0), "Resume did not drive on to the goal"
    assert system.errors == []
    # Last, so that a slow stop on a loaded machine does not leave the robot halted for the tests after.
    # The 0.3 s is a timing goal, measured by the figure printed above (-s): this bound
    # only catches a Stop that waits for something (a frame, a retry). On this 2-core machine,
    # with the browser and ten processes sharing it, the robot's own truth messages sometimes
    # arrive 150 ms late, in a burst, so the test sees the stop late.
    assert stop_s < STOP_BOUND_S, f"Stop took {stop_s * 1e3:.0f} ms from the click"


PLANNER_ANSWER_S = 15.0   # the planner's answer to an apply, on a loaded machine


@pytest.fixture(autouse=True)
def _no_dialog_left_open(request):
    """A test that fails with the parameters dialog open leaves it closed for the next
    (an open modal dialog takes every click on the page)."""
    yield
    if "system" in request.fixturenames:
        page = request.getfixturevalue("system").page
        if page.locator("#planner-dialog").evaluate("d => d.open"):
            page.locator("#planner-dialog").evaluate("d => d.close()")


def _wait_for_answer(page, condition: str) -> None:
    """Waits for the planner's answer in the dialog to meet the JavaScript condition on
    its text, naming what it says when it does not."""
    try:
        page.wait_for_function(f"(t => {condition})(document.getElementById('planner-answer').textContent)",
                               timeout=PLANNER_ANSWER_S * 1e3)
    except Exception as e:   # Playwright's TimeoutError
        raise AssertionError(f"the planner's answer {page.locator('#planner-answer').inner_text()!r} "
                             f"did not meet {condition} in {PLANNER_ANSWER_S:g} s") from e


def _planner_dialog(page):
    if not page.locator("#planner-dialog").evaluate("d => d.open"):
        page.get_by_role("button", name="Controller parameters…").click()
    page.wait_for_selector("#p-planner-fields-max_speed_mm_s", timeout=5000)
    return page.locator("#p-planner-fields-max_speed_mm_s")


def test_invalid_parameter_shows_the_planners_reason_and_changes_nothing(system):
    page = system.page
    _planner_dialog(page).fill("-5")
    page.locator("#planner-apply").click()
    answer = page.locator("#planner-answer")
    _wait_for_answer(page, "t.includes('rejected')")
    assert "max_speed_mm_s" in answer.inner_text()
    page.locator("#planner-dialog button[value=close]").click()
    values = page.request.get(page.url.split("?")[0] + "api/params/planner").json()["values"]
    assert values["max_speed_mm_s"] == 130.0


def test_valid_parameter_changes_the_commanded_wheel_speeds(system):
    page = system.page
    system.api_goal(*system.far_goal())
    assert _wait(lambda: (c := system.cmd()) and (c.vl_mm_s + c.vr_mm_s) / 2 > 90, 10.0), \
        "the planner never commanded full speed before the change"
    field = _planner_dialog(page)
    field.fill("50")
    system.api_goal(*system.far_goal())    # a loaded machine may be slow to fill the field: not at the goal yet
    page.locator("#planner-apply").click()
    _wait_for_answer(page, "t.startsWith('applied')")
    slow = lambda: (c := system.cmd()) and c.ctrl == "drive" and 0 < (c.vl_mm_s + c.vr_mm_s) / 2 <= 52
    assert _wait(slow, 5.0), f"the commanded speed did not drop to 50 mm/s: {system.cmd()}"
    page.locator("#planner-answer").evaluate("e => e.textContent = ''")
    _planner_dialog(page).fill("130")
    page.locator("#planner-apply").click()
    _wait_for_answer(page, "t.includes('=130')")
    page.locator("#planner-dialog button[value=close]").click()


def test_clicking_the_map_moves_the_goal_and_the_robot_heads_there(system):
    page = system.page
    t = system.truth()
    target = (-600.0, -450.0) if t.y_mm > 0 else (-600.0, 450.0)
    u, v = page.locator("#map").evaluate(
        f"c => {{ const [u, v] = mapGeometry(app.state).toPx({target[0]}, {target[1]});"
        f" const r = c.getBoundingClientRect(); return [u * r.width / c.width, v * r.height / c.height]; }}")
    before = system.distance_to(*target)
    page.locator("#map").click(position={"x": u, "y": v})
    # The robot may be driving away when the click lands: it turns round first (a 25 s bound
    # for a loaded machine; on a quiet one it is nearer within about 5 s).
    assert _wait(lambda: system.distance_to(*target) < before - 150, 25.0), \
        f"the robot did not head for the clicked point {target}: {system.truth()}"


def test_each_capture_produces_its_file(system):
    page = system.page
    folder = system.run_dir

    def capture(button: str) -> str:
        page.get_by_role("button", name=button).click()
        page.wait_for_function("document.getElementById('capture-answer').textContent.includes(':')", timeout=5000)
        text = page.locator("#capture-answer").inner_text()
        page.locator("#capture-answer").evaluate("e => e.textContent = ''")
        assert page.locator("#capture-answer").get_attribute("class") != "answer bad", text
        return text.rsplit(": ", 1)[-1]

    snapshot = capture("Snapshot")
    history = capture("Motion history")
    movie = capture("Start movie")
    log = capture("Start variable log")
    time.sleep(1.5)
    capture("Stop movie")
    capture("Stop variable log")
    for name, suffix in ((snapshot, ".png"), (history, ".png"), (movie, ".avi"), (log, ".csv")):
        path = folder / name
        assert path.suffix in (suffix, ".mp4") and path.stat().st_size > 0, name
    assert (folder / log).read_text().count("\n") >= 5    # header and a row per decision (10 Hz)
    link = page.locator("#files a", has_text=snapshot)
    link.wait_for(timeout=5000)
    response = page.request.get(page.url.split("?")[0] + f"files/{snapshot}")
    assert response.ok and response.body()[:8] == b"\x89PNG\r\n\x1a\n"
    assert page.request.get(page.url.split("?")[0] + "files/..%2Fconsole.url").status == 404
    assert system.errors == []


# --- the camera, the radio's serial port and the processes' state, from the page ----------

def _close_dialogs(page) -> None:
    """A dialog an earlier failed test left open would catch every click."""
    page.evaluate("document.querySelectorAll('dialog[open]').forEach(d => d.close())")


def _camera_answer(page, text: str) -> str:
    page.wait_for_function(f"document.getElementById('camera-answer').textContent.includes({text!r})", timeout=15000)
    answer = page.locator("#camera-answer").inner_text()
    page.locator("#camera-answer").evaluate("e => e.textContent = ''")
    return answer


def _use_source(page, kind: str, value: str = "") -> None:
    page.locator("#source-kind").select_option(kind)
    if kind != "emulated":
        page.locator("#source-value").fill(value)
    page.get_by_role("button", name="Use source").click()


def _leave_running(system, cam: str) -> None:
    """A camera test that fails while its camera is stopped would starve the tests after
    it (no frames, no commands, no radio): it starts the camera again on the way out."""
    response = system.page.request.post(system.page.url.split("?")[0] + "api/camera",
                                        data={"cam": cam, "running": True})
    assert response.ok, response.text()


def test_the_camera_stops_and_starts_from_the_page(system):
    page, frames = system.page, SampleCounter(system.bus.session, system.bus.keys.frame("cam0"))
    _close_dialogs(page)
    try:
        assert page.locator("#cam-select").input_value() == "cam0"
        page.wait_for_function("document.getElementById('camera-status').textContent.includes('running')",
                               timeout=10000)
        page.get_by_role("button", name="Stop camera").click()
        assert "stop camera: applied" in _camera_answer(page, "stop camera")
        page.wait_for_function("!document.getElementById('live-overlay').hidden", timeout=5000)
        assert page.locator("#live-overlay").inner_text() == "camera stopped"
        assert "stopped, source emulated" in page.locator("#camera-status").inner_text()
        time.sleep(0.3)                          # a frame already under way
        assert frames.during(1.5) == 0, "the emulated camera went on publishing after Stop camera"
        shown = int(page.locator("#live").get_attribute("data-frames"))
        page.get_by_role("button", name="Start camera").click()
        assert "start camera: applied" in _camera_answer(page, "start camera")
        page.wait_for_function("document.getElementById('live-overlay').hidden", timeout=5000)
        page.wait_for_function(f"Number(document.getElementById('live').dataset.frames) > {shown + 3}", timeout=10000)
        assert frames.during(1.0) > 0
        system.api_goal(*system.far_goal())      # the last test may have left it at its goal
        assert _wait(system.driving, 20.0), "the robot did not drive on once the camera was back"
    finally:
        frames.close()
        _leave_running(system, "cam0")
    assert system.errors == []


def test_the_camera_source_is_chosen_from_the_page_and_refusals_give_the_reason(system, tmp_path):
    page = system.page
    _close_dialogs(page)
    try:
        _choose_sources(page, tmp_path)
    finally:
        for cam in ("cam1", "cam0"):
            _leave_running(system, cam)
    assert system.errors == []


def _choose_sources(page, tmp_path) -> None:
    # The emulated field renders its scene only, and says so.
    _use_source(page, "device", "7")
    answer = _camera_answer(page, "source 7")
    assert "rejected" in answer and "emulated field" in answer and "camera process" in answer
    # The real camera (cam1, the camera service) opens what it is given, or says why not.
    page.locator("#cam-select").select_option("cam1")
    page.wait_for_function("document.getElementById('live').naturalWidth === %d" % VIDEO_SIZE[0], timeout=15000)
    page.wait_for_function("document.getElementById('camera-status').textContent.includes('(camera)')",
                           timeout=10000)
    missing = tmp_path / "not-here.avi"
    _use_source(page, "file", str(missing))
    assert f"rejected: file not found: {missing}" in _camera_answer(page, "not-here.avi")
    _use_source(page, "device", "7")
    assert "rejected: no such device 7" in _camera_answer(page, "source 7")
    other = write_video(tmp_path / "other.avi", OTHER_VIDEO_SIZE, 200)
    _use_source(page, "file", str(other))
    assert "applied" in _camera_answer(page, "other.avi")
    # The live view shows the new source's frames, the status its name.
    page.wait_for_function("document.getElementById('live').naturalWidth === %d" % OTHER_VIDEO_SIZE[0],
                           timeout=15000)
    assert str(other) in page.locator("#camera-status").inner_text()
    page.get_by_role("button", name="Stop camera").click()
    assert "applied" in _camera_answer(page, "stop camera")
    page.wait_for_function("document.getElementById('live-overlay').textContent === 'camera stopped'", timeout=5000)
    page.get_by_role("button", name="Start camera").click()
    assert "applied" in _camera_answer(page, "start camera")
    page.locator("#cam-select").select_option("cam0")
    page.wait_for_function("document.getElementById('live').naturalWidth === 640", timeout=15000)


def _frames_ok(system) -> int:
    t = system.truth()
    return t.link_frames_ok if t else 0


def _radio_answer(page, text: str) -> str:
    page.wait_for_function(f"document.getElementById('radio-answer').textContent.includes({text!r})", timeout=10000)
    answer = page.locator("#radio-answer").inner_text()
    page.locator("#radio-answer").evaluate("e => e.textContent = ''")
    return answer


def _serial(page, port: str | None = None, baud: int | None = None) -> None:
    row = page.locator("#link-radio0")
    if port is not None:
        row.get_by_label("serial port of radio0").fill(port)
    if baud is not None:
        row.get_by_label("baud of radio0").fill(str(baud))
    row.get_by_role("button", name="Apply radio0").click()


def test_serial_port_options_of_the_radio_change_live_from_the_page(system, tmp_path):
    page = system.page
    _close_dialogs(page)
    robot_port = str(pty_path(system.launch_dir, "radio0"))
    port_field = page.locator("#link-radio0").get_by_label("serial port of radio0")
    page.wait_for_function(f"document.querySelector('#link-radio0 [data-field=port]').value === {robot_port!r}",
                           timeout=10000)
    assert page.locator("#link-radio0").get_by_label("baud of radio0").input_value() == "9600"
    # A port that is not there: refused, the robot's port kept (its firmware goes on taking frames).
    _serial(page, port="/dev/ttyFIELDNAV9")
    answer = _radio_answer(page, "radio0:")
    assert "rejected" in answer and "cannot open /dev/ttyFIELDNAV9" in answer and f"still on {robot_port}" in answer
    assert port_field.input_value() == robot_port
    before = _frames_ok(system)
    assert _wait(lambda: _frames_ok(system) > before + 5, 5.0), "the robot lost its radio after a refused port"
    # Another baud on the same port: set on the open port.
    _serial(page, baud=19200)
    assert f"applied: {robot_port} at 19200 baud" in _radio_answer(page, "radio0:")
    # Another port: a pty of the test's own. The bytes go there; the robot hears nothing more.
    master, slave = pty.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    spare = tmp_path / "spare.pty"
    spare.symlink_to(os.ttyname(slave))
    try:
        _serial(page, port=str(spare), baud=9600)
        assert f"applied: {spare} at 9600 baud" in _radio_answer(page, "radio0:")
        received = bytearray()

        def read_spare():
            try:
                received.extend(os.read(master, 65536))
            except BlockingIOError:
                pass
            return len(received) >= 64
        assert _wait(read_spare, 10.0, 0.02), "the radio's frames never reached the new port"
        assert received.count(b"\xff\x01") >= 2     # preamble 0xFF, start byte 0x01 (firmware/PROTOCOL.md)
        time.sleep(0.5)
        stalled = _frames_ok(system)
        time.sleep(1.0)
        assert _frames_ok(system) == stalled, "frames still reached the robot's port after the switch"
        # Back to the robot's port: it drives again.
        _serial(page, port=robot_port)
        assert f"applied: {robot_port} at 9600 baud" in _radio_answer(page, "radio0:")
        assert _wait(lambda: _frames_ok(system) > stalled + 5, 10.0), "the robot got no frames after switching back"
    finally:
        os.close(master)
        os.close(slave)
    assert system.errors == []


def test_killing_a_process_turns_it_down_on_the_page(system):
    """Last in this file: the planner stays down (the test's launcher does not restart it)."""
    page = system.page
    badge = lambda label: page.locator(f'#processes [data-process="{label}"]')
    for label in ("planner", "vision:cam0", "radio:radio0", "field-emu:cam0", "robot-emu:radio0", "camera:cam1"):
        badge(label).wait_for(timeout=10000)
        assert badge(label).get_attribute("data-alive") == "true", label
    assert badge("planner").inner_text() == "planner alive"
    planner = next(c for c in system.launcher.children if c.process.service == "planner")
    os.kill(planner.popen.pid, signal.SIGKILL)
    page.wait_for_function("document.querySelector('#processes [data-process=\"planner\"]')"
                           ".dataset.alive === 'false'", timeout=10000)
    assert badge("planner").inner_text() == "planner down"
    assert badge("vision:cam0").get_attribute("data-alive") == "true"
    assert system.errors == []


def test_a_lost_router_is_shown_on_the_page(system):
    """After the planner's: the bus goes away under the console, and the page says so."""
    page = system.page
    assert page.locator("#conn").inner_text() == "bus: connected"
    router = next(c for c in system.launcher.children if c.process.service == "router")
    os.kill(router.popen.pid, signal.SIGKILL)
    page.wait_for_function("document.getElementById('conn').textContent === 'bus: no router reachable'",
                           timeout=15000)
    assert "bad" in page.locator("#conn").get_attribute("class")
    assert system.errors == []
