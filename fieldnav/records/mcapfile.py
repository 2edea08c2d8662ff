"""MCAP files of bus traffic: the exact msgpack bytes, plus the views Foxglove reads.

Each key of the topic table that was heard gets a channel named by the key (under the
namespace, which the file's ``fieldnav`` metadata records) with message encoding
``msgpack``: the bytes as they were on the bus, so replay is exact. Beside it are the
Foxglove views of ``views.py`` (channels whose topic starts with ``/``).

Times: ``publish_time`` is the message's ``stamp_ns`` (its camera frame's capture time,
DESIGN.md §2); ``log_time`` is when the recorder heard it. Log time, not the stamp,
orders the file because a stamp is inherited downstream: a command carries the stamp of
the poses it answers, so ordering by stamp would put effects beside their causes.

Writing is chunked (``CHUNK_BYTES``) to an unbuffered file, so a recorder killed with
SIGKILL leaves a file readable up to its last complete chunk (``read`` copes with the
missing summary and the torn tail); a recorder stopped normally leaves it indexed.
"""
from __future__ import annotations

import fnmatch
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import msgspec
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from fieldnav.core.messages import CameraFrame, decoder
from fieldnav.core.topics import TOPICS, BY_NAME, UnknownTopic, topic_of
from fieldnav.records import views

CHUNK_BYTES = 256 * 1024      # a SIGKILL loses at most this much (about 1 s of a demo with JPEG frames)
RAW_ENCODING = "msgpack"
METADATA_NAME = "fieldnav"
PROFILE = ""                   # no ROS profile: JSON, protobuf and msgpack channels


class RecordingError(Exception):
    """A recording that cannot be read, named with its path and the reason."""


def stream_topics():
    """The rows of the topic table that are streams (queries are answered, not published)."""
    return [t for t in TOPICS if t.reply is None]


def resolve_keys(patterns: Iterable[str] | None, namespace: str = "") -> list[str]:
    """Key expressions to subscribe to: topic names ("poses") or keys ("robot/1/cmd", "robot/*/cmd")."""
    prefix = f"{namespace}/" if namespace else ""
    if not patterns:
        return [t.key(namespace) for t in stream_topics()]
    out = []
    for pattern in patterns:
        if pattern in BY_NAME:
            topic = BY_NAME[pattern]
            if topic.reply is not None:
                raise UnknownTopic(f"--keys {pattern}: {topic.pattern} is a query, not a stream to record")
            out.append(topic.key(namespace))
        else:
            topic_of(prefix + pattern.strip("/"), namespace)   # raises naming the key when no row has it
            out.append(prefix + pattern.strip("/"))
    return out


def key_filter(patterns: Iterable[str] | None):
    """A predicate on keys (relative to the namespace): topic names, keys or shell globs."""
    if not patterns:
        return lambda key: True
    globs = [BY_NAME[p].key() if p in BY_NAME else p.strip("/") for p in patterns]
    return lambda key: any(fnmatch.fnmatchcase(key, g) for g in globs)


@dataclass(frozen=True)
class Recorded:
    """One message of a recording, as it was on the bus."""

    key: str              # relative to the recorded namespace
    log_time_ns: int      # when the recorder heard it
    stamp_ns: int         # the message's stamp (publish_time)
    data: bytes           # the msgpack bytes

    def decode(self) -> msgspec.Struct:
        return _decoder_for(self.key).decode(self.data)


_DECODERS: dict[str, msgspec.msgpack.Decoder] = {}


def _decoder_for(key: str) -> msgspec.msgpack.Decoder:
    topic = topic_of(key)
    if topic.name not in _DECODERS:
        _DECODERS[topic.name] = decoder(topic.message)
    return _DECODERS[topic.name]


class _WriteThrough:
    """A raw file the mcap Writer does not wrap in a BufferedWriter (it does so for RawIOBase)."""

    def __init__(self, raw) -> None:
        self._raw = raw

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            view = view[self._raw.write(view):]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._raw.close()


