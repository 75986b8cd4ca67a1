"""Record every teleimpedance stream into an MCAP file, as its own process (never inside a control loop).

What must hold:
- One MCAP channel per zenoh key, each with a schema: in ``wire`` encoding (default) the message bytes are the
  exact payloads, the schema encoding is ``teleimpedance-struct`` and the schema data is a JSON description of
  the layout (struct format, and name/offset/type/count/unit of every field: enough to decode without this
  package; see docs/protocol.md). In ``json`` encoding every message is decoded into JSON with a ``jsonschema``
  schema, which viewers such as Foxglove can plot directly.
- Payloads that do not decode are not written; they are counted per key (``invalid``), as are sequence gaps.
- Liveliness changes are written to ``teleimpedance/<rig>/presence`` (JSON).
- ``log_time`` is the recorder's wall clock (ns since the epoch) at receive; ``publish_time`` the same; the
  sender's monotonic send time stays inside the payload. The MCAP sequence field is the message's seq mod 2³².
- The file is finished (summary and index written) on every exit path: duration reached, Ctrl-C, SIGTERM.
- A kill loses at most the last :data:`CHUNK_S` (SIGKILL, an OOM kill, a power loss): the chunk in progress is
  written out, flushed and fsynced once its oldest message is that old (:meth:`McapSink.tick`, also while no
  message arrives), and the header is on disk at once. Such a file has no summary; :func:`recover_mcap`
  (``teleimpedance record --recover FILE``) rewrites it into a valid one holding every message of the chunks
  before the cut.
- :func:`run_recorder` is the recorder process (``teleimpedance record``, the demo's recorder child): its
  arguments are checked first (:func:`check_recorder_arguments`), a bad one is a ``UsageError`` (status 2).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from teleimpedance.runtime.apps.background import BACKGROUND_NICE, keep_off_loop_cpus, lower_priority
from teleimpedance.runtime.apps.usage import (
    UsageError,
    check_endpoints,
    check_input_file,
    check_output_file,
    check_seconds,
)
from teleimpedance.runtime.transport import keys, wire
from teleimpedance.runtime.transport.sequence import SequenceTracker

ENCODINGS = ("wire", "json")
#: The longest a received message stays in memory before it is on disk (the open chunk's age at its flush).
CHUNK_S = 1.0
WIRE_SCHEMA_ENCODING = "teleimpedance-struct"
WIRE_MESSAGE_ENCODING = "teleimpedance-wire"
_STRUCT_TYPES = {
    "B": "uint8",
    "H": "uint16",
    "I": "uint32",
    "Q": "uint64",
    "q": "int64",
    "f": "float32",
    "d": "float64",
    "2s": "bytes2",
    "3s": "bytes3",
}


def wire_schema(msg_type: int) -> bytes:
    """The ``teleimpedance-struct`` schema of one message type: its layout as JSON."""
    lay = wire.layout(msg_type)
    fields = []
    for f in wire.HEADER_FIELDS + lay.fields:
        fields.append(
            {
                "name": f.name,
                "offset": lay.offsets[f.name],
                "type": _STRUCT_TYPES[f.code],
                "count": f.count,
                "unit": f.unit,
                "doc": f.doc,
            }
        )
    doc = {
        "protocol": "teleimpedance",
        "version": wire.VERSION,
        "msg_type": int(msg_type),
        "name": lay.name,
        "byte_order": "little",
        "size": lay.size,
        "struct_format": lay.fmt,
        "fields": fields,
        "spec": "docs/protocol.md",
    }
    return json.dumps(doc, indent=1).encode()


def json_schema(msg_type: int) -> bytes:
    """A JSON Schema of the decoded message (what :func:`wire.message_dict` produces), from its declaration."""
    lay = wire.layout(msg_type)
    props: dict = {n: {"type": "integer"} for n in ("version", "msg_type", "source", "seq", "send_ns")}
    for f in lay.data_fields:
        number = "number" if f.is_float else "integer"
        value: dict = {"type": "boolean"} if f.boolean else {"type": [number, "null"] if f.is_float else number}
        if f.count > 1:
            value = {"type": "array", "items": value, "minItems": f.count, "maxItems": f.count}
            if f.valid:
                value["type"] = ["array", "null"]  # None: its valid bit is clear
        value["description"] = f"{f.doc} [{f.unit}]" if f.unit else f.doc
        props[f.name] = value
    return json.dumps(
        {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": lay.name,
            "type": "object",
            "properties": props,
            "required": list(props),
        }
    ).encode()


@dataclass
class ChannelStats:
    messages: int = 0
    invalid: int = 0
    seq: SequenceTracker = field(default_factory=SequenceTracker)


class McapSink:
    """Writes decoded-or-raw teleimpedance messages into one MCAP file; the open chunk goes to disk once its
    oldest message is ``chunk_s`` old on ``clock`` (checked on every write and :meth:`tick`), fsynced unless
    ``fsync`` is false."""

    def __init__(
        self,
        path: str | Path,
        encoding: str = "wire",
        *,
        chunk_s: float = CHUNK_S,
        clock: Callable[[], int] = time.monotonic_ns,
        fsync: bool = True,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        if encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {', '.join(ENCODINGS)}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.encoding = encoding
        self.chunk_ns = int(chunk_s * 1e9)
        self.fsync = fsync
        self.flushes = 0
        self._clock = clock
        self._pending_since: int | None = None  # clock time of the oldest message not yet on disk
        self._fh = open(self.path, "wb")
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="teleimpedance-recorder")
        self._sync()
        self._schemas: dict[int, int] = {}
        self._channels: dict[str, int] = {}
        self.stats: dict[str, ChannelStats] = {}
        self._presence_channel: dict[str, int] = {}
        self._decoders: dict[int, wire.Decoder] = {}
        self.closed = False

    def _decoder(self, msg_type: int) -> wire.Decoder:
        d = self._decoders.get(msg_type)
        if d is None:
            d = self._decoders[msg_type] = wire.Decoder(msg_type)
        return d

    def _schema_id(self, msg_type: int) -> int:
        sid = self._schemas.get(msg_type)
        if sid is None:
            name = f"teleimpedance.{wire.layout(msg_type).name}.v{wire.VERSION}"
            if self.encoding == "wire":
                sid = self._writer.register_schema(name, WIRE_SCHEMA_ENCODING, wire_schema(msg_type))
            else:
                sid = self._writer.register_schema(name, "jsonschema", json_schema(msg_type))
            self._schemas[msg_type] = sid
        return sid

    def _channel_id(self, key: str, msg_type: int) -> int:
        cid = self._channels.get(key)
        if cid is None:
            enc = WIRE_MESSAGE_ENCODING if self.encoding == "wire" else "json"
            cid = self._writer.register_channel(key, enc, self._schema_id(msg_type), {"msg_type": str(int(msg_type))})
            self._channels[key] = cid
        return cid

    def write_sample(self, key: str, payload: bytes, log_time_ns: int) -> bool:
        """Write one payload received on ``key``; ``False`` (and counted) if it is not a valid message."""
        stats = self.stats.setdefault(key, ChannelStats())
        parsed = keys.parse(key)
        spec = keys.STREAMS.get(parsed[2]) if parsed else None
        got = self._decoder(spec.msg_type).decode(payload) if spec is not None else None
        if got is None:
            stats.invalid += 1
            return False
        header, msg = got
        stats.messages += 1
        stats.seq.classify(header.source, header.seq)
        data = payload if self.encoding == "wire" else json.dumps(wire.message_dict(header, msg)).encode()
        self._writer.add_message(
            self._channel_id(key, spec.msg_type),
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns,
            sequence=header.seq & 0xFFFFFFFF,
        )
        self._written()
        return True

    def write_presence(self, rig: str, role: str, present: bool, log_time_ns: int) -> None:
        topic = f"{keys.PREFIX}/{rig}/presence"
        cid = self._presence_channel.get(topic)
        if cid is None:
            sid = self._writer.register_schema(
                "teleimpedance.presence",
                "jsonschema",
                json.dumps(
                    {
                        "type": "object",
                        "properties": {"role": {"type": "string"}, "present": {"type": "boolean"}},
                    }
                ).encode(),
            )
            cid = self._writer.register_channel(topic, "json", sid)
            self._presence_channel[topic] = cid
        self._writer.add_message(
            cid,
            log_time=log_time_ns,
            publish_time=log_time_ns,
            data=json.dumps({"role": role, "present": present}).encode(),
        )
        self._written()

    def _written(self) -> None:
        if self._pending_since is None:
            self._pending_since = self._clock()
        self.tick()

    def tick(self) -> bool:
        """Flush the open chunk if its oldest message is ``chunk_s`` old; whether it did."""
        since = self._pending_since
        if since is None or self._clock() - since < self.chunk_ns:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """The open chunk written out (a chunk of its own), the file flushed and fsynced: a kill now loses nothing
        written so far."""
        self._writer.flush()  # finishes the chunk in progress and flushes the stream (mcap >= 1.6)
        self._sync()
        self._pending_since = None
        self.flushes += 1

    def _sync(self) -> None:
        self._fh.flush()
        if self.fsync:
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._writer.finish()
        self._sync()
        self._fh.close()

    def summary(self) -> dict:
        return {
            k: {"messages": s.messages, "invalid": s.invalid, "gaps": s.seq.gaps, "sources": s.seq.sources}
            for k, s in sorted(self.stats.items())
        }


class Recorder:
    """Subscribes to every key of a rig on an open zenoh session and feeds a sink: an :class:`McapSink`, or
    anything with its ``write_sample(key, payload, log_time_ns)`` and ``write_presence(rig, role, present,
    log_time_ns)`` (the viewer's ``RigView``)."""

    def __init__(self, session, sink: McapSink, rig: str = "*", capacity: int = 65536) -> None:
        import zenoh

        self.sink = sink
        self.rig = rig
        self._sub = session.declare_subscriber(keys.rig_pattern(rig), zenoh.handlers.RingChannel(capacity))
        self._alive = session.liveliness().declare_subscriber(
            keys.alive_pattern(rig), zenoh.handlers.RingChannel(256), history=True
        )
        self.received = 0

    def drain(self, wall_clock: Callable[[], int] = time.time_ns) -> int:
        """Write everything waiting; returns how many samples were taken."""
        import zenoh

        n = 0
        while (sample := self._sub.try_recv()) is not None:
            self.sink.write_sample(str(sample.key_expr), sample.payload.to_bytes(), wall_clock())
            n += 1
        while (sample := self._alive.try_recv()) is not None:
            parsed = keys.parse(str(sample.key_expr))
            if parsed:
                self.sink.write_presence(parsed[0], parsed[1], sample.kind == zenoh.SampleKind.PUT, wall_clock())
        self.received += n
        return n

    def close(self) -> None:
        for s in (self._sub, self._alive):
            try:
                s.undeclare()
            except Exception:
                pass


# ------------------------------------------------------------------------------------------- recovery
@dataclass
class Recovery:
    """What :func:`recover_mcap` found: ``complete`` if the file had its footer (nothing was lost)."""

    messages: int = 0
    channels: int = 0
    complete: bool = False
    read_bytes: int = 0  # the readable prefix of the file
    size: int = 0
    stopped_by: str = ""  # why reading stopped before the footer (the cut)


MCAP_MAGIC = b"\x89MCAP0\r\n"


def recover_mcap(src: str | Path, dst: str | Path) -> Recovery:
    """Write into ``dst`` every schema, channel, message, metadata and attachment of ``src`` up to its first
    unreadable record (a file cut by a kill), as a valid, finished MCAP file; what was found.

    :class:`~teleimpedance.runtime.apps.usage.UsageError` if ``src`` cannot be read or is not an MCAP file.
    Messages keep their log and publish times and sequence numbers, in file order.
    """
    from mcap import records as r
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    src = Path(src)
    try:
        fh = open(src, "rb")
    except OSError as exc:
        raise UsageError(f"{src}: cannot be read: {exc.strerror or exc}") from None
    found = Recovery(size=src.stat().st_size)
    with fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise UsageError(f"{src}: not an MCAP file (it does not start with the MCAP magic)")
        fh.seek(0)
        with open(dst, "wb") as out:
            writer = Writer(out, compression=CompressionType.ZSTD)
            schemas: dict[int, int] = {}
            channels: dict[int, int] = {}
            started = False
            try:
                for record in StreamReader(fh, validate_crcs=True).records:
                    if isinstance(record, r.Header):
                        writer.start(profile=record.profile, library=record.library)
                        started = True
                    elif isinstance(record, r.Schema) and record.id not in schemas:
                        schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                    elif isinstance(record, r.Channel) and record.id not in channels:
                        channels[record.id] = writer.register_channel(
                            record.topic,
                            record.message_encoding,
                            schemas.get(record.schema_id, 0),
                            dict(record.metadata),
                        )
                    elif isinstance(record, r.Message) and record.channel_id in channels:
                        writer.add_message(
                            channels[record.channel_id],
                            log_time=record.log_time,
                            data=record.data,
                            publish_time=record.publish_time,
                            sequence=record.sequence,
                        )
                        found.messages += 1
                    elif isinstance(record, r.Metadata):
                        writer.add_metadata(record.name, dict(record.metadata))
                    elif isinstance(record, r.Attachment):
                        writer.add_attachment(
                            record.create_time, record.log_time, record.name, record.media_type, record.data
                        )
                    elif isinstance(record, r.Footer):
                        found.complete = True
                        break
                    if not isinstance(record, r.Chunk):
                        found.read_bytes = fh.tell()
            except Exception as exc:  # the cut: a truncated record, a chunk whose CRC or compression is broken
                found.stopped_by = f"{type(exc).__name__}: {exc}"[:200]
            if not started:
                writer.start(profile="", library="teleimpedance-recorder")
            writer.finish()
    found.channels = len(channels)
    return found


def recover_in_place(path: str | Path, out: str | Path | None = None) -> Recovery:
    """``teleimpedance record --recover``: a cut file rewritten into a valid one, in place (atomically, through
    a temporary file beside it) unless ``out`` names another file; a complete file is left as it is."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{path}: is a directory; give the .mcap file to recover")
    target = Path(out) if out is not None else path
    tmp = target.with_name(target.name + ".recovering")
    try:
        found = recover_mcap(path, tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if found.complete and out is None:
        tmp.unlink()
        return found
    os.replace(tmp, target)
    return found


# ------------------------------------------------------------------------------------------- the process
def linger(rec, transport, seconds: float, poll_s: float = 0.002) -> dict:
    """Keep draining until ``transport`` has no peer left (every daemon closed its link; zenoh hands a link's
    samples over before its close) or ``seconds`` have passed. Returns ``{"s": waited, "peers_left": n}``."""
    start = time.monotonic()
    end = start + max(0.0, seconds)
    peers = transport.peers()
    while peers and time.monotonic() < end:
        if rec.drain() == 0:
            time.sleep(poll_s)
        peers = transport.peers()
    rec.drain()
    return {"s": round(time.monotonic() - start, 3), "peers_left": len(peers)}


def check_recorder_arguments(
    connect: list[str],
    out: str,
    rig_name: str | None,
    duration_s: float | None,
    linger_s: float,
    encoding: str,
    zenoh_config: str | None = None,
) -> None:
    """:class:`~teleimpedance.runtime.apps.usage.UsageError` for a value :func:`run_recorder` cannot use."""
    check_endpoints("connect", connect)
    check_output_file("out", out)
    if zenoh_config:
        check_input_file("zenoh config file", zenoh_config)
    if rig_name is not None:
        try:
            keys.check_name("rig name", rig_name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    check_seconds("duration", duration_s, optional=True)
    check_seconds("linger", linger_s, zero=True)
    if encoding not in ENCODINGS:
        raise UsageError(f"encoding must be one of {', '.join(ENCODINGS)}, got {encoding!r}")


def run_recorder(
    connect: list[str],
    out: str,
    *,
    rig_name: str | None = None,
    duration_s: float | None = None,
    linger_s: float = 0.0,
    encoding: str = "wire",
    zenoh_config: str | None = None,
    json_summary: bool = False,
    nice: int = BACKGROUND_NICE,
) -> int:
    """Record every stream of ``rig_name`` (every rig if ``None``) reached through ``connect`` into ``out``
    until SIGINT, SIGTERM or ``duration_s``; then, with ``linger_s``, until the daemons' links have closed.
    The file is finished on every way out. With ``json_summary`` the summary is one JSON line on stdout. The
    process runs at nice ``nice`` (default 10: below the daemons, docs/viewer.md "Priority"), set before zenoh
    starts its threads.

    What ``teleimpedance record`` and the demo supervisor (through the child launcher) both call; returns the
    exit status (1 if the zenoh session does not open).
    """
    from teleimpedance.runtime.transport.config import TransportConfig, TransportConfigError
    from teleimpedance.runtime.transport.session import Transport, TransportError

    check_recorder_arguments(connect, out, rig_name, duration_s, linger_s, encoding, zenoh_config)
    priority = lower_priority(nice)  # before zenoh's threads start: they inherit it
    cpus = keep_off_loop_cpus()
    stop = {"why": ""}

    def _stop(signum, _frame):
        stop["why"] = signal.Signals(signum).name

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        t = Transport(
            TransportConfig(),
            rig_name or "any",
            "recorder",
            listen=[],
            connect=list(connect),
            zenoh_file=zenoh_config or "",
        ).open()
    except TransportConfigError as exc:  # the zenoh config file is not valid JSON5 / zenoh refuses a key in it
        raise UsageError(str(exc).replace("[recorder] zenoh_config", "the zenoh config file")) from None
    except TransportError as exc:
        print(f"teleimpedance record: {exc}", file=sys.stderr)
        return 1
    sink = McapSink(out, encoding)
    if rig_name:
        t.announce()  # daemons see a recorder of their rig
    rec = Recorder(t.session, sink, rig=rig_name or "*")
    start = time.monotonic()
    last_print = start
    live = sys.stderr.isatty() and not json_summary
    try:
        while not stop["why"]:
            if rec.drain() == 0:
                sink.tick()  # the chunk's age is checked on every write; while nothing arrives, here
                time.sleep(0.002)
            now = time.monotonic()
            if duration_s is not None and now - start >= duration_s:
                stop["why"] = "duration"
            if live and now - last_print >= 1.0:
                last_print = now
                print(
                    f"\rrecording {out}: {rec.received} samples, {now - start:.0f} s",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
        rec.drain()
        lingered = linger(rec, t, linger_s)
    finally:
        rec.close()
        sink.close()
        t.close()
    summary = {
        "out": str(out),
        "encoding": encoding,
        "samples": rec.received,
        "stopped_by": stop["why"],
        "lingered": lingered,
        "priority": priority,
        "cpus": cpus,
        "channels": sink.summary(),
    }
    if live:
        print(file=sys.stderr)
    if json_summary:
        print(json.dumps(summary), flush=True)  # one line: a JSON-lines reader (the child launcher) gets one event
    else:
        print(f"wrote {out}: {rec.received} samples on {len(summary['channels'])} keys ({stop['why']})")
        for key, s in summary["channels"].items():
            print(f"  {key}: {s['messages']} messages, {s['invalid']} invalid, {s['gaps']} gaps")
    return 0
