"""The demo as the loops see it: `teleimpedance demo --headless` N times per variant, interleaved, and the figures.

    .venv/bin/python benchmarks/bench_demo.py [--runs 5] [--seconds 20] [--variants rt,no-rt]
        [--baseline TREE] [--out runs/bench-demo-<time>] [--json FILE] [--markdown FILE]

Variants: ``rt`` is the demo as shipped (deploy/demo.toml's per-role ``[rt]``: docs/rt.md); ``no-rt`` the same with
``--no-rt``; ``rt-noalign`` the shipped demo with ``[scheduler] phase_align = false`` (the follower's grid stays
where it started instead of following the commands' phase: what the alignment buys); ``floor`` is no demo but the
machine's own floor for a 1 kHz loop: ``benchmarks/c_floor.c`` (``clock_nanosleep(TIMER_ABSTIME)`` and a busy load
of ``--floor-load-us``, the follower's tick) at the follower's RT setting (SCHED_FIFO 80 on CPU 1, as
deploy/demo.toml places it), for the same time, in the same rounds: its loop rate and overruns fill the follower's
columns, so the demo's figures stand beside what a C loop gets on the same machine at the same moment; ``--baseline
TREE`` adds ``base``, another checkout's own ``.venv/bin/teleimpedance demo`` (e.g. main before a change), run in
the same rounds. Each round runs every variant once, in turn, so drift in the machine's load spreads over all of
them.

Per run, from the demo's own ``summary.json`` (runtime/apps/demo/report.py): follower and master overrun rate
(overruns / ticks), loop rate (the base rate times the share of periods the scheduler ran: it skips the ones it
could not), the follower's late wake-ups per minute (a whole period or more late: the OS ran it late, the
scheduler's ``missed_deadlines``), tick execution p99, one-way master → follower p50/p99 (pings) and command age
p50/p99 (every command, on the follower); from ``/proc/<pid>/stat`` while it runs: the CPU share of each process
(follower, master, recorder, the supervisor), utime + stime over the sampled window; from ``/proc/stat``: the time
the hypervisor ran something else on this VM's CPUs during the run (*steal*, ms per minute, all CPUs), which the
guest sees as stalls it cannot prevent. The 1-minute load average is read before each run. Printed: per variant the
median and [min–max] of each figure; ``--markdown`` writes that table for docs/benchmarks.md (with the date, the
machine's CPUs and the load).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from rich.console import Console
from rich.progress import Progress
from rich.table import Table

HERE = Path(__file__).resolve().parent
CLK_TCK = os.sysconf("SC_CLK_TCK")


def _cpu_ticks(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])  # utime, stime (fields 14 and 15 of stat)


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(x) for x in fh.read().split()]
    except OSError:
        return []


class CpuSampler:
    """Samples the CPU ticks of a process and its children every ``interval_s``; the share of one CPU each used
    between its first and last sample (so the figure covers the steady run, not the start-up and shutdown)."""

    def __init__(self, root: int, interval_s: float = 0.5) -> None:
        self.root, self.interval_s = root, interval_s
        self.first: dict[int, tuple[float, int]] = {}
        self.last: dict[int, tuple[float, int]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> CpuSampler:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            now = time.monotonic()
            for pid in [self.root, *_children(self.root)]:
                ticks = _cpu_ticks(pid)
                if ticks is None:
                    continue
                self.first.setdefault(pid, (now, ticks))
                self.last[pid] = (now, ticks)

    def stop(self) -> dict[int, float]:
        self._stop.set()
        self._thread.join()
        out = {}
        for pid, (t0, c0) in self.first.items():
            t1, c1 = self.last[pid]
            if t1 - t0 >= 1.0:
                out[pid] = 100.0 * (c1 - c0) / CLK_TCK / (t1 - t0)
        return out


def _loop(summary: dict, side: str) -> dict:
    """Overrun rate, loop rate and tick p99 of one daemon, from the timing rows (present on older trees too)."""
    rows = (summary.get("timing") or {}).get(side) or {}
    loop, tick = rows.get("_loop") or {}, rows.get("tick") or {}
    ticks, skipped = loop.get("ticks") or 0, loop.get("skipped_periods") or 0
    rate = tick.get("rate_hz") or 1000.0
    minutes = (ticks + skipped) / rate / 60.0
    return {
        "overrun_pct": 100.0 * loop.get("overruns", 0) / ticks if ticks else None,
        "missed_per_min": loop.get("missed_deadlines", 0) / minutes if ticks else None,
        "loop_hz": rate * ticks / (ticks + skipped) if ticks else None,
        "tick_p99_us": tick.get("exec_p99_us"),
    }


def figures(summary: dict, cpu: dict[int, float], supervisor: int) -> dict:
    lat = summary.get("latency_ms") or {}
    f, m = _loop(summary, "follower"), _loop(summary, "master")
    pids = summary.get("pids") or {}
    rt = summary.get("rt") or {}
    return {
        "ok": summary.get("ok"),
        "follower_overrun_pct": f["overrun_pct"],
        "master_overrun_pct": m["overrun_pct"],
        "follower_loop_hz": f["loop_hz"],
        "master_loop_hz": m["loop_hz"],
        "follower_missed_per_min": f["missed_per_min"],
        "follower_tick_p99_us": f["tick_p99_us"],
        "master_tick_p99_us": m["tick_p99_us"],
        "one_way_p50_ms": lat.get("one_way_p50"),
        "one_way_p99_ms": lat.get("one_way_p99"),
        "command_age_p50_ms": lat.get("command_age_p50"),
        "command_age_p99_ms": lat.get("command_age_p99"),
        **{f"cpu_{name}_pct": cpu.get(pids.get(name, -1)) for name in ("follower", "master", "recorder")},
        "cpu_supervisor_pct": cpu.get(supervisor),
        "rt_applied": {side: sum(": applied" in line for line in lines or []) for side, lines in rt.items()},
    }


COLUMNS = [
    ("follower_overrun_pct", "F overruns %", ".2f"),
    ("master_overrun_pct", "M overruns %", ".2f"),
    ("follower_loop_hz", "F loop Hz", ".1f"),
    ("master_loop_hz", "M loop Hz", ".1f"),
    ("follower_missed_per_min", "F late wake-ups /min", ".0f"),
    ("follower_tick_p99_us", "F tick p99 µs", ".0f"),
    ("master_tick_p99_us", "M tick p99 µs", ".0f"),
    ("one_way_p50_ms", "one-way p50 ms", ".2f"),
    ("one_way_p99_ms", "one-way p99 ms", ".2f"),
    ("command_age_p50_ms", "cmd age p50 ms", ".2f"),
    ("command_age_p99_ms", "cmd age p99 ms", ".2f"),
    ("cpu_follower_pct", "CPU F %", ".0f"),
    ("cpu_master_pct", "CPU M %", ".0f"),
    ("cpu_recorder_pct", "CPU rec %", ".0f"),
    ("cpu_supervisor_pct", "CPU sup %", ".0f"),
    ("steal_ms_per_min", "steal ms/min", ".0f"),
    ("load_1min", "load (1 min)", ".2f"),
]


def median_range(values: list, fmt: str) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "-"
    med = statistics.median(vals)
    if len(vals) == 1:
        return format(med, fmt)
    return f"{format(med, fmt)} [{format(min(vals), fmt)}–{format(max(vals), fmt)}]"


def aggregate(runs: list[dict], variants: list[str]) -> dict[str, dict[str, str]]:
    out = {}
    for v in variants:
        mine = [r for r in runs if r["variant"] == v]
        out[v] = {"runs": f"{sum(bool(r.get('ok')) for r in mine)}/{len(mine)}"}
        for key, _label, fmt in COLUMNS:
            out[v][key] = median_range([r.get(key) for r in mine], fmt)
    return out


def markdown(table: dict[str, dict[str, str]], args, loads: list[float]) -> str:
    head = ["variant", "runs ok", *[label for _k, label, _f in COLUMNS]]
    lines = [
        f"`benchmarks/bench_demo.py --runs {args.runs} --seconds {args.seconds:g}` on "
        f"{time.strftime('%Y-%m-%d %H:%M')} UTC, {os.cpu_count()} CPUs, load average (1 min) before the runs "
        f"{min(loads):.2f}–{max(loads):.2f} (median {statistics.median(loads):.2f}); medians [min–max] over the runs:",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for v, row in table.items():
        lines.append("| " + " | ".join([v, row["runs"], *[row[k] for k, _l, _f in COLUMNS]]) + " |")
    return "\n".join(lines) + "\n"


VARIANTS = ("rt", "no-rt", "rt-noalign", "floor")
FLOOR_PRIORITY, FLOOR_CPU = 80, 1  # deploy/demo.toml: [rt.follower] sched_fifo_priority, "auto" on 2 CPUs


def steal_ticks() -> int:
    """The steal time of all CPUs so far (USER_HZ ticks): the 8th value of /proc/stat's ``cpu`` line."""
    with open("/proc/stat") as fh:
        fields = fh.readline().split()
    return int(fields[8]) if len(fields) > 8 else 0


