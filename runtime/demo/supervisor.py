"""Run the main job: follower, master and recorder as three processes on loopback, then the report.

Order: the follower first (it listens on ``tcp/127.0.0.1:7447``), the master once the follower has started,
the recorder (it connects to both: zenoh peers do not forward each other's samples). Each runs in its own
session, so a terminal's Ctrl-C reaches only this supervisor, which then stops them in reverse order with
SIGINT: the recorder finishes its MCAP file, the master releases the glove, the follower puts the hand in its
safe state, and both print their summaries. The report is written whatever way the run ended.

What must hold: :func:`run_demo` always returns a summary dict (``ok`` false with ``error`` when something did
not start) and writes ``summary.json``, the MCAP recording and the plots into the run folder.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.live import Live

from ..daemons.process import DaemonProcess
from .live import LiveView
from .report import build_summary, print_report, write_plots


def _start_recorder(out: Path, rig_name: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "teleimpedance.runtime.cli", "record", "--connect", "tcp/127.0.0.1:7447",
           "--connect", "tcp/127.0.0.1:7448", "--rig-name", rig_name, "--out", str(out), "--json"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _stop_recorder(proc: subprocess.Popen) -> dict | None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    try:
        return json.loads(out)
    except ValueError:
        return {"error": (err or out or "").strip().splitlines()[-3:]}


def run_demo(rig_path: str, run_dir: Path, duration_s: float, *, headless: bool = False,
             console: Console | None = None) -> dict:
    console = console or Console()
    if not console.is_terminal:
        console = Console(width=170)  # logs: keep a status line on one line
    run_dir.mkdir(parents=True, exist_ok=True)
    mcap_path = run_dir / "demo.mcap"
    from ..config import load_rig

    rig = load_rig(rig_path)
    follower = DaemonProcess("follower", rig_path, own_session=True)
    master = DaemonProcess("master", rig_path, own_session=True)
    recorder = None
    view = LiveView()
    error = None
    started = time.monotonic()
    interrupted = False
    try:
        follower.start()
        follower.wait_for(lambda e: e.get("event") == "started", timeout=60)
        recorder = _start_recorder(mcap_path, rig.rig.name)
        master.start()
        master.wait_for(lambda e: e.get("event") == "started", timeout=60)
        view.note("follower and master started; the scripted operator grasps each object in turn")
        started = time.monotonic()
        live_ok = console.is_terminal and not headless
        end = started + duration_s
        if live_ok:
            with Live(view.table(None, None, 0.0), console=console, refresh_per_second=4, transient=False) as live:
                while time.monotonic() < end:
                    time.sleep(0.25)
                    f, m = follower.latest_status(), master.latest_status()
                    view.observe(f, m)
                    live.update(view.table(f, m, time.monotonic() - started))
                    _check_alive(follower, master)
        else:
            next_line = started + 1.0
            while time.monotonic() < end:
                time.sleep(0.1)
                _check_alive(follower, master)
                if time.monotonic() >= next_line:
                    next_line += 1.0
                    f, m = follower.latest_status(), master.latest_status()
                    view.observe(f, m)
                    console.print(view.line(f, m, time.monotonic() - started), highlight=False, markup=False)
    except KeyboardInterrupt:
        interrupted = True
        console.print("interrupted: stopping the daemons and writing the report", highlight=False)
    except (TimeoutError, RuntimeError) as exc:
        error = str(exc)
    finally:
        elapsed = time.monotonic() - started
        recording = _stop_recorder(recorder) if recorder is not None else None
        rc_master = master.stop() if master.proc is not None else None
        rc_follower = follower.stop() if follower.proc is not None else None
    summary = build_summary(
        rig_path=rig_path, run_dir=run_dir, duration_s=elapsed, follower=follower.summary, master=master.summary,
        recording=recording, mcap_path=mcap_path, exit_codes={"follower": rc_follower, "master": rc_master},
        interrupted=interrupted, error=error,
        stderr={"follower": list(follower.stderr_tail)[-5:], "master": list(master.stderr_tail)[-5:]},
    )
    summary["plots"] = write_plots(summary, follower.summary, master.summary, mcap_path, run_dir)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    print_report(summary, console)
    return summary


def _check_alive(*procs: DaemonProcess) -> None:
    for p in procs:
        if p.proc is not None and p.proc.poll() is not None:
            tail = "\n".join(list(p.stderr_tail)[-8:])
            raise RuntimeError(f"the {p.role} exited early with status {p.proc.returncode}:\n{tail}")
