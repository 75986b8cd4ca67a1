"""``teleimpedance view FILE.mcap``: a recording shown the way the live viewer shows the rig.

Every message of the file goes through the same :class:`~.rig_view.RigView` as a live sample, at its MCAP
``log_time`` (the recorder's wall clock at receive), in log-time order; the layout shows the whole recording
(no sliding window) with the time panel open to scrub it. ``--save FILE.rrd`` writes Rerun's own file instead
of (or besides) serving it.

What must hold: both recorder encodings are read: ``teleimpedance-wire`` messages are the wire payloads, and
``json`` ones (``record --encoding json``) are turned back into the same messages (:func:`payload_from_json`);
the ``presence`` channel becomes presence events. A message that does not decode is counted, not raised; a
file that is not MCAP, or ends early (a recorder that was killed), is read as far as it goes and says so in
the summary (``problem``). A path that does not exist is a
:class:`~teleimpedance.runtime.apps.usage.UsageError`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from teleimpedance.runtime.apps.usage import UsageError
from teleimpedance.runtime.transport import wire

MCAP_MAGIC = b"\x89MCAP0\r\n"  # the first 8 bytes of every MCAP file (a recording cut short keeps them)

FLUSH_EVERY = 2000  # messages between two batches sent to Rerun
WIRE_ENCODING = "teleimpedance-wire"  # recorder.WIRE_MESSAGE_ENCODING


def payload_from_json(d: dict) -> bytes:
    """The wire payload of a message the recorder wrote as JSON (``wire.message_dict``): vectors from lists,
    ``None`` back to NaN where the field sends NaN for "no value"; ``ValueError``/``KeyError``/``TypeError`` if
    it is not such a message."""
    cls = wire.MESSAGE_CLASSES[int(d["msg_type"])]
    fields = {}
    for f in cls.layout.data_fields:
        value = d[f.name]
        if f.count > 1 and value is not None:
            value = tuple(math.nan if v is None else v for v in value)
            if f.shape is not None:
                rows, cols = f.shape
                value = tuple(value[r * cols : (r + 1) * cols] for r in range(rows))
        elif value is None and f.is_float and not f.optional:
            value = math.nan
        fields[f.name] = value
    return wire.encode(cls(**fields), source=int(d["source"]), seq=int(d["seq"]), send_ns=int(d["send_ns"]))


def feed_recording(path: str | Path, view) -> dict:
    """Every message of the MCAP file at ``path`` into ``view`` (a :class:`~.rig_view.RigView`); a summary."""
    from mcap.reader import make_reader

    path = Path(path)
    if not path.is_file():
        raise UsageError(f"no recording at {path}: pass an MCAP file written by `teleimpedance record` or the demo")
    read = bad_json = 0
    problem = None
    with open(path, "rb") as fh:
        try:
            for _schema, channel, message in make_reader(fh).iter_messages(log_time_order=True):
                read += 1
                t = int(message.log_time)
                if channel.topic.endswith("/presence"):
                    p = json.loads(message.data)
                    view.write_presence(channel.topic.split("/")[1], p["role"], bool(p["present"]), t)
                elif channel.message_encoding == WIRE_ENCODING:
                    view.write_sample(channel.topic, message.data, t)
                else:
                    try:
                        payload = payload_from_json(json.loads(message.data))
                    except (ValueError, KeyError, TypeError):
                        bad_json += 1
                        continue
                    view.write_sample(channel.topic, payload, t)
                if read % FLUSH_EVERY == 0:
                    view.flush()
        except Exception as exc:  # not MCAP, or cut short: show what could be read
            problem = f"read {read} messages, then {type(exc).__name__}: {exc}"
    view.flush()
    return {"file": str(path), "read": read, "bad_json": bad_json, "problem": problem}


def view_recording(
    path: str,
    *,
    web_port: int,
    grpc_port: int,
    bind: str = "127.0.0.1",
    save: str | None = None,
    serve: bool = True,
    duration_s: float | None = None,
    open_browser: bool = False,
) -> int:
    """Show the recording at ``path`` in the web viewer until Ctrl-C or ``duration_s`` (``serve``), and/or write
    it to ``save`` (an .rrd file). What ``teleimpedance view FILE.mcap`` runs; the exit status."""
    import signal
    import sys
    import time
    import webbrowser

    from teleimpedance.runtime.apps.usage import check_output_file, check_seconds
    from teleimpedance.runtime.apps.viewer.live import check_server_arguments

    check_server_arguments(bind, web_port, grpc_port)
    check_seconds("duration", duration_s, optional=True)
    if save is not None:
        check_output_file("--save", save)
    if not Path(path).is_file():
        raise UsageError(f"no recording at {path}: pass an MCAP file written by `teleimpedance record` or the demo")
    with open(path, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise UsageError(f"{path} is not an MCAP file: pass a recording of `teleimpedance record` or the demo")
    if not serve and not save:
        raise UsageError("nothing to do: serve the recording (the default) or --save it to an .rrd file")
    from teleimpedance.runtime.apps.viewer.server import rerun_binary

    rerun_binary()  # the viewer extra is installed (else: a UsageError saying how to install it)
    import rerun as rr

    from teleimpedance.runtime.apps.viewer.rig_view import RigView
    from teleimpedance.runtime.apps.viewer.server import WebViewerServer

    server = None
    if serve:
        server = WebViewerServer(bind=bind, web_port=web_port, grpc_port=grpc_port)
        try:
            server.start()
        except RuntimeError as exc:
            print(f"teleimpedance view: {exc}", file=sys.stderr)
            return 1
    rec = rr.RecordingStream("teleimpedance", recording_id=Path(path).stem)
    sinks = ([rr.GrpcSink(server.grpc_url)] if server else []) + ([rr.FileSink(save)] if save else [])
    rec.set_sinks(*sinks)
    view = RigView(rec, live=False)
    summary = feed_recording(path, view)
    rec.flush(timeout_sec=30.0)
    s = view.summary()
    print(
        f"{path}: {s['messages']} messages ({s['invalid']} invalid), follower {s['device'] or 'not seen'}, "
        f"{s['poses']} poses" + (f"; {summary['problem']}" if summary["problem"] else "")
    )
    if save:
        print(f"wrote {save} (open it with `rerun {save}`)")
    if server is None:
        rec.disconnect()
        return 0
    stop = {"why": ""}

    def _stop(signum, _frame):
        stop["why"] = signal.Signals(signum).name

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"open {server.page_url} in a browser (Ctrl-C stops)", flush=True)
    if open_browser:
        webbrowser.open(server.page_url)
    start = time.monotonic()
    try:
        while not stop["why"] and server.running():
            time.sleep(0.1)
            if duration_s is not None and time.monotonic() - start >= duration_s:
                break
    finally:
        rec.disconnect()
        server.stop()
    return 0
