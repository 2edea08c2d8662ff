"""The console's web side: a Starlette app, one WebSocket per page, JSON commands.

The WebSocket carries the live view: binary messages are JPEGs (a one-byte kind,
``F`` a camera frame with the overlay or ``S`` the segmentation preview, then the
camera name and a newline, then the JPEG), text messages are the state as JSON at the
camera's rate. A slow page gets the newest frame, never a queue of old ones.

Commands are small JSON POSTs under ``/api/``. Those that wait on an answer (params,
camera start/stop/source, radio port/baud) run on worker threads; a stop is one Zenoh put, done at once on the loop.
Nothing the page sends is run as code: the navigator is chosen only among the
registered names, parameters are checked by the planner or vision, files are served
only by bare name from the run folder.
"""
from __future__ import annotations

import asyncio
import contextlib
import hmac
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.requests import HTTPConnection, Request
from starlette.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket

from fieldnav.services.console.capture import Capture
from fieldnav.services.console.core import ConsoleCore, decode_frame, thresholds_from_values
from fieldnav.services.planner.registry import list_navigators

log = logging.getLogger("fieldnav.console")

STATIC = Path(__file__).parent / "static"
STATE_PERIOD_S = 0.1          # the camera's rate: the map and panels move with the frames
TOKEN_COOKIE = "fieldnav_console_token"
SOURCE_LENGTH_LIMIT = 1024    # characters of a camera source or serial port (messages.SourceText)


@dataclass(eq=False)   # pages are kept in a set, by identity
class Page:
    """One connected page: the newest of each thing to send, and a wake-up."""

    socket: WebSocket
    cam: str | None = None
    pending: dict = field(default_factory=dict)     # kind -> bytes, newest only
    wake: asyncio.Event = field(default_factory=asyncio.Event)


class Hub:
    """The pages, and the handover from the render thread to the event loop."""

    def __init__(self) -> None:
        self.pages: set[Page] = set()
        self.loop: asyncio.AbstractEventLoop | None = None

    def from_thread(self, kind: bytes, cam: str, jpeg: bytes) -> None:
        loop = self.loop
        if loop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(self._offer, kind, cam, jpeg)

    def _offer(self, kind: bytes, cam: str, jpeg: bytes) -> None:
        message = kind + cam.encode() + b"\n" + jpeg
        for page in self.pages:
            if page.cam in (None, cam):
                page.pending[kind] = message
                page.wake.set()


@dataclass
class Settings:
    links: dict[str, dict]            # link -> {"port", "baud"}, from the topology
    token: str | None = None          # required on every request when set
    fps: float = 10.0


def _json_error(status: int, reason: str) -> JSONResponse:
    return JSONResponse({"ok": False, "reason": reason}, status_code=status)


def _answer_json(answer) -> dict:
    if answer is None:
        return {"ok": False, "applied": False, "reason": "no answer within the timeout: is the service running?"}
    return {"ok": answer.applied, "applied": answer.applied, "reason": answer.reason, "values": answer.values,
            "service": answer.service}


