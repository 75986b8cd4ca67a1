"""Run the main job: follower, master and recorder as three processes on loopback, then the report.

Order: a check that the rig's listen ports are free (an error naming the key to change if not), the follower
(it listens on ``[follower] listen``), the recorder (it connects to both daemons' listen endpoints: zenoh peers
do not forward each other's samples), the master once the follower has started. Each is a child started by
:mod:`teleimpedance.runtime.apps.launch`, running the function its CLI command runs (``run_daemon``,
``run_recorder``; with ``view`` also the viewer, ``run_viewer``, after the recorder) with keyword arguments, in
its own session, so a terminal's Ctrl-C reaches only this
supervisor, which then stops them with SIGINT: the master first (it releases the glove), then the follower
(the hand goes to its safe state and publishes a last state, mode ``safe``, reason ``stopping``), both print
their summaries; then the recorder, which keeps recording until both daemons' links have closed (its
``linger_s``), so the shutdown is in the MCAP file. The report is written whatever way the run ended; a
second Ctrl-C during the shutdown is ignored. SIGTERM (``kill``) stops the demo as Ctrl-C does; if the
supervisor is killed outright (SIGKILL), each child gets SIGINT from the kernel (launch.py) and stops itself.

What must hold: :func:`run_demo` always returns a summary dict (``ok`` false with ``error`` when something did
not start; a child that exited says so, with its status and its last stderr lines) and writes
``summary.json``, the MCAP recording and the plots into the run folder; no child outlives it.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import ParamSpec, TypeVar

from rich.console import Console
from rich.live import Live

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.apps.demo.live import LiveView
from teleimpedance.runtime.apps.demo.ports import check_listen_ports, reachable
from teleimpedance.runtime.apps.demo.report import build_summary, print_report, write_plots
from teleimpedance.runtime.apps.launch import ChildProcess
from teleimpedance.runtime.apps.recorder import run_recorder

VIEWER_ENTRY = "teleimpedance.runtime.apps.viewer.live:run_viewer"  # by name: Rerun loads in the child only
VIEWER_STOP_S = 30.0  # its shutdown flushes to Rerun and stops the web server, at nice 10 on a busy machine
RECORDER_LINGER_S = 10.0  # upper bound: the recorder stops as soon as both daemons' links have closed
START_TIMEOUT_S = 60.0


def _start_recorder(out: Path, rig) -> ChildProcess:
    """:func:`~teleimpedance.runtime.apps.recorder.run_recorder` (``teleimpedance record``) as a child."""
    kwargs = {
        "connect": [reachable(e) for e in [*rig.follower.listen, *rig.master.listen]],
        "out": out,
        "rig_name": rig.rig.name,
        "linger_s": RECORDER_LINGER_S,
        "json_summary": True,
    }
    return ChildProcess(run_recorder, kwargs, name="recorder", own_session=True).start()


def _stop_recorder(recorder: ChildProcess) -> dict:
    """Its summary (one JSON line), or ``{"error": [its last stderr lines]}``."""
    recorder.stop(timeout=RECORDER_LINGER_S + 15)
    return recorder.last_event() or {"error": list(recorder.stderr_tail)[-3:] or list(recorder.other_lines)[-3:]}


def _start_viewer(rig, web_port: int, grpc_port: int, open_browser: bool) -> ChildProcess:
    """:func:`~teleimpedance.runtime.apps.viewer.live.run_viewer` (``teleimpedance view``) as a child; it opens
    the default browser on the page when ``open_browser`` (a person at a terminal with a display)."""
    kwargs = {
        "connect": [reachable(e) for e in [*rig.follower.listen, *rig.master.listen]],
        "rig_name": rig.rig.name,
        "web_port": web_port,
        "grpc_port": grpc_port,
        "open_browser": open_browser,
        "json_events": True,
    }
    return ChildProcess(VIEWER_ENTRY, kwargs, name="viewer", own_session=True).start()


def _viewer_serving(viewer: ChildProcess) -> str:
    """The page address the viewer serves, once it does; ``RuntimeError`` with its reason if it does not."""
    try:
        return viewer.wait_for(lambda e: e.get("event") == "serving", timeout=START_TIMEOUT_S)["url"]
    except TimeoutError:
        tail = " ".join(list(viewer.stderr_tail)[-3:]) or "(no stderr)"
        raise RuntimeError(f"the viewer did not start: {tail}") from None


def _stop_viewer(viewer: ChildProcess) -> dict:
    """Its summary, or ``{"error": ...}`` with its exit status and last stderr lines."""
    rc = viewer.stop(timeout=VIEWER_STOP_S)
    summary = viewer.last_event(lambda e: e.get("event") == "summary")
    if summary is not None:
        return summary
    tail = " | ".join(list(viewer.stderr_tail)[-5:]) or "(no stderr)"
    return {"error": f"the viewer exited with status {rc} without its summary: {tail}"}


P = ParamSpec("P")
R = TypeVar("R")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _sigterm_interrupting(fn: Callable[P, R]) -> Callable[P, R]:
    """While ``fn`` runs (in the main thread), SIGTERM (``kill``, a service manager's stop) stops the demo as
    Ctrl-C does: the daemons stopped in order, then the report."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        if threading.current_thread() is not threading.main_thread():
            return fn(*args, **kwargs)
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            return fn(*args, **kwargs)
        finally:
            signal.signal(signal.SIGTERM, previous)

    return wrapper


@_sigterm_interrupting
def run_demo(
    rig_path: str,
    run_dir: Path,
    duration_s: float,
    *,
    headless: bool = False,
    console: Console | None = None,
    view: bool = False,
    view_ports: tuple[int, int] = (9090, 9876),
    mode: str | None = None,
    no_rt: bool = False,
) -> dict:
    """``mode``: ``"hand"`` (the grasp demo's view and report) or ``"skeleton"`` (teleoperation by posture:
    :mod:`.posture`); ``None``: the rig's ``[master] device`` decides. The processes are the same. ``no_rt``:
    the daemons skip the rig's ``[rt]`` setup (``--no-rt``; their reports say so)."""
    from teleimpedance.runtime.apps.demo import posture

    console = console or Console()
    if not console.is_terminal:
        console = Console(width=170)  # logs: keep a status line on one line
    run_dir.mkdir(parents=True, exist_ok=True)
    mcap_path = run_dir / "demo.mcap"
    from teleimpedance.runtime.apps.config import load_rig

    rig = load_rig(rig_path)
    if mode is None:
        mode = "skeleton" if rig.master.device == "skeleton" else "hand"
    follower = DaemonProcess("follower", rig_path, own_session=True, no_rt=no_rt)
    master = DaemonProcess("master", rig_path, own_session=True, no_rt=no_rt)
    recorder = viewer = None
    viewing: dict | None = None
    live_view = posture.PostureView() if mode == "skeleton" else LiveView()
    error = None
    started = time.monotonic()
    interrupted = False
    recording = rc_master = rc_follower = None
    try:
        check_listen_ports(rig, rig_path)
        follower.start()
        wait_started(follower)
        recorder = _start_recorder(mcap_path, rig)
        if view:
            person = console.is_terminal and bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
            viewer = _start_viewer(rig, *view_ports, open_browser=person)
            try:
                url = _viewer_serving(viewer)
                console.print(f"viewer: open {url} in a browser", highlight=False, soft_wrap=True)
            except RuntimeError as exc:  # the demo goes on without it
                viewing = {"error": str(exc)}
                viewer.stop(timeout=5)
                viewer = None
                console.print(f"viewer: {exc}; the demo goes on without it", highlight=False, soft_wrap=True)
        master.start()
        wait_started(master)
        live_view.note(
            "follower and master started; the operator switches control on with the left hand and pushes down"
            if mode == "skeleton"
            else "follower and master started; the scripted operator grasps each object in turn"
        )
        started = time.monotonic()
        live_ok = console.is_terminal and not headless
        end = started + duration_s
        if live_ok:
            with Live(live_view.table(None, None, 0.0), console=console, refresh_per_second=4, transient=False) as live:
                while time.monotonic() < end:
                    time.sleep(0.25)
                    f, m = follower.latest_status(), master.latest_status()
                    live_view.observe(f, m, time.monotonic() - started)
                    live.update(live_view.table(f, m, time.monotonic() - started))
                    _check_alive(follower, master)
        else:
            next_line = started + 1.0
            while time.monotonic() < end:
                time.sleep(0.1)
                _check_alive(follower, master)
                if time.monotonic() >= next_line:
                    next_line += 1.0
                    f, m = follower.latest_status(), master.latest_status()
                    elapsed = time.monotonic() - started
                    for event in live_view.observe(f, m, elapsed):  # contact and vibration events, one line each
                        console.print(
                            f"[{elapsed:5.1f} s] event: {event}", highlight=False, markup=False, soft_wrap=True
                        )
                    console.print(live_view.line(f, m, elapsed), highlight=False, markup=False, soft_wrap=True)
    except KeyboardInterrupt:
        interrupted = True
        console.print("interrupted: stopping the daemons and writing the report", highlight=False)
    except (TimeoutError, RuntimeError) as exc:  # PortInUse is a RuntimeError
        error = str(exc)
    finally:
        elapsed = time.monotonic() - started
        with _stop_signals_ignored():  # a second Ctrl-C or kill must not cut the shutdown short
            # daemons first, so their shutdown (the follower's last ``safe``/``stopping`` state) is recorded
            rc_master = master.stop() if master.proc is not None else None
            rc_follower = follower.stop() if follower.proc is not None else None
            recording = _stop_recorder(recorder) if recorder is not None else None
            if viewer is not None:
                viewing = _stop_viewer(viewer)
    build = posture.build_posture_summary if mode == "skeleton" else build_summary
    summary = build(
        rig_path=rig_path,
        run_dir=run_dir,
        duration_s=elapsed,
        follower=follower.summary,
        master=master.summary,
        recording=recording,
        mcap_path=mcap_path,
        exit_codes={"follower": rc_follower, "master": rc_master},
        interrupted=interrupted,
        error=error,
        pids={
            name: p.pid
            for name, p in (("follower", follower), ("master", master), ("recorder", recorder), ("viewer", viewer))
            if p is not None and p.pid is not None
        },
        stderr={"follower": list(follower.stderr_tail)[-5:], "master": list(master.stderr_tail)[-5:]},
    )
    if viewing is not None:
        summary["viewer"] = {k: v for k, v in viewing.items() if k != "event"}
    if mode == "skeleton":
        summary["plots"] = posture.write_posture_plots(summary, mcap_path, run_dir)
    else:
        summary["plots"] = write_plots(summary, follower.summary, master.summary, mcap_path, run_dir)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    (posture.print_posture_report if mode == "skeleton" else print_report)(summary, console)
    return summary


@contextlib.contextmanager
def _stop_signals_ignored():
    """SIGINT and SIGTERM ignored: a second Ctrl-C or ``kill`` must not cut the shutdown short."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers belong to the main thread
        return
    previous = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def wait_started(p: DaemonProcess, timeout: float = START_TIMEOUT_S) -> dict:
    """The daemon's ``started`` event; a ``RuntimeError`` saying so if it exited first (its status and last
    stderr lines: e.g. a port taken since the check), ``TimeoutError`` if it is still starting after ``timeout``."""
    try:
        return p.wait_for(lambda e: e.get("event") == "started", timeout=timeout)
    except TimeoutError:
        rc = p.proc.poll() if p.proc is not None else None
        tail = "\n".join(list(p.stderr_tail)[-8:]) or "(no stderr)"
        if rc is not None:
            raise RuntimeError(f"the {p.role} exited with status {rc} before it started:\n{tail}") from None
        raise TimeoutError(
            f"the {p.role} did not report started within {timeout:g} s (still running); stderr so far:\n{tail}"
        ) from None


def _check_alive(*procs: DaemonProcess) -> None:
    for p in procs:
        if p.proc is not None and p.proc.poll() is not None:
            tail = "\n".join(list(p.stderr_tail)[-8:])
            raise RuntimeError(f"the {p.role} exited early with status {p.proc.returncode}:\n{tail}")