def build_c_floor(out: Path) -> Path:
    import shutil

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("the floor variant needs a C compiler (cc or gcc)")
    out.mkdir(parents=True, exist_ok=True)
    exe = out / "c_floor"
    subprocess.run([cc, "-O2", "-o", str(exe), str(HERE / "c_floor.c")], check=True)
    return exe


def run_floor(exe: Path, seconds: float, load_us: float) -> dict:
    """The C loop at the follower's RT setting; its figures under the follower's keys (the rest stay empty)."""
    cpu = FLOOR_CPU if (os.cpu_count() or 1) > FLOOR_CPU else -1
    res = subprocess.run(
        [str(exe), "1000", f"{seconds:g}", f"{load_us:g}", str(FLOOR_PRIORITY), str(cpu)],
        capture_output=True,
        text=True,
        timeout=seconds + 60,
    )
    if res.returncode != 0:
        return {"ok": False, "error": res.stderr.strip()}
    c = json.loads(res.stdout)
    return {
        "ok": bool(c["fifo"]),  # without SCHED_FIFO it is not the follower's setting
        "follower_overrun_pct": 100.0 * c["overruns"] / c["cycles"],
        "follower_loop_hz": c["loop_hz"],
        "follower_missed_per_min": 60.0 * c["missed_deadlines"] / seconds,
    }