def build_app(core: ConsoleCore, capture: Capture, settings: Settings) -> Starlette:
    hub = Hub()
    core.on_frame = lambda cam, jpeg: hub.from_thread(b"F", cam, jpeg)
    core.on_preview = lambda cam, jpeg: hub.from_thread(b"S", cam, jpeg)
    core.on_annotated = lambda cam, image, frame: capture.add_frame(cam, image, frame, decode_frame(frame))

    def on_poses(poses):
        t_s = poses.stamp_ns / 1e9
        for p in poses.robots:
            if not p.missing:
                capture.add_pose(p.id, t_s, p.x_mm, p.y_mm, p.theta_rad)
        if poses.goal is not None:
            capture.set_goal(poses.goal.x_mm, poses.goal.y_mm, poses.goal.radius_mm)

    core.on_poses_hook = on_poses
    core.on_trace_hook = lambda trace: capture.add_trace(trace.stamp_ns / 1e9, trace)

    async def index(request: Request) -> Response:
        response = FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})
        if settings.token and request.query_params.get("token"):
            response.set_cookie(TOKEN_COOKIE, settings.token, httponly=True, samesite="strict")
        return response

    async def info(request: Request) -> Response:
        return JSONResponse({"navigators": list_navigators(), "links": settings.links, "fps": settings.fps})

    async def state(request: Request) -> Response:
        return JSONResponse(core.snapshot() | {"recording": capture.recording()})

    async def body(request: Request) -> dict:
        try:
            data = await request.json()
        except ValueError:
            data = None
        if not isinstance(data, dict):
            raise ValueError("the request body must be a JSON object")
        return data

    def robot_ids(data: dict) -> list[int]:
        ids = data.get("robots", [])
        if not isinstance(ids, list) or not all(isinstance(i, int) and 0 <= i <= 250 for i in ids):
            raise ValueError("robots must be a list of robot ids 0-250")
        return ids

    async def halt(request: Request) -> Response:
        try:
            data = await body(request)
            ids = robot_ids(data)
        except ValueError as exc:
            return _json_error(400, str(exc))
        core.halt(bool(data.get("halt", True)), ids)
        return JSONResponse({"ok": True, "halt": bool(data.get("halt", True)), "robots": ids})

    async def exit_program(request: Request) -> Response:
        try:
            data = await body(request)
            ids = robot_ids(data)
        except ValueError as exc:
            return _json_error(400, str(exc))
        if data.get("confirm") is not True:
            return _json_error(400, "exit needs confirm: true")
        core.halt(True, ids, exit_program=True)
        return JSONResponse({"ok": True, "halted": True, "robots": ids})

    async def goal(request: Request) -> Response:
        try:
            data = await body(request)
            rid, x, y = int(data["robot"]), float(data["x_mm"]), float(data["y_mm"])
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError("x_mm and y_mm must be finite")
        except (ValueError, KeyError, TypeError) as exc:
            return _json_error(400, f"goal: {exc}")
        core.goal(rid, x, y)
        return JSONResponse({"ok": True, "robot": rid, "x_mm": x, "y_mm": y})

    async def params(request: Request) -> Response:
        service = request.path_params["service"]
        if service not in ("planner", "vision"):
            return _json_error(404, f"no parameters for {service!r} (planner, vision)")
        if request.method == "GET":
            values = {}
        else:
            try:
                values = (await body(request)).get("values", {})
                if not isinstance(values, dict):
                    raise ValueError("values must be an object")
            except ValueError as exc:
                return _json_error(400, str(exc))
            if "navigator" in values and values["navigator"] not in list_navigators():
                return _json_error(400, f"navigator {values['navigator']!r} is not a registered one "
                                        f"({', '.join(list_navigators())})")
        answer = await run_in_threadpool(core.ask, service, values)
        if answer is not None and service == "planner":
            v = answer.values
            if isinstance(v.get("sensor_range_mm"), (int, float)):
                core.sensor_range_mm = float(v["sensor_range_mm"])
            if isinstance(v.get("sensor_half_angle_deg"), (int, float)):
                core.sensor_half_angle_rad = math.radians(float(v["sensor_half_angle_deg"]))
        return JSONResponse(_answer_json(answer))

    def name(data: dict, field: str) -> str:
        value = data.get(field)
        if not isinstance(value, str) or not value or len(value) > 64 or any(c in value for c in "/*$?#@"):
            raise ValueError(f"{field} must be a camera or link name (no '/', no wildcards)")
        return value

    def optional(data: dict, field: str, kind: type):
        """A field that may be absent; ``type is``: true is no baud, 1 no source."""
        value = data.get(field)
        if value is None:
            return None
        if type(value) is not kind or (kind is str and not 0 < len(value) <= SOURCE_LENGTH_LIMIT):
            raise ValueError(f"{field} must be a {kind.__name__}" + (" of 1-1024 characters" if kind is str else ""))
        return value

    async def device_answer(request: Request, read_fields, ask, nobody_answered: str) -> Response:
        """One device query: the request's fields read (400 naming a bad one), asked over the bus,
        and the device's own answer; ``nobody_answered`` is formatted with the first field."""
        try:
            fields = read_fields(await body(request))
        except ValueError as exc:
            return _json_error(400, str(exc))
        answer = await run_in_threadpool(ask, *fields)
        if answer is None:
            return JSONResponse({"ok": False, "applied": False, "reason": nobody_answered.format(fields[0])})
        return JSONResponse(_answer_json(answer))

    def camera_fields(data: dict) -> tuple:
        return name(data, "cam"), optional(data, "running", bool), optional(data, "source", str)

    def radio_fields(data: dict) -> tuple:
        link, port, baud = name(data, "link"), optional(data, "port", str), optional(data, "baud", int)
        if baud is not None and not 50 <= baud <= 4_000_000:
            raise ValueError("baud must be 50-4000000")
        return link, port, baud

    async def camera(request: Request) -> Response:
        """Start, stop or switch a camera; the camera service's (or emulated field's) answer."""
        return await device_answer(request, camera_fields, core.camera,
                                   "no camera {} answered: is its field-emu or camera process running?")

    async def radio(request: Request) -> Response:
        """New serial options for a radio link; the radio's answer."""
        return await device_answer(request, radio_fields, core.radio,
                                   "no radio on link {} answered: is its radio process running?")

    async def preview(request: Request) -> Response:
        try:
            data = await body(request)
        except ValueError as exc:
            return _json_error(400, str(exc))
        if not data.get("on", True):
            core.preview_thresholds = None
            return JSONResponse({"ok": True, "preview": False})
        values = data.get("values", {})
        if not isinstance(values, dict):
            return _json_error(400, "values must be an object")
        core.preview_thresholds = thresholds_from_values(values)
        return JSONResponse({"ok": True, "preview": True, "thresholds": core.preview_thresholds})

    actions = {"snapshot": capture.snapshot, "motion_history": capture.motion_history,
               "movie_start": capture.movie_start, "movie_stop": capture.movie_stop,
               "log_start": capture.log_start, "log_stop": capture.log_stop}

    async def do_capture(request: Request) -> Response:
        action = actions.get(request.path_params["action"])
        if action is None:
            return _json_error(404, f"no capture {request.path_params['action']!r} ({', '.join(actions)})")
        try:
            path = await run_in_threadpool(action)
        except (LookupError, OSError, ValueError) as exc:
            return _json_error(409, str(exc))
        return JSONResponse({"ok": True, "file": path.name if path else None, "recording": capture.recording()})

    async def files(request: Request) -> Response:
        return JSONResponse({"files": capture.files()})

    async def download(request: Request) -> Response:
        try:
            path = capture.file(request.path_params["name"])
        except LookupError as exc:
            return PlainTextResponse(str(exc), status_code=404)
        return FileResponse(path, filename=path.name)

    async def stream(socket: WebSocket) -> None:
        await socket.accept()
        page = Page(socket)
        hub.pages.add(page)
        if len(hub.pages) == 1:
            await run_in_threadpool(core.set_streaming, True)

        async def sender():
            while True:
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(page.wake.wait(), STATE_PERIOD_S)
                page.wake.clear()
                pending, page.pending = page.pending, {}
                for message in pending.values():
                    await socket.send_bytes(message)
                await socket.send_json(core.snapshot() | {"recording": capture.recording()})

        async def receiver():
            while True:
                message = await socket.receive_json()
                if isinstance(message, dict) and "cam" in message:
                    page.cam = message["cam"] or None

        tasks = [asyncio.create_task(sender()), asyncio.create_task(receiver())]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(BaseException):
                    await task
            hub.pages.discard(page)
            if not hub.pages:
                await run_in_threadpool(core.set_streaming, False)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        hub.loop = asyncio.get_running_loop()
        yield
        hub.loop = None
        for page in list(hub.pages):
            with contextlib.suppress(Exception):
                await page.socket.close()

    routes = [
        Route("/", index),
        Route("/api/info", info),
        Route("/api/state", state),
        Route("/api/halt", halt, methods=["POST"]),
        Route("/api/exit", exit_program, methods=["POST"]),
        Route("/api/goal", goal, methods=["POST"]),
        Route("/api/params/{service}", params, methods=["GET", "POST"]),
        Route("/api/preview", preview, methods=["POST"]),
        Route("/api/camera", camera, methods=["POST"]),
        Route("/api/radio", radio, methods=["POST"]),
        Route("/api/capture/{action}", do_capture, methods=["POST"]),
        Route("/api/files", files),
        Route("/files/{name}", download),
        WebSocketRoute("/ws", stream),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    middleware = [Middleware(TokenGate, token=settings.token)] if settings.token else []
    return Starlette(routes=routes, middleware=middleware, lifespan=lifespan)


class TokenGate:
    """Every request (HTTP or WebSocket) carries the token: ``?token=``, the cookie the
    page gets with it, or an ``X-Console-Token`` header. Plain ASGI, so it gates both."""

    def __init__(self, app, token: str) -> None:
        self.app = app
        self.token = token.encode()

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        conn = HTTPConnection(scope)
        given = (conn.query_params.get("token") or conn.cookies.get(TOKEN_COOKIE)
                 or conn.headers.get("x-console-token") or "")
        if hmac.compare_digest(given.encode(), self.token):
            return await self.app(scope, receive, send)
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 4401})
            return
        await PlainTextResponse("console: a token is required (?token=...)", status_code=401)(scope, receive, send)