class RecordingWriter:
    """Writes bus messages to one MCAP file; not thread-safe (one writer thread)."""

    def __init__(self, path: Path, namespace: str = "", *, foxglove_views: bool = True,
                 exact_frames: bool = False, chunk_bytes: int = CHUNK_BYTES,
                 metadata: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.namespace = namespace
        self.foxglove_views = foxglove_views
        self.exact_frames = exact_frames
        # Unbuffered: each chunk reaches the file when it is complete, not when Python's buffer fills.
        self._file = _WriteThrough(open(self.path, "wb", buffering=0))
        self._writer = Writer(self._file, chunk_size=chunk_bytes, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="fieldnav")
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self.counts: dict[str, int] = {}
        self.bytes_in = 0
        self._writer.add_metadata(METADATA_NAME, {"namespace": namespace, "exact_frames": str(exact_frames).lower(),
                                                  "started_ns": str(time.time_ns()), **(metadata or {})})
        self._closed = False

    def _channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
                 message_encoding: str, metadata: dict[str, str] | None = None) -> int:
        channel = self._channels.get((topic, message_encoding))
        if channel is None:
            schema = self._schemas.get((schema_name, schema_encoding))
            if schema is None:
                schema = self._writer.register_schema(schema_name, schema_encoding, schema_data)
                self._schemas[(schema_name, schema_encoding)] = schema
            channel = self._writer.register_channel(topic, message_encoding, schema, metadata or {})
            self._channels[(topic, message_encoding)] = channel
        return channel

    def write(self, key: str, data: bytes, log_time_ns: int) -> None:
        """One sample as heard on ``key`` (the full key, with the namespace)."""
        prefix = f"{self.namespace}/" if self.namespace else ""
        relative = key[len(prefix):] if prefix and key.startswith(prefix) else key
        topic = topic_of(relative)
        message = _decoder_for(relative).decode(data)
        if isinstance(message, CameraFrame) and not self.exact_frames and message.encoding != "jpeg":
            message = views.as_jpeg_frame(message)
            data = msgspec.msgpack.encode(message)
        stamp = message.stamp_ns
        channel = self._channel(relative, views.schema_name(topic.message), "jsonschema",
                                views.json_schema(topic.message), RAW_ENCODING, {"topic": topic.name})
        self._writer.add_message(channel, log_time=log_time_ns, data=data, publish_time=stamp,
                                 sequence=getattr(message, "seq", 0) & 0xFFFFFFFF)
        self.counts[relative] = self.counts.get(relative, 0) + 1
        self.bytes_in += len(data)
        if self.foxglove_views:
            for view in views.views_of(relative, message):
                channel = self._channel(view.topic, view.schema_name, view.schema_encoding, view.schema_data,
                                        view.message_encoding)
                self._writer.add_message(channel, log_time=log_time_ns, data=view.data, publish_time=stamp)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class Recording:
    path: Path
    namespace: str
    metadata: dict[str, str]
    messages: list[Recorded]       # raw channels only, in log-time order
    complete: bool                 # False: no summary (the recorder was killed); read up to the torn tail

    def keys(self) -> list[str]:
        return sorted({m.key for m in self.messages})


def _tolerant_records(path: Path) -> Iterator:
    """Records of a file without a summary, up to the first torn or missing one."""
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                yield record
        except Exception:   # a torn tail (any decoding error of the last record) ends the readable part
            return


def read(path: str | Path, keys: Iterable[str] | None = None) -> Recording:
    """The raw (msgpack) messages of a recording, optionally only the keys matching ``keys``."""
    path = Path(path)
    wanted = key_filter(keys)
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    if not _has_magic(path):
        raise RecordingError(f"{path}: not an MCAP file (no MCAP magic at its start)")
    metadata: dict[str, str] = {}
    out: list[Recorded] = []
    complete = True
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                raise McapError("no summary")
            for entry in reader.iter_metadata():
                if entry.name == METADATA_NAME:
                    metadata = dict(entry.metadata)
            for _schema, channel, message in reader.iter_messages(log_time_order=True):
                if channel.message_encoding == RAW_ENCODING and wanted(channel.topic):
                    out.append(Recorded(channel.topic, message.log_time, message.publish_time, message.data))
    except (McapError, EOFError, ValueError, struct.error):   # no summary: the recorder was killed
        complete, out, channels = False, [], {}
        for record in _tolerant_records(path):
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                metadata = dict(record.metadata)
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None and channel.message_encoding == RAW_ENCODING and wanted(channel.topic):
                    out.append(Recorded(channel.topic, record.log_time, record.publish_time, record.data))
        out.sort(key=lambda m: m.log_time_ns)
    return Recording(path, metadata.get("namespace", ""), metadata, out, complete)


def _has_magic(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == b"\x89MCAP0\r\n"


def copy(source: str | Path, destination: str | Path, keys: Iterable[str] | None = None,
         foxglove_views: bool = False) -> int:
    """A smaller recording with only some keys (the replay tests' files); returns messages copied."""
    recording = read(source, keys)
    with RecordingWriter(Path(destination), "", foxglove_views=foxglove_views,
                         metadata={k: v for k, v in recording.metadata.items() if k != "namespace"}) as writer:
        for m in recording.messages:
            writer.write(m.key, m.data, m.log_time_ns)
    return len(recording.messages)

