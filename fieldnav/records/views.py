"""What Foxglove sees of a bus message: the same data in encodings its panels read.

Every key gets a JSON channel (``/<key>``) whose schema is ``msgspec.json.schema`` of the
topic table's Struct, so the plot and raw-message panels show every field by name.
Camera frames get a ``foxglove.CompressedImage`` (``/<key>/image``) for the image panel
instead (a JSON copy of 900 KB of pixels helps nobody), and ``field/poses`` also a
``foxglove.SceneUpdate`` (``/field/poses/scene``) that the 3D panel draws in the
``field`` frame: robots as arrows, goal as a disc, obstacles as outlines.
Foxglove's own types are protobuf, with the schemas the foxglove-sdk package ships.
"""
from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass

import cv2
import msgspec
import numpy as np

from fieldnav.core.messages import CameraFrame, FieldPoses

FIELD_FRAME = "field"          # the 3D panel's frame: field mm as metres, z up
JPEG_QUALITY = 85              # cv2 IMWRITE_JPEG_QUALITY, 0-100: ~40 KB per 640x480 emulated frame
MM_PER_M = 1000.0
ROBOT_ARROW_M = 0.08           # drawn length of a robot's heading arrow
OBSTACLE_HEIGHT_M = 0.05


@dataclass(frozen=True)
class View:
    """One message on one Foxglove/MCAP channel."""

    topic: str
    schema_name: str
    schema_encoding: str       # "jsonschema" or "protobuf"
    schema_data: bytes
    message_encoding: str      # "json" or "protobuf"
    data: bytes


@functools.lru_cache(maxsize=None)
def json_schema(message_type: type[msgspec.Struct]) -> bytes:
    """A self-contained JSON Schema (draft 2020-12) of one message Struct."""
    schema = msgspec.json.schema(message_type)
    # msgspec puts the Struct under $defs and refers to it; Foxglove reads the top level,
    # so the Struct's own definition goes up there, keeping the $defs its fields refer to.
    ref = schema.get("$ref", "")
    if ref.startswith("#/$defs/"):
        defs = schema["$defs"]
        top = dict(defs[ref.rsplit("/", 1)[1]])
        top["$defs"] = defs
        schema = top
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return json.dumps(_nullable_numbers(schema)).encode()


def _nullable_numbers(node):
    """JSON has no infinity: msgspec writes a non-finite float (obs_dist_mm = inf, nothing
    seen) as null, so every number field may also be null."""
    if isinstance(node, dict):
        node = {k: _nullable_numbers(v) for k, v in node.items()}
        if node.get("type") == "number":
            node["type"] = ["number", "null"]
        return node
    if isinstance(node, list):
        return [_nullable_numbers(v) for v in node]
    return node


def schema_name(message_type: type) -> str:
    return f"fieldnav.{message_type.__name__}"


@functools.lru_cache(maxsize=None)
def _foxglove_schema(name: str) -> tuple[str, bytes]:
    import foxglove.messages
    schema = getattr(foxglove.messages, name).get_schema()
    return schema.name, bytes(schema.data)


def _foxglove_view(topic: str, message) -> View:
    name, data = _foxglove_schema(type(message).__name__)
    return View(topic, name, "protobuf", data, "protobuf", bytes(message.encode()))


def _timestamp(stamp_ns: int):
    from foxglove.messages import Timestamp
    return Timestamp(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000)


def frame_pixels(frame: CameraFrame) -> np.ndarray:
    """The frame as an H×W×3 BGR array, whether it travels raw (bgr8) or as a JPEG."""
    if frame.encoding == "jpeg":
        image = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"CameraFrame {frame.cam} seq {frame.seq}: data is not a JPEG")
        return image
    if frame.encoding != "bgr8":
        raise ValueError(f"CameraFrame {frame.cam} seq {frame.seq}: unknown encoding {frame.encoding!r}")
    return np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)


def jpeg_of(frame: CameraFrame, quality: int = JPEG_QUALITY) -> bytes:
    if frame.encoding == "jpeg":
        return frame.data
    ok, buffer = cv2.imencode(".jpg", frame_pixels(frame), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"CameraFrame {frame.cam} seq {frame.seq}: JPEG encoding failed")
    return buffer.tobytes()


def as_jpeg_frame(frame: CameraFrame, quality: int = JPEG_QUALITY) -> CameraFrame:
    """The same message with its pixels as a JPEG (encoding "jpeg"): 20x smaller on disk."""
    return msgspec.structs.replace(frame, data=jpeg_of(frame, quality), encoding="jpeg")


def as_bgr8_frame(frame: CameraFrame) -> CameraFrame:
    """The message as services expect it on the bus: raw BGR pixels."""
    if frame.encoding == "bgr8":
        return frame
    image = frame_pixels(frame)
    return msgspec.structs.replace(frame, data=image.tobytes(), encoding="bgr8",
                                   width=image.shape[1], height=image.shape[0])


