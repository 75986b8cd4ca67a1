"""The demo's report: summary.json, the printed tables, and the PNG plots (latency histogram, force profiles).

``latency_ms`` in the summary (the issue's keys): ``one_way_p50``/``one_way_p99`` are the master → follower
(command direction) one-way estimates from the master's pings, ``rtt_p50``/``rtt_p99`` their round trips,
``max`` the largest one-way estimate; ``*_count`` says how many samples each figure rests on. Pings run at
``[transport] ping_rate_hz`` (10 Hz in the demo: about 60 in 6 s, so p99 is in effect the maximum). The
better-sampled one-way figure is ``command_age_*``: every hand command's age when the follower's loop took it
(receive poll minus the master's send stamp, clock offset applied; 200 Hz), which includes the wait for the
follower's next 1 ms tick. ``clock_shared`` says the offset those rest on is the exact 0 of one host (the peers
named one clock domain: transport/clock_domain.py), not the symmetric estimate, which reads about half a tick
for two polling loops. Both sides' full figures are kept under ``master`` and ``follower``.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.table import Table

PAPER_MS = {"mean": 4.56, "max": 8.58}  # Hu et al. 2025, TCP/IP link
FINGERS = ("little", "ring", "middle", "index", "thumb")


def _lat(summary: dict | None, name: str) -> dict:
    return ((summary or {}).get("latency_ms") or {}).get(name) or {}


def _strip_hist(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "histogram_ms"}


def _timing_rows(summary: dict | None) -> dict:
    snap = (summary or {}).get("timing")
    if not snap:
        return {}
    rows = {}
    for t in [snap["tick"]] + snap["tasks"]:
        ex, la = t["execution_us"], t["lateness_us"]
        rows[t["name"]] = {
            "rate_hz": t["rate_hz"],
            "runs": t["runs"],
            "exec_p50_us": ex["p50"],
            "exec_p99_us": ex["p99"],
            "exec_max_us": ex["max"],
            "late_p50_us": la["p50"],
            "late_p99_us": la["p99"],
            "late_max_us": la["max"],
            "overruns": t["overruns"],
            "skipped": t["skipped"],
        }
    rows["_loop"] = {k: snap[k] for k in ("ticks", "overruns", "missed_deadlines", "skipped_periods", "drift_ppm")}
    ticks, skipped = snap["ticks"], snap["skipped_periods"]
    # the scheduler skips the periods it could not run: the rate it held is the base rate times the share it ran
    rows["_loop"]["loop_rate_hz"] = snap["rate_hz"] * ticks / (ticks + skipped) if ticks else None
    rows["_loop"]["overrun_pct"] = 100.0 * snap["overruns"] / ticks if ticks else None
    return rows


def _grasp(follower: dict | None) -> dict:
    seq = ((follower or {}).get("device_report") or {}).get("object_sequence")
    if not seq:
        return {}
    out = {}
    for ep in seq["episodes"]:
        entry = out.setdefault(ep["object"], {"grasps": 0, "stabilised_n": [], "peak_n": 0.0})
        entry["grasps"] += 1
        if ep["stabilised_n"] is not None:
            entry["stabilised_n"].append(ep["stabilised_n"])
        entry["peak_n"] = max(entry["peak_n"], ep["peak_n"])
    for entry in out.values():
        s = entry["stabilised_n"]
        entry["mean_n"] = sum(s) / len(s) if s else None
    return out


def build_summary(
    *,
    rig_path,
    run_dir: Path,
    duration_s: float,
    follower: dict | None,
    master: dict | None,
    recording: dict | None,
    mcap_path: Path,
    exit_codes: dict,
    interrupted: bool,
    error: str | None,
    stderr: dict,
    pids: dict | None = None,
) -> dict:
    rtt = _lat(master, "rtt")
    one_way = _lat(master, "one_way_forward")
    age = _lat(follower, "command_age")
    g2a, c2v = _lat(master, "glove_to_applied"), _lat(master, "contact_to_vibration")
    ok = error is None and follower is not None and master is not None and all(rc == 0 for rc in exit_codes.values())
    summary = {
        "ok": ok,
        "error": error,
        "interrupted": interrupted,
        "rig": str(rig_path),
        "run_dir": str(run_dir),
        "duration_s": round(duration_s, 3),
        "latency_ms": {
            "one_way_p50": one_way.get("p50"),
            "one_way_p99": one_way.get("p99"),
            "one_way_mean": one_way.get("mean"),
            "one_way_count": one_way.get("count", 0),
            "rtt_p50": rtt.get("p50"),
            "rtt_p99": rtt.get("p99"),
            "rtt_mean": rtt.get("mean"),
            "rtt_count": rtt.get("count", 0),
            "max": one_way.get("max"),
            "glove_to_applied_p50": g2a.get("p50"),
            "glove_to_applied_p99": g2a.get("p99"),
            "glove_to_applied_count": g2a.get("count", 0),
            "contact_to_vibration_p50": c2v.get("p50"),
            "contact_to_vibration_p99": c2v.get("p99"),
            "contact_to_vibration_count": c2v.get("count", 0),
            "command_age_p50": age.get("p50"),
            "command_age_p99": age.get("p99"),
            "command_age_max": age.get("max"),
            "command_age_count": age.get("count", 0),
            "paper_tcp_ip": PAPER_MS,
            # whether the one-way figures rest on the exact offset 0 (one host) or on the symmetric estimate
            "clock_shared": ((master or {}).get("latency_ms") or {}).get("clock_shared"),
            "master": {
                k: _strip_hist(v) for k, v in ((master or {}).get("latency_ms") or {}).items() if isinstance(v, dict)
            },
            "follower": {
                k: _strip_hist(v) for k, v in ((follower or {}).get("latency_ms") or {}).items() if isinstance(v, dict)
            },
        },
        "timing": {"follower": _timing_rows(follower), "master": _timing_rows(master)},
        "rt": {"follower": (follower or {}).get("rt"), "master": (master or {}).get("rt")},
        "grasp": _grasp(follower),
        "follower": {
            k: (follower or {}).get(k)
            for k in (
                "mode",
                "commands",
                "watchdog",
                "vibration_pulses",
                "bad_payloads",
                "loop",
                "rate_groups",
                "phase_align",
            )
        },
        "master": {
            k: (master or {}).get(k)
            for k in ("commands_sent", "glove_writes", "vibration_pulses", "feedback_received", "bad_payloads")
        },
        "recording": {"file": str(mcap_path), **(recording or {})},
        "exit_codes": exit_codes,
        "pids": pids or {},
        "stderr_tail": stderr if not ok else {},
    }
    return summary


def _f(v, fmt=".2f") -> str:
    return "-" if v is None else format(v, fmt)


def print_report(summary: dict, console: Console) -> None:
    lat = summary["latency_ms"]
    t = Table(
        title="latency (ms) — master → follower over zenoh on loopback; n = samples behind each row",
        title_justify="left",
    )
    for c in ("figure", "n", "p50", "p99", "mean", "max"):
        t.add_column(c, justify="left" if c == "figure" else "right")
    rows = [
        (lat["master"], "one_way_forward", "one-way master→follower (pings)"),
        (lat["master"], "one_way_backward", "one-way follower→master (pings)"),
        (lat["master"], "rtt", "round trip (pings)"),
        (lat["follower"], "command_age", "command age on the follower (every command)"),
        (lat["master"], "glove_to_applied", "glove motion → hand command applied"),
        (lat["master"], "contact_to_vibration", "contact onset → vibration on the glove"),
    ]
    for side, name, label in rows:
        d = side.get(name) or {}
        t.add_row(
            label, str(d.get("count", 0)), _f(d.get("p50")), _f(d.get("p99")), _f(d.get("mean")), _f(d.get("max"))
        )
    t.add_row("paper (TCP/IP link)", "", "", "", _f(PAPER_MS["mean"]), _f(PAPER_MS["max"]))
    console.print(t)

    for side in ("follower", "master"):
        rows = summary["timing"].get(side) or {}
        if not rows:
            continue
        loop = rows.get("_loop", {})
        tt = Table(
            title=f"{side} timing (µs): ticks {loop.get('ticks')}, overruns {loop.get('overruns')}, "
            f"missed {loop.get('missed_deadlines')}, drift {_f(loop.get('drift_ppm'), '+.1f')} ppm",
            title_justify="left",
        )
        for c in (
            "task",
            "Hz",
            "runs",
            "exec p50",
            "exec p99",
            "exec max",
            "late p50",
            "late p99",
            "late max",
            "overruns",
        ):
            tt.add_column(c, justify="left" if c == "task" else "right")
        for name, r in rows.items():
            if name == "_loop":
                continue
            tt.add_row(
                name,
                f"{r['rate_hz']:g}",
                str(r["runs"]),
                _f(r["exec_p50_us"], ".1f"),
                _f(r["exec_p99_us"], ".1f"),
                _f(r["exec_max_us"], ".0f"),
                _f(r["late_p50_us"], ".1f"),
                _f(r["late_p99_us"], ".1f"),
                _f(r["late_max_us"], ".0f"),
                str(r["overruns"]),
            )
        console.print(tt)

    for side, lines in (summary.get("rt") or {}).items():
        missing = [line for line in lines or [] if ": not applied" in line and "not requested" not in line]
        applied = sum(1 for line in lines or [] if ": applied" in line)
        if lines:
            console.print(
                f"{side} RT: {applied} of {len(lines)} steps applied"
                + ("".join(f"\n  {line}" for line in missing) if missing else ""),
                highlight=False,
                markup=False,
                soft_wrap=True,
            )

    g = summary["grasp"]
    if g:
        gt = Table(title="grasps (adaptive FL-DCP): stabilised fingertip force per object", title_justify="left")
        for c in ("object", "grasps", "stabilised N (mean)", "peak N"):
            gt.add_column(c, justify="left" if c == "object" else "right")
        for name, e in g.items():
            gt.add_row(name, str(e["grasps"]), _f(e["mean_n"]), _f(e["peak_n"]))
        console.print(gt)
    viewer = summary.get("viewer")
    if viewer:
        lag = viewer.get("lag_ms") or {}
        if "error" in viewer:
            console.print(f"viewer: {viewer['error']}", highlight=False, soft_wrap=True)
        else:
            console.print(
                f"viewer: {viewer.get('messages', 0)} messages, {viewer.get('poses', 0)} 3D poses; follower state → "
                f"viewer lag p50 {_f(lag.get('p50'), '.1f')} ms, p99 {_f(lag.get('p99'), '.1f')} ms, max "
                f"{_f(lag.get('max'), '.1f')} ms (n = {lag.get('count', 0)}). Again, from the recording: "
                f"teleimpedance view {summary['recording']['file']}",
                highlight=False,
                soft_wrap=True,
            )
    state = "ok" if summary["ok"] else f"FAILED: {summary['error'] or summary['exit_codes']}"
    console.print(
        f"run folder {summary['run_dir']}: summary.json, {Path(summary['recording']['file']).name}, "
        f"{', '.join(Path(p).name for p in summary.get('plots', []))} — {state}",
        highlight=False,
    )


def write_plots(summary: dict, follower: dict | None, master: dict | None, mcap_path: Path, run_dir: Path) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    import numpy as np

    fig, ax = plt.subplots(figsize=(8, 4.5))
    plotted = False
    edges = np.logspace(-2, 2, 61)  # 0.01 .. 100 ms, 15 bins per decade
    for side, name, label in (
        ("master", "one_way_forward", "one-way master→follower"),
        ("master", "rtt", "round trip (master's pings)"),
        ("follower", "command_age", "command age on receive"),
    ):
        hist = _lat(master if side == "master" else follower, name).get("histogram_ms") or []
        if not hist:
            continue
        mids = np.array([(lo + hi) / 2 for lo, hi, _ in hist])
        counts = np.array([c for _, _, c in hist], dtype=float)
        binned, _ = np.histogram(np.clip(mids, edges[0], edges[-1]), bins=edges, weights=counts)
        ax.stairs(binned / counts.sum(), edges, label=f"{label} (n={int(counts.sum())})", linewidth=1.5)
        plotted = True
    ax.axvline(PAPER_MS["mean"], color="k", linestyle="--", linewidth=1, label="paper mean 4.56 ms")
    ax.set_xscale("log")
    ax.set_xlabel("latency (ms)")
    ax.set_ylabel("fraction of samples")
    ax.set_title("zenoh loopback latency during the demo")
    if plotted:
        ax.legend()
    path = run_dir / "latency_histogram.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(str(path))

    t, forces, problem = _read_state_forces(mcap_path)
    if problem:
        summary.setdefault("notes", []).append(f"force plot: {problem}")
    if t:
        seq = ((follower or {}).get("device_report") or {}).get("object_sequence") or {}
        fig = force_figure(t, forces, seq.get("episodes", []))
        path = run_dir / "force_profiles.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))
    return written


def force_figure(t: list[int], forces: list[list[float]], episodes: list[dict]):
    """The fingertip-force figure: one line per finger, each grasp shaded and labelled; the legend sits in its
    own row below the axes (constrained layout), clear of the title and of the curves."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5), layout="constrained")
    t0 = t[0]
    for i, name in enumerate(FINGERS):
        ax.plot([(x - t0) / 1e9 for x in t], [f[i] for f in forces], label=name, linewidth=1)
    for ep in episodes:
        start = (ep["start_ns"] - t0) / 1e9
        end = ((ep["end_ns"] or t[-1]) - t0) / 1e9
        ax.axvspan(start, end, alpha=0.12, color="tab:gray")
        ax.text(start + 0.05, -0.12, ep["object"], fontsize=8, va="top")
    ax.axhline(0.15, color="tab:red", linestyle=":", linewidth=1, label="contact 0.15 N")
    ax.set_xlabel("time (s, follower clock)")
    ax.set_ylabel("fingertip force (N)")
    ax.set_title("fingertip forces recorded from the follower's state stream (grey: one grasp per object)")
    ax.set_ylim(bottom=-0.35)
    fig.legend(ncol=6, fontsize=8, loc="outside lower center")
    return fig


def _read_state_forces(mcap_path: Path):
    """``(stamps_ns, forces, problem)`` of every hand-state message in the recording; ``problem`` says why
    the series is empty or cut short (no file, a file the recorder could not finish)."""
    if not mcap_path.exists():
        return [], [], f"no recording at {mcap_path}"
    from mcap.reader import make_reader

    from teleimpedance.runtime.transport import wire

    stamps, forces = [], []
    try:
        with open(mcap_path, "rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages():
                if not channel.topic.endswith("/follower/state"):
                    continue
                decoded = wire.decode_any(message.data)
                if decoded is None:
                    continue
                _, msg = decoded
                stamps.append(msg.stamp_ns)
                forces.append([float(x) for x in msg.forces[:5]])
    except Exception as exc:  # an unfinished file (killed recorder): plot what could be read
        return stamps, forces, f"recording read up to {len(stamps)} states: {type(exc).__name__}: {exc}"
    return stamps, forces, None if stamps else "no hand-state messages in the recording"
