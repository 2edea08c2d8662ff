"""Makes docs/images/console.png: the operator console driving the demo, in a real Chromium.

    python docs/images/make_console_image.py      (from the repository root, with fieldnav[test] installed
                                                   and Chromium at /usr/bin/chromium)

Starts deploy/demo.toml (on a free router port, the console on a free HTTP port), opens
the console's page headless, waits until the robot drives and the plots have a few
seconds of history, and screenshots the whole page.
"""
from __future__ import annotations

import dataclasses
import socket
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
CHROMIUM = "/usr/bin/chromium"
HISTORY_S = 8.0          # seconds of plots and trail before the picture is taken
START_TIMEOUT_S = 60.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    from playwright.sync_api import sync_playwright

    from fieldnav.apps.launcher import Launcher
    from fieldnav.core.topology import load_topology

    topology = dataclasses.replace(load_topology(REPO / "deploy" / "demo.toml"),
                                   router=f"tcp/127.0.0.1:{free_port()}")
    with tempfile.TemporaryDirectory(prefix="fieldnav-console-image-") as scratch:
        run_dir = Path(scratch)
        url_file = run_dir / "console" / "console.url"
        with Launcher(topology, run_dir, echo=False), sync_playwright() as p:
            deadline = time.monotonic() + START_TIMEOUT_S
            while not url_file.exists():
                if time.monotonic() > deadline:
                    print("make_console_image: the console never wrote its URL", file=sys.stderr)
                    return 1
                time.sleep(0.1)
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
            try:
                page = browser.new_page(viewport={"width": 1300, "height": 1000})
                page.goto(url_file.read_text().strip())
                page.wait_for_function("Number(document.getElementById('live').dataset.frames || 0) >= 5",
                                       timeout=int(START_TIMEOUT_S * 1000))
                page.wait_for_selector("#robot-1", timeout=int(START_TIMEOUT_S * 1000))
                time.sleep(HISTORY_S)
                page.screenshot(path=str(HERE / "console.png"), full_page=True)
            finally:
                browser.close()
    print(f"wrote {HERE / 'console.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
