"""What the viewer costs the daemons: the demo without it, with it, and with it and a browser, side by side.

    .venv/bin/python benchmarks/bench_viewer.py [--rounds 3] [--duration 15] [--no-browser] [--json out.json]
    .venv/bin/python benchmarks/bench_viewer.py --window [--rounds 3] [--duration 15]

Each round runs the demo (``run_demo``: follower, master, recorder as child processes on loopback, the demo
rig on free ports) once per condition, in turn, so slow drifts of a shared machine hit every condition alike:

- ``without``: the demo as ``make demo`` runs it;
- ``subscriber``: the demo and a second recorder (nice 10): one more zenoh subscriber of every stream and no
  Rerun, which tells zenoh's fan-out to one more peer (any subscriber pays it) from the viewer's own work;
- ``viewer``: ``demo --view`` (the viewer process at nice 10 and its ``rerun --serve-web`` child);
- ``browser``: ``demo --view`` with a headless Chromium (nice 15, software WebGL: this VM has no GPU) showing
  the page for the whole run, which is what a person watching adds on this machine.

With ``--window`` it measures MuJoCo's window instead (``follower --viewer``): follower and master daemons as
children, the follower with and without the window in turn, on a virtual display (Xvfb: software OpenGL, no
GPU), and reports the follower's overruns, tick p99s and the window task's own execution time.

For each daemon it reports per condition the median over rounds of: overruns, missed deadlines, tick
execution p99, tick lateness p99, and the ratio to ``without`` of the same round; and the viewer's follower
state → viewer lag (p50, p99, max). Targets (issue 16): the viewer adds no overrun to either daemon; lag ≤ 100
ms p99 on loopback. The machine is small and shared: read the ratios, measured in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

REPO = Path(__file__).resolve().parents[1]
LAG_TARGET_MS = 100.0
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
    "--window-size=1152,860",
    "--remote-debugging-port=0",  # keeps a headless browser open on its page
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rig(folder: Path, ports: tuple[int, int] | None = None) -> Path:
    fport, mport = ports or (_free_port(), _free_port())
    text = (REPO / "deploy" / "demo.toml").read_text()
    text = text.replace("7447", str(fport)).replace("7448", str(mport)).replace('name = "demo"', f'name = "b{fport}"')
    path = folder / f"rig{fport}.toml"
    path.write_text(text)
    return path


def _accepts(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def run_once(condition: str, duration_s: float, folder: Path) -> dict:
    from teleimpedance.runtime.apps.demo.supervisor import run_demo

    web, grpc = _free_port(), _free_port()
    view = condition in ("viewer", "browser")
    out: dict = {}
    quiet = Console(file=io.StringIO(), width=170)
    ports = (_free_port(), _free_port())
    rig = _rig(folder, ports)

    def demo():
        with contextlib.redirect_stdout(io.StringIO()):  # the demo prints its report when not on a terminal
            out["summary"] = run_demo(
                str(rig),
                folder / f"{condition}-{time.monotonic_ns()}",
                duration_s,
                headless=True,
                console=quiet,
                view=view,
                view_ports=(web, grpc),
            )

    runner = threading.Thread(target=demo)
    runner.start()
    extra = None
    if condition == "subscriber":  # one more subscriber of every stream, no Rerun: zenoh's fan-out alone
        from teleimpedance.runtime.apps.launch import ChildProcess
        from teleimpedance.runtime.apps.recorder import run_recorder

        extra = ChildProcess(
            run_recorder,
            {"connect": [f"tcp/127.0.0.1:{p}" for p in ports], "out": folder / f"extra{ports[0]}.mcap"},
            name="second recorder",
        ).start()
    browser = None
    profile = None
    if condition == "browser":
        end = time.monotonic() + 60
        while runner.is_alive() and not _accepts(web) and time.monotonic() < end:
            time.sleep(0.1)
        profile = tempfile.mkdtemp(prefix="bench-viewer-chromium-")
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        browser = subprocess.Popen(
            ["nice", "-n", "15", "chromium", *CHROMIUM_FLAGS, f"--user-data-dir={profile}", url],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    runner.join()
    if extra is not None:
        extra.stop(timeout=20)
    if browser is not None:
        browser.terminate()
        try:
            browser.wait(10)
        except subprocess.TimeoutExpired:
            browser.kill()
        shutil.rmtree(profile, ignore_errors=True)
    return out["summary"]


def figures(summary: dict) -> dict:
    row: dict = {"ok": summary["ok"]}
    for side in ("follower", "master"):
        t = summary["timing"].get(side) or {}
        loop, tick = t.get("_loop", {}), t.get("tick", {})
        row[side] = {
            "overruns": loop.get("overruns"),
            "missed": loop.get("missed_deadlines"),
            "tick_exec_p99_us": tick.get("exec_p99_us"),
            "tick_late_p99_us": tick.get("late_p99_us"),
        }
    lag = (summary.get("viewer") or {}).get("lag_ms") or {}
    row["lag_ms"] = {k: lag.get(k) for k in ("p50", "p99", "max", "count")}
    return row


def window_once(with_window: bool, duration_s: float, folder: Path, display: str) -> dict:
    from teleimpedance.runtime.apps.daemons.run import run_daemon
    from teleimpedance.runtime.apps.launch import ChildProcess

    rig = str(_rig(folder))
    follower = {"role": "follower", "rig_path": rig, "duration_s": duration_s + 2, "json_status": True}
    if with_window:
        follower["viewer"] = True
    master = {"role": "master", "rig_path": rig, "duration_s": duration_s, "json_status": True}
    with ChildProcess(run_daemon, follower, name="follower", env={"DISPLAY": display}) as f:
        f.wait_for(lambda e: e.get("event") == "started", timeout=60)
        with ChildProcess(run_daemon, master, name="master") as m:
            m.wait(duration_s + 60)
        f.wait(60)
    summary = f.last_event(lambda e: e.get("event") == "summary") or {}
    timing = summary.get("timing") or {}
    tick = timing.get("tick") or {}
    window = next((t for t in timing.get("tasks", []) if t["name"] == "mujoco_window"), None)
    return {
        "overruns": timing.get("overruns"),
        "missed": timing.get("missed_deadlines"),
        "tick_exec_p99_us": (tick.get("execution_us") or {}).get("p99"),
        "tick_late_p99_us": (tick.get("lateness_us") or {}).get("p99"),
        "window_exec_p50_us": window["execution_us"]["p50"] if window else None,
        "window_exec_p99_us": window["execution_us"]["p99"] if window else None,
        "window": summary.get("mujoco_window"),
    }


def window_main(args) -> int:
    console = Console()
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        console.print("--window needs Xvfb: apt-get install -y xvfb")
        return 2
    read, write = os.pipe()  # Xvfb picks a free display number and writes it here
    server = subprocess.Popen(
        [xvfb, "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp"], pass_fds=(write,)
    )
    os.close(write)
    with os.fdopen(read) as pipe:
        display = ":" + pipe.readline().strip()
    runs: dict[str, list[dict]] = {"without": [], "window": []}
    try:
        with tempfile.TemporaryDirectory(prefix="bench-window-") as tmp:
            for r in range(args.rounds):
                for c in runs:
                    console.print(f"round {r + 1}/{args.rounds}: follower {c} ({args.duration:g} s)", highlight=False)
                    runs[c].append(window_once(c == "window", args.duration, Path(tmp), display))
    finally:
        server.terminate()
        server.wait(10)
    table = Table(title=f"follower {args.duration:g} s × {args.rounds} rounds under Xvfb, medians")
    keys = ("overruns", "missed", "tick_exec_p99_us", "tick_late_p99_us", "window_exec_p50_us", "window_exec_p99_us")
    table.add_column("follower")
    for k in keys:
        table.add_column(k, justify="right")
    medians = {c: {k: _median([run[k] for run in rs]) for k in keys} for c, rs in runs.items()}
    for c, m in medians.items():
        table.add_row(c, *("-" if m[k] is None else f"{m[k]:.1f}" for k in keys))
    console.print(table)
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "medians": medians}, indent=1))
    return 0


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3, help="rounds of all conditions (default 3)")
    ap.add_argument("--duration", type=float, default=15.0, help="seconds per demo run (default 15, make demo's)")
    ap.add_argument("--no-browser", action="store_true", help="skip the condition with a headless Chromium")
    ap.add_argument("--window", action="store_true", help="measure MuJoCo's window (follower --viewer) instead")
    ap.add_argument("--json", default=None, metavar="FILE", help="write every run and the medians as JSON")
    args = ap.parse_args()
    if args.window:
        return window_main(args)
    conditions = ["without", "subscriber", "viewer"] + (
        [] if args.no_browser or not shutil.which("chromium") else ["browser"]
    )
    console = Console()
    runs: dict[str, list[dict]] = {c: [] for c in conditions}
    with tempfile.TemporaryDirectory(prefix="bench-viewer-") as tmp:
        for r in range(args.rounds):
            for c in conditions:
                console.print(f"round {r + 1}/{args.rounds}: {c} ({args.duration:g} s)", highlight=False)
                runs[c].append(figures(run_once(c, args.duration, Path(tmp))))
    medians: dict = {}
    for c in conditions:
        medians[c] = {}
        for side in ("follower", "master"):
            medians[c][side] = {k: _median([run[side][k] for run in runs[c]]) for k in runs[c][0][side]}
            base = runs["without"]
            medians[c][side]["overruns_ratio"] = _median(
                [
                    (run[side]["overruns"] or 0) / max(1, b[side]["overruns"] or 0)
                    for run, b in zip(runs[c], base, strict=True)
                ]
            )
        medians[c]["lag_ms"] = {k: _median([run["lag_ms"][k] for run in runs[c]]) for k in ("p50", "p99", "max")}
    table = Table(title=f"demo {args.duration:g} s × {args.rounds} rounds, medians (ratio: to 'without', same round)")
    for col in ("condition", "daemon", "overruns", "× without", "missed", "tick exec p99 µs", "tick late p99 µs"):
        table.add_column(col, justify="left" if col in ("condition", "daemon") else "right")
    for c in conditions:
        for side in ("follower", "master"):
            m = medians[c][side]
            table.add_row(
                c,
                side,
                f"{m['overruns']:g}" if m["overruns"] is not None else "-",
                f"{m['overruns_ratio']:.2f}" if m["overruns_ratio"] is not None else "-",
                f"{m['missed']:g}" if m["missed"] is not None else "-",
                f"{m['tick_exec_p99_us']:.0f}" if m["tick_exec_p99_us"] is not None else "-",
                f"{m['tick_late_p99_us']:.0f}" if m["tick_late_p99_us"] is not None else "-",
            )
    console.print(table)
    for c in ("viewer", "browser"):
        if c not in medians:
            continue
        lag = medians[c]["lag_ms"]
        console.print(
            f"{c}: follower state → viewer lag p50 {lag['p50']:.1f} ms, p99 {lag['p99']:.1f} ms, max "
            f"{lag['max']:.1f} ms (target p99 ≤ {LAG_TARGET_MS:g} ms)",
            highlight=False,
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "medians": medians}, indent=1))
    return 0 if all(run["ok"] for rs in runs.values() for run in rs) else 1


if __name__ == "__main__":
    sys.exit(main())