def image_view(topic: str, frame: CameraFrame) -> View:
    from foxglove.messages import CompressedImage
    return _foxglove_view(topic, CompressedImage(timestamp=_timestamp(frame.stamp_ns), frame_id=frame.cam,
                                                 data=jpeg_of(frame), format="jpeg"))


def _yaw(theta_rad: float):
    from foxglove.messages import Quaternion
    return Quaternion(x=0.0, y=0.0, z=math.sin(theta_rad / 2), w=math.cos(theta_rad / 2))


def scene_view(topic: str, poses: FieldPoses) -> View:
    """Robots, goal and obstacles of one vision frame for the 3D panel (metres, field frame)."""
    from foxglove.messages import (ArrowPrimitive, Color, CylinderPrimitive, LinePrimitive, LinePrimitiveLineType,
                                   Point3, Pose, SceneEntity, SceneUpdate, TextPrimitive, Vector3)
    stamp = _timestamp(poses.stamp_ns)
    m = lambda mm: mm / MM_PER_M
    flat = lambda x, y, z=0.0: Pose(position=Vector3(x=x, y=y, z=z), orientation=_yaw(0.0))
    entities = []
    for robot in poses.robots:
        colour = Color(r=0.6, g=0.6, b=0.6, a=0.6) if robot.missing else Color(r=0.1, g=0.4, b=1.0, a=1.0)
        pose = Pose(position=Vector3(x=m(robot.x_mm), y=m(robot.y_mm), z=0.01), orientation=_yaw(robot.theta_rad))
        entities.append(SceneEntity(
            timestamp=stamp, frame_id=FIELD_FRAME, id=f"robot/{robot.id}",
            arrows=[ArrowPrimitive(pose=pose, shaft_length=ROBOT_ARROW_M * 0.6, shaft_diameter=0.02,
                                   head_length=ROBOT_ARROW_M * 0.4, head_diameter=0.05, color=colour)],
            texts=[TextPrimitive(pose=flat(m(robot.x_mm), m(robot.y_mm), 0.08), billboard=True, font_size=14.0,
                                 scale_invariant=True, color=Color(r=1, g=1, b=1, a=1), text=f"robot {robot.id}")]))
    if poses.goal is not None:
        d = 2 * m(poses.goal.radius_mm)
        entities.append(SceneEntity(
            timestamp=stamp, frame_id=FIELD_FRAME, id="goal",
            cylinders=[CylinderPrimitive(pose=flat(m(poses.goal.x_mm), m(poses.goal.y_mm), 0.001),
                                         size=Vector3(x=d, y=d, z=0.002), bottom_scale=1.0, top_scale=1.0,
                                         color=Color(r=0.1, g=0.9, b=0.2, a=0.8))]))
    lines = []
    for obstacle in poses.obstacles:
        if len(obstacle.contour_mm) >= 3:
            lines.append(LinePrimitive(type=LinePrimitiveLineType.LineLoop, pose=flat(0.0, 0.0), thickness=0.01,
                                       points=[Point3(x=m(x), y=m(y), z=OBSTACLE_HEIGHT_M / 2)
                                               for x, y in obstacle.contour_mm],
                                       color=Color(r=1.0, g=0.3, b=0.1, a=1.0)))
    cylinders = [CylinderPrimitive(pose=flat(m(o.x_mm), m(o.y_mm), OBSTACLE_HEIGHT_M / 2),
                                   size=Vector3(x=2 * m(o.radius_mm), y=2 * m(o.radius_mm), z=OBSTACLE_HEIGHT_M),
                                   bottom_scale=1.0, top_scale=1.0, color=Color(r=1.0, g=0.3, b=0.1, a=0.3))
                 for o in poses.obstacles]
    # One entity for all obstacles, replaced every frame: vision does not track them by id.
    entities.append(SceneEntity(timestamp=stamp, frame_id=FIELD_FRAME, id="obstacles", lines=lines,
                                cylinders=cylinders))
    return _foxglove_view(topic, SceneUpdate(entities=entities))


def json_view(topic: str, message: msgspec.Struct) -> View:
    t = type(message)
    return View(topic, schema_name(t), "jsonschema", json_schema(t), "json", msgspec.json.encode(message))


def views_of(key: str, message: msgspec.Struct) -> list[View]:
    """Every Foxglove view of one message on ``key`` (a key under the namespace)."""
    topic = "/" + key
    if isinstance(message, CameraFrame):
        return [image_view(topic + "/image", message)]
    out = [json_view(topic, message)]
    if isinstance(message, FieldPoses):
        out.append(scene_view(topic + "/scene", message))
    return out
