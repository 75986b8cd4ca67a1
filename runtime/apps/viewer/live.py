"""``teleimpedance view`` on a running rig: subscribe like the recorder, show in Rerun's web viewer.

The process (never a control loop's): first its nice value goes up (:mod:`~teleimpedance.runtime.apps.background`),
then ``rerun --serve-web`` starts on loopback (:mod:`.server`), the zenoh session opens (a ``probe`` that
announces nothing: the daemons do not see it); every 25 ms the subscription is drained into a
:class:`~.rig_view.RigView` (the 3D pose goes to Rerun then), every 50 ms the plots' batch.

Output (stdout): with ``json_events`` one JSON object per line: ``{"event": "serving", "url": PAGE, "grpc":
URL}`` once the web viewer is up, and ``{"event": "summary", ...}`` last (messages per key, the state → viewer
lag, why it stopped). Without it, the page to open and a summary line. Exit status 0 after a clean stop
(SIGINT, SIGTERM, ``duration_s``), 1 if the server or the zenoh session does not start; bad arguments are a
:class:`~teleimpedance.runtime.apps.usage.UsageError` (status 2).
"""

from __future__ import annotations

import json
import signal
import sys
import time
import webbrowser

from teleimpedance.runtime.apps.background import BACKGROUND_NICE, keep_off_loop_cpus, lower_priority
from teleimpedance.runtime.apps.usage import (
    UsageError,
    check_bind_address,
    check_endpoints,
    check_input_file,
    check_output_file,
    check_seconds,
)
from teleimpedance.runtime.apps.viewer.server import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT
from teleimpedance.runtime.transport import keys

TICK_S = 0.025  # drain the subscription (the 3D pose goes out at once)
FLUSH_EVERY_TICKS = 2  # plots every 50 ms: each series is one send_columns call (~0.25 ms, whatever its length)
FLUSH_TIMEOUT_S = 3.0
SERIES_HZ = 50.0  # live plots of the 200 Hz streams: what a browser ingests and draws in time (a recording: all)


def check_port(name: str, port: int) -> None:
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
        raise UsageError(f"{name} must be a TCP port 1..65535, got {port!r}")


def check_server_arguments(bind: str, web_port: int, grpc_port: int) -> None:
    """The web viewer's address and ports (the live viewer's and a recording's)."""
    check_bind_address("bind", bind)
    check_port("web_port", web_port)
    check_port("grpc_port", grpc_port)
    if web_port == grpc_port:
        raise UsageError(f"web_port and grpc_port must differ, both are {web_port}")


def check_viewer_arguments(
    connect: list[str], rig_name: str | None, web_port: int, grpc_port: int, bind: str = "127.0.0.1"
) -> None:
    check_endpoints("connect", connect)
    if rig_name is not None:
        try:
            keys.check_name("rig name", rig_name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    check_server_arguments(bind, web_port, grpc_port)


def run_viewer(
    connect: list[str],
    *,
    rig_name: str | None = None,
    web_port: int = DEFAULT_WEB_PORT,
    grpc_port: int = DEFAULT_GRPC_PORT,
    bind: str = "127.0.0.1",
    duration_s: float | None = None,
    window_s: float = 10.0,
    nice: int = BACKGROUND_NICE,
    save: str | None = None,
    open_browser: bool = False,
    memory_limit: str = "512MiB",
    zenoh_config: str | None = None,
    json_events: bool = False,
) -> int:
    """Show the rig reached through ``connect`` live until SIGINT, SIGTERM or ``duration_s``; the exit status.

    What ``teleimpedance view`` and ``teleimpedance demo --view`` (through the child launcher) both call."""
    check_viewer_arguments(connect, rig_name, web_port, grpc_port, bind)
    if save is not None:
        check_output_file("--save", save)
    if zenoh_config:
        check_input_file("--zenoh-config", zenoh_config)
    check_seconds("duration", duration_s, optional=True)
    check_seconds("window", window_s)
    from teleimpedance.runtime.apps.viewer.server import WebViewerServer, rerun_binary

    server = WebViewerServer(bind=bind, web_port=web_port, grpc_port=grpc_port, memory_limit=memory_limit)
    server.check_ports()
    rerun_binary()  # the viewer extra is installed
    priority = lower_priority(nice)  # before any thread starts: threads inherit it
    cpus = keep_off_loop_cpus()

    import rerun as rr

    from teleimpedance.runtime.apps.recorder import Recorder
    from teleimpedance.runtime.apps.viewer.rig_view import RigView
    from teleimpedance.runtime.transport.config import TransportConfig
    from teleimpedance.runtime.transport.session import Transport, TransportError

    stop = {"why": ""}

    def _stop(signum, _frame):
        stop["why"] = signal.Signals(signum).name

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        server.start()
    except RuntimeError as exc:
        print(f"teleimpedance view: {exc}", file=sys.stderr)
        return 1
    try:
        t = Transport(
            TransportConfig(),
            rig_name or "any",
            "probe",
            listen=[],
            connect=list(connect),
            zenoh_file=zenoh_config or "",
        ).open()
    except TransportError as exc:
        server.stop()
        print(f"teleimpedance view: {exc}", file=sys.stderr)
        return 1
    rec = rr.RecordingStream("teleimpedance", batcher_config=rr.ChunkBatcherConfig(flush_tick=TICK_S))
    sinks = [rr.GrpcSink(server.grpc_url)] + ([rr.FileSink(save)] if save else [])
    rec.set_sinks(*sinks)
    view = RigView(rec, live=True, window_s=window_s, series_hz=SERIES_HZ, lag_clock=time.monotonic_ns)
    sub = Recorder(t.session, view, rig=rig_name or "*")
    _say(json_events, "serving", url=server.page_url, grpc=server.grpc_url, priority=priority)
    if open_browser:
        webbrowser.open(server.page_url)
    start = time.monotonic()
    ticks = 0
    try:
        while not stop["why"]:
            time.sleep(TICK_S)
            sub.drain()  # 3D poses go out here, as their states arrive
            ticks += 1
            if ticks % FLUSH_EVERY_TICKS == 0:
                view.flush()
            if duration_s is not None and time.monotonic() - start >= duration_s:
                stop["why"] = "duration"
            if not server.running():
                stop["why"] = f"the rerun server exited: {server.tail()}"
        sub.drain()
        view.flush()
    finally:
        sub.close()
        t.close()
        try:
            rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        except Exception as exc:  # a browser that does not keep up must not keep the viewer from stopping
            print(f"teleimpedance view: the last data did not reach the server: {exc}", file=sys.stderr)
        rec.disconnect()
        server.stop()
    summary = {
        "stopped_by": stop["why"],
        "url": server.page_url,
        "saved": save,
        "priority": priority,
        "cpus": cpus,
        **view.summary(),
    }
    if json_events:
        print(json.dumps({"event": "summary", **summary}), flush=True)
    else:
        lag = summary["lag_ms"]
        p99 = "-" if lag["p99"] is None else f"{lag['p99']:.1f}"
        print(
            f"viewer stopped ({stop['why']}): {summary['messages']} messages, {summary['invalid']} invalid, "
            f"{summary['poses']} poses; state → viewer lag p99 {p99} ms"
        )
    return 0


def _say(json_events: bool, event: str, **fields) -> None:
    if json_events:
        print(json.dumps({"event": event, **fields}), flush=True)
    elif event == "serving":
        print(f"teleimpedance view: open {fields['url']} in a browser (Ctrl-C stops; {fields['priority']})", flush=True)