def rig_without_alignment(out: Path) -> Path:
    """deploy/demo.toml with ``[scheduler] phase_align = false``, written into ``out`` (the file names no other
    file, so it runs from there)."""
    import tomllib

    text = (HERE.parent / "deploy" / "demo.toml").read_text()
    assert "phase_align" not in text, "deploy/demo.toml sets phase_align: edit it here instead of adding it"
    marker = "[scheduler]\n"
    assert marker in text
    text = text.replace(marker, marker + "phase_align = false\n", 1)
    assert tomllib.loads(text)["scheduler"]["phase_align"] is False
    out.mkdir(parents=True, exist_ok=True)
    path = out / "demo-noalign.toml"
    path.write_text(text)
    return path


def run_once(cmd: list[str], out: Path, seconds: float, cwd: Path) -> tuple[dict, dict[int, float], int]:
    """``cmd`` is the CLI and the demo's extra arguments."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "stdout.log", "w") as log:
        proc = subprocess.Popen(
            [cmd[0], "demo", "--headless", "--duration", f"{seconds:g}", "--out", str(out), *cmd[1:]],
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=cwd,
        )
        sampler = CpuSampler(proc.pid).start()
        try:
            proc.wait(timeout=seconds + 180)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        cpu = sampler.stop()
    path = out / "summary.json"
    summary = json.loads(path.read_text()) if path.exists() else {"ok": False, "error": "no summary.json"}
    return summary, cpu, proc.pid


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5, help="runs per variant (default 5)")
    ap.add_argument("--seconds", type=float, default=20.0, help="demo duration per run, s (default 20)")
    ap.add_argument(
        "--variants", default="rt,no-rt", help="comma-separated: rt, no-rt, rt-noalign, floor (default rt,no-rt)"
    )
    ap.add_argument(
        "--floor-load-us", type=float, default=350.0, help="the floor variant's busy load per tick, µs (default 350)"
    )
    ap.add_argument("--baseline", default=None, metavar="TREE", help="also run TREE/.venv/bin/teleimpedance demo")
    ap.add_argument("--out", default=None, help="folder for the runs (default runs/bench-demo-<time>)")
    ap.add_argument("--json", default=None, help="write every run's figures and the table to FILE")
    ap.add_argument("--markdown", default=None, help="write the table (for docs/benchmarks.md) to FILE")
    args = ap.parse_args()
    if args.runs < 1 or not 1.0 <= args.seconds <= 600.0:
        ap.error("--runs must be at least 1 and --seconds between 1 and 600")
    if not 0.0 <= args.floor_load_us <= 900.0:
        ap.error("--floor-load-us must lie in [0, 900] (a 1 ms period)")
    here_cli = str(Path(sys.executable).parent / "teleimpedance")
    out = Path(args.out or f"runs/bench-demo-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    commands: dict[str, tuple[list[str], Path]] = {}
    floor_exe = None
    for v in [x.strip() for x in args.variants.split(",") if x.strip()]:
        if v not in VARIANTS:
            ap.error(f"unknown variant {v!r}: {', '.join(VARIANTS)}")
        if v == "floor":
            floor_exe = build_c_floor(out)
            commands[v] = ([], HERE.parent)
            continue
        extra = ["--no-rt"] if v == "no-rt" else []
        if v == "rt-noalign":
            extra = ["--rig", str(rig_without_alignment(out))]
        commands[v] = ([here_cli, *extra], HERE.parent)
    if args.baseline:
        tree = Path(args.baseline).resolve()
        cli = tree / ".venv" / "bin" / "teleimpedance"
        if not cli.exists():
            ap.error(f"--baseline {tree}: no {cli} (run make sync there)")
        commands["base"] = ([str(cli)], tree)
    console = Console()
    runs: list[dict] = []
    with Progress(console=console) as progress:
        job = progress.add_task("demo runs", total=args.runs * len(commands))
        for i in range(args.runs):
            for v, (cmd, cwd) in commands.items():
                load = os.getloadavg()[0]
                progress.update(job, description=f"round {i + 1}/{args.runs}: {v} (load {load:.2f})")
                steal0, t0 = steal_ticks(), time.monotonic()
                if v == "floor":
                    assert floor_exe is not None
                    got = run_floor(floor_exe, args.seconds, args.floor_load_us)
                else:
                    summary, cpu, sup = run_once(cmd, out / f"{i:02d}-{v}", args.seconds, cwd)
                    got = figures(summary, cpu, sup)
                steal_ms = (steal_ticks() - steal0) * 1000.0 / CLK_TCK
                row = {"variant": v, "round": i, "load_1min": load, **got}
                row["steal_ms_per_min"] = steal_ms * 60.0 / max(time.monotonic() - t0, 1e-9)
                runs.append(row)
                progress.advance(job)
    table = aggregate(runs, list(commands))
    t = Table(title=f"demo, {args.runs} × {args.seconds:g} s per variant, interleaved: median [min–max]")
    t.add_column("figure")
    for v in commands:
        t.add_column(v, justify="right")
    t.add_row("runs ok", *[table[v]["runs"] for v in commands])
    for key, label, _fmt in COLUMNS:
        t.add_row(label, *[table[v][key] for v in commands])
    console.print(t)
    loads = [r["load_1min"] for r in runs]
    md = markdown(table, args, loads)
    if args.markdown:
        Path(args.markdown).write_text(md)
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "table": table, "markdown": md}, indent=2))
    console.print(f"runs in {out}/", highlight=False)
    return 0 if all(r.get("ok") for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
