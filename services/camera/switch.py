"""Start, stop and source choice of one camera, answered: the thesis's camera controls (3.6.1.2).

The camera service and the emulated field both answer ``camera/<cam>/control`` queries
(``CameraControl``) with a ``ParamsAnswer`` through this one piece. What opening a
source means is the service's business, passed in as ``switch_to``: the camera
service re-opens its OpenCV capture, the emulated field takes only ``emulated``. A
request is applied as a whole or not at all: a source that cannot be opened leaves
the old source and the running state as they were.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

from fieldnav.core.messages import CameraControl, ParamsAnswer

EMULATED = "emulated"   # the source name of the emulated field's rendered camera


def emulated_only(source: str) -> str:
    """The emulated field's refusal of any other source (a real one needs a camera process)."""
    return (f"source {source!r} refused: this camera is the emulated field's, which renders its scene only; "
            f"a device, file or URL is read by a camera process (service = \"camera\", source = \"...\" "
            f"in the topology)")


class CameraSwitch:
    """Whether one camera publishes, and from which source; safe to call from Zenoh's threads.

    ``switch_to(source)`` opens a new source and returns None, or returns why it cannot
    (the old source stays in use); ``on_running(running)`` is told of each start and stop.
    """

    def __init__(self, service: str, cam: str, source: str, switch_to: Callable[[str], str | None],
                 on_running: Callable[[bool], None] = lambda running: None) -> None:
        self.service = service
        self.cam = cam
        self.source = source
        self.running = True
        self._switch_to = switch_to
        self._on_running = on_running
        self._lock = threading.Lock()

    def values(self) -> dict:
        return {"cam": self.cam, "running": self.running, "source": self.source}

    def handle(self, request: CameraControl) -> ParamsAnswer:
        with self._lock:
            if request.source is not None and request.source != self.source:
                reason = self._switch_to(request.source)
                if reason:
                    return ParamsAnswer(seq=request.seq, stamp_ns=time.time_ns(), service=self.service,
                                        applied=False, reason=reason, values=self.values())
                self.source = request.source
            if request.running is not None and request.running != self.running:
                self.running = request.running
                self._on_running(self.running)
            return ParamsAnswer(seq=request.seq, stamp_ns=time.time_ns(), service=self.service, applied=True,
                                values=self.values())
