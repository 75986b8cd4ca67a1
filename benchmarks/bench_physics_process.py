"""The demo with the MuJoCo world inline and in its own process (``physics = "process"``), interleaved.

    .venv/bin/python benchmarks/bench_physics_process.py [--runs 3] [--duration 15] [--json FILE]

Runs ``teleimpedance demo --headless`` ``--runs`` times per variant, alternating inline / process, on a copy of
``deploy/demo.toml`` with its own ports (17547/17548, so a demo someone else runs on the default ports is not
in the way) and, for the process variant, ``physics = "process"`` under ``[devices.hand.settings]``. Prints
per run: the 1-minute load average before it, follower overruns (% of ticks), follower tick p50/p99, the hand
task's exec p50/p99, master overruns, one-way master → follower p50/p99, command age p50, and the stabilised
grasp force per object (mean over its grasps); then the medians per variant.

``--grasps``: instead, real-time adaptive grasps of each object by a 1 kHz loop in this process, the world inline
and in its own process alternately: the stabilised force, F_r and K_r per run and their medians (the demo's
grasps depend on the operator's timing; these only on the world).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = ROOT / ".venv" / "bin" / "teleimpedance"


def rig(folder: Path, variant: str) -> Path:
    text = (ROOT / "deploy" / "demo.toml").read_text().replace("7447", "17547").replace("7448", "17548")
    if variant == "process":
        marker = "[devices.hand.settings]\n"
        if marker not in text:
            raise SystemExit("deploy/demo.toml has no [devices.hand.settings] table to add physics to")
        text = text.replace(marker, marker + 'physics = "process"\n')
    path = folder / f"demo-{variant}.toml"
    path.write_text(text)
    return path


def row(variant: str, load: float, d: dict) -> dict:
    f, m = d["timing"]["follower"], d["timing"]["master"]
    lat = d["latency_ms"]
    return {
        "variant": variant,
        "load": load,
        "ok": d["ok"],
        "follower_overruns_pct": 100 * f["tick"]["overruns"] / max(f["tick"]["runs"], 1),
        "tick_p50_us": f["tick"]["exec_p50_us"],
        "tick_p99_us": f["tick"]["exec_p99_us"],
        "hand_p50_us": f["hand"]["exec_p50_us"],
        "hand_p99_us": f["hand"]["exec_p99_us"],
        "master_overruns_pct": 100 * m["tick"]["overruns"] / max(m["tick"]["runs"], 1),
        "one_way_p50_ms": lat["one_way_p50"],
        "one_way_p99_ms": lat["one_way_p99"],
        "command_age_p50_ms": lat["command_age_p50"],
        "grasp_n": {k: v["mean_n"] for k, v in (d.get("grasp") or {}).items()},
    }


def grasp(physics: str, seconds: float, obj: str) -> dict:
    """One real-time adaptive grasp of ``obj`` by a 1 kHz sleep loop (hand read, FL-DCP pipeline, hand write)
    toward 90 % closed, reached in 1.2 s: the stabilised force (mean of the five fingertips over the last
    0.5 s), F_r, K_r."""
    import time

    import numpy as np

    from teleimpedance.hal_sim.hand import SimHand
    from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams

    hand = SimHand(SimHand.Settings(object=obj, realtime=True, physics=physics))
    hand.configure()
    hand.activate()
    pipe = HandPipeline(hand.limits.lower, hand.limits.upper, HandPipelineParams(mode="adaptive"))
    lower, span = hand.limits.lower, hand.limits.upper - hand.limits.lower
    forces, r = [], None
    start = time.monotonic_ns()
    next_ns = start
    try:
        while (now := time.monotonic_ns()) - start < seconds * 1e9:
            state = hand.read()
            closing = min((now - start) / 1.2e9, 1.0)  # the operator closes over 1.2 s, then holds
            r = pipe.update(state, lower + 0.9 * closing * span, now, 0.001)
            hand.write(r.command)
            if now - start > (seconds - 0.5) * 1e9:
                forces.append(float(np.mean(state.forces[:5])))
            next_ns += 1_000_000
            time.sleep(max(next_ns - time.monotonic_ns(), 0) / 1e9)
    finally:
        hand.finalize()
    assert r is not None
    # no sample in the window: the loop stalled past it (a loaded machine); NaN, left out of the medians
    return {"force_n": float(np.mean(forces)) if forces else math.nan, "F_r": float(r.F_r), "K_r": float(r.K_r)}


def grasps(runs: int) -> None:
    print(
        "real-time adaptive grasps, 4 s, target ramped to 90 % closed in 1.2 s: stabilised N (mean of 5 tips, "
        "last 0.5 s), F_r, K_r"
    )
    got: dict[tuple[str, str], list[dict]] = {}
    for i in range(runs):
        for obj in ("sponge", "soft_bottle", "hard_bottle"):
            for physics in ("inline", "process"):
                load = os.getloadavg()[0]
                g = grasp(physics, 4.0, obj)
                got.setdefault((obj, physics), []).append(g)
                print(
                    f"  run {i} {obj:12s} {physics:8s} load {load:5.2f}: {g['force_n']:.3f} N  F_r {g['F_r']:.3f}"
                    f"  K_r {g['K_r']:.3f}",
                    flush=True,
                )
    print("medians")
    for (obj, physics), gs in got.items():
        med = {k: statistics.median([g[k] for g in gs if math.isfinite(g[k])] or [math.nan]) for k in gs[0]}
        print(f"  {obj:12s} {physics:8s} {med['force_n']:.3f} N  F_r {med['F_r']:.3f}  K_r {med['K_r']:.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3, help="demo runs per variant")
    ap.add_argument("--duration", type=float, default=15.0, help="seconds per demo")
    ap.add_argument("--grasps", action="store_true", help="instead: real-time grasps in this process, per object")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.grasps:
        grasps(args.runs)
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rigs = {v: rig(folder, v) for v in ("inline", "process")}
        for i in range(args.runs):
            for variant, path in rigs.items():
                out = folder / f"{variant}-{i}.json"
                load = os.getloadavg()[0]
                cmd = [str(CLI), "demo", "--headless", "--duration", str(args.duration), "--rig", str(path)]
                cmd += ["--json", str(out), "--out", str(folder / f"run-{variant}-{i}")]
                subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=args.duration + 120)
                if not out.exists():
                    print(f"{variant} run {i}: no summary", file=sys.stderr)
                    continue
                r = row(variant, load, json.loads(out.read_text()))
                rows.append(r)
                print(fmt(r), flush=True)
    print("medians")
    for variant in ("inline", "process"):
        mine = [r for r in rows if r["variant"] == variant]
        if mine:
            med = {k: statistics.median(r[k] for r in mine) for k in mine[0] if isinstance(mine[0][k], float)}
            objects = mine[0]["grasp_n"].keys()
            med_grasp = {o: statistics.median(r["grasp_n"].get(o) or 0.0 for r in mine) for o in objects}
            print(fmt({"variant": variant, "ok": all(r["ok"] for r in mine), **med, "grasp_n": med_grasp}))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


def fmt(r: dict) -> str:
    grasp = " ".join(f"{k} {v:.2f}" if v is not None else f"{k} -" for k, v in r["grasp_n"].items())
    return (
        f"{r['variant']:8s} load {r['load']:5.2f} | follower overruns {r['follower_overruns_pct']:5.1f} % tick "
        f"{r['tick_p50_us']:6.0f}/{r['tick_p99_us']:6.0f} µs hand {r['hand_p50_us']:5.0f}/{r['hand_p99_us']:6.0f} µs"
        f" | master overruns {r['master_overruns_pct']:5.1f} % | one-way {r['one_way_p50_ms']:.2f}/"
        f"{r['one_way_p99_ms']:.2f} ms age {r['command_age_p50_ms']:.2f} ms | N: {grasp}"
    )


if __name__ == "__main__":
    sys.exit(main())
