"""``fieldnav foxglove``: the live bus in Foxglove, over its WebSocket protocol (foxglove-sdk).

Open Foxglove, connect to ``ws://HOST:8765`` and load docs/foxglove-layout.json: the
camera, the robots in 3D and the controller's plots. Channels appear as their keys are
first heard; each carries the views of fieldnav/records/views.py, and a view that no
client is subscribed to costs nothing (frames are JPEG-encoded only when watched).
"""
from __future__ import annotations

import argparse
import json
import threading
from pathlib import Path

import msgspec
import zenoh

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.core.messages import decoder
from fieldnav.core.topics import UnknownTopic, topic_of
from fieldnav.records.mcapfile import resolve_keys
from fieldnav.records.views import View, views_of


class Bridge:
    """Bus samples to Foxglove channels, one channel per view topic, made on first use."""

    def __init__(self, namespace: str, log) -> None:
        import foxglove
        self._foxglove = foxglove
        self.namespace = namespace
        self.log = log
        self._channels: dict[str, object] = {}
        self._decoders: dict[str, msgspec.msgpack.Decoder] = {}
        self._lock = threading.Lock()
        self.failures = 0

    def _channel(self, view: View):
        with self._lock:
            channel = self._channels.get(view.topic)
            if channel is None:
                schema = self._foxglove.Schema(name=view.schema_name, encoding=view.schema_encoding,
                                               data=view.schema_data)
                channel = self._foxglove.Channel(view.topic, schema=schema, message_encoding=view.message_encoding)
                self._channels[view.topic] = channel
            return channel

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        prefix = f"{self.namespace}/" if self.namespace else ""
        relative = key[len(prefix):] if prefix else key
        try:
            topic = topic_of(relative)
            decode = self._decoders.get(topic.name)
            if decode is None:
                decode = self._decoders[topic.name] = decoder(topic.message)
            message = decode.decode(sample.payload.to_bytes())
            log_time = getattr(message, "stamp_ns", None)
            image_topic = "/" + relative + "/image"
            existing = self._channels.get(image_topic)
            if existing is not None and not existing.has_sinks():
                return        # nobody watches the camera: skip the JPEG encoding
            for view in views_of(relative, message):
                self._channel(view).log(view.data, log_time=log_time)
        except (UnknownTopic, msgspec.DecodeError, msgspec.ValidationError, ValueError) as exc:
            self.failures += 1
            if self.failures == 1:
                self.log.warning("cannot show a sample on %s: %s", key, exc)


def layout(robot_id: int = 1, cam: str = "cam0") -> str:
    """The Foxglove layout of docs/foxglove-layout.json: camera, field in 3D, the
    controller's plots (thesis figs. 4.15-4.16) and wheel commands, built with the SDK's
    layout types so that it follows the panels' current configuration format."""
    import foxglove.layouts as fl
    robot = f"/robot/{robot_id}"
    plot = lambda title, *paths: fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[fl.PlotSeries(value=p, label=p.rsplit(".", 1)[1], enabled=True, timestamp_method="receiveTime")
               for p in paths], show_legend=True, time_window_mode="sliding", following_view_width=30.0))
    left = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=fl.ImagePanel(title="camera", config=fl.ImageConfig(
            image_mode=fl.ImageModeConfig(image_topic=f"/camera/{cam}/frame/image")))),
        fl.SplitItem(content=fl.ThreeDeePanel(title="field", config=fl.ThreeDeeConfig(
            follow_tf="field", follow_mode="follow-none",
            topics={"/field/poses/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)}))),
    ])
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=plot("wheel commands (mm/s)", f"{robot}/cmd.vl_mm_s", f"{robot}/cmd.vr_mm_s",
                                  f"{robot}/truth.vl_mm_s", f"{robot}/truth.vr_mm_s")),
        fl.SplitItem(content=plot("orientations (rad)", f"{robot}/trace.theta_dtg_rad", f"{robot}/trace.theta_oa_rad",
                                  f"{robot}/trace.theta_ref_rad")),
        fl.SplitItem(content=plot("arbitration weights", f"{robot}/trace.weight_oa", f"{robot}/trace.weight_gtr")),
        fl.SplitItem(content=plot("distances (mm)", f"{robot}/trace.goal_dist_mm", f"{robot}/trace.obs_dist_mm")),
        fl.SplitItem(content=fl.RawMessagesPanel(title="radio", config=fl.RawMessagesConfig(
            topic_path="/radio/radio0/stats"))),
    ])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=left), fl.SplitItem(proportion=2, content=right)])).to_json()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav foxglove", description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765)")
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1; 0.0.0.0: every)")
    parser.add_argument("--keys", nargs="+", metavar="PATTERN", help="only these topic names or keys")
    parser.add_argument("--write-layout", metavar="FILE.json",
                        help="write the Foxglove layout (docs/foxglove-layout.json) and exit")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("foxglove")
    if args.write_layout:
        Path(args.write_layout).write_text(json.dumps(json.loads(layout()), indent=2) + "\n")
        return 0
    try:
        keys = resolve_keys(args.keys, args.ns)
    except UnknownTopic as exc:
        log.error("%s", exc)
        return 2
    try:
        import foxglove
    except ImportError:
        log.error("the foxglove-sdk package is not installed (pip install foxglove-sdk)")
        return 2
    stop = stop_event_on_signals()
    bridge = Bridge(args.ns, log)
    try:
        server = foxglove.start_server(name="fieldnav", host=args.host, port=args.port)
    except Exception as exc:   # the SDK raises its own error types for a taken port
        log.error("cannot serve Foxglove on %s:%d: %s", args.host, args.port, exc)
        return 2
    try:
        with Bus("foxglove", BusOptions.from_args(args)) as bus:
            subscribers = [bus.session.declare_subscriber(k, bridge.on_sample) for k in keys]
            log.info("Foxglove: connect to ws://%s:%d (bus keys %s)", args.host, server.port, ", ".join(keys))
            stop.wait()
            for sub in subscribers:
                sub.undeclare()
    except RuntimeError as exc:
        log.error("%s", exc)
        return 2
    finally:
        server.stop()
    log.info("stopped")
    return 0
