"""One follower hand step (6 DOF: target filter, contact, identification step, DCP, impedance), timed.

    .venv/bin/python benchmarks/bench_hand_step.py [--seconds 4] [--rounds 3] [--json FILE]

A synthetic grasp on virtual stamps: free motion, contact on all five fingertips, the 1 s identification
window, then the DCP stiffness transition and holding; released at the end. Times are per ``update`` call
(perf_counter_ns around the call only), reported over all steps and per phase (free / identification window /
adaptive hold), plus the one step that closes the window and runs both fuzzy systems. Also the same steps
through ``HandControl.step`` on an in-memory hand (HAL read + write included), and position mode beside
adaptive mode in the same run. Beside them, hot and cold per call (:mod:`teleimpedance.runtime.apps.hot_cold`:
back to back, and each after a 1 ms sleep, what the follower's loop sees) of the adaptive update and the
task. Target (issue #3): at most 100 µs median per step. The paper's adaptive
method took 54.6 ms per cycle.
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import time

import numpy as np

from teleimpedance.hal_sim.memory import MemoryHand
from teleimpedance.runtime.apps.hot_cold import hot_cold
from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report
from teleimpedance.runtime.hal import HandState
from teleimpedance.runtime.ports import FixedAuthority, Port
from teleimpedance.tasks.dcp import Dcp
from teleimpedance.tasks.hand_control import HandControl, HandTarget
from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams

MS = 1_000_000
UPPER = np.deg2rad([157.7, 157.7, 157.7, 157.7, 66.6, 75.0])


def trace(n: int) -> np.ndarray:
    t = np.arange(n) * 1e-3
    f = np.clip((t - 0.3) * 15.0, 0.0, 3.0)
    f[t > (n * 1e-3 - 0.3)] = 0.0
    forces = np.zeros((n, 6))
    forces[:, :5] = f[:, None] * np.array([0.8, 0.9, 1.0, 1.1, 1.2])
    return forces


def time_pipeline(mode: str, n: int, dcp: Dcp) -> tuple[list[float], list[str], float]:
    p = HandPipeline(np.zeros(6), UPPER, HandPipelineParams(mode=mode), dcp=dcp)
    forces = trace(n)
    rng = np.random.default_rng(1)
    targets = np.clip(np.linspace(0.0, 1.2, n)[:, None] + 0.01 * rng.standard_normal((n, 6)), 0, UPPER)
    q = np.zeros(6)
    states = [HandState(q + 0.5 * targets[k], np.zeros(6), forces[k], k * MS) for k in range(n)]
    times, phases, closing = [], [], float("nan")
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for k in range(n):
            t0 = clock()
            r = p.update(states[k], targets[k], k * MS, 1e-3)
            dt = (clock() - t0) / 1e3
            times.append(dt)
            if r.identification is not None:
                closing = dt
            phases.append("adaptive" if r.identified else ("window" if r.hand_contact else "free"))
    finally:
        gc.enable()
    return times, phases, closing


def time_task(n: int, dcp: Dcp) -> list[float]:
    hand = MemoryHand(clock=lambda: stamp[0])
    stamp = [0]
    hand.configure()
    hand.activate()
    pipeline = HandPipeline(hand.limits.lower, hand.limits.upper, HandPipelineParams(mode="adaptive"), dcp=dcp)
    target = Port("target", HandTarget(np.full(6, 1.0), "adaptive"))
    task = HandControl(hand, pipeline, target=target, authority=FixedAuthority(), clock=lambda: stamp[0])
    forces = trace(n)
    times = []
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for k in range(n):
            stamp[0] = k * MS
            hand.inject(forces=forces[k])
            t0 = clock()
            task.step(k * MS, 1e-3)
            times.append((clock() - t0) / 1e3)
    finally:
        gc.enable()
    return times


def cold_figures(dcp: Dcp, calls: int = 2300) -> dict:
    """Hot and cold µs per adaptive update and per task step, on the synthetic grasp (each call the next step)."""
    forces = trace(calls)
    targets = np.clip(np.linspace(0.0, 1.2, calls)[:, None], 0, UPPER)
    p = HandPipeline(np.zeros(6), UPPER, HandPipelineParams(mode="adaptive"), dcp=dcp)
    states = [HandState(0.5 * targets[k], np.zeros(6), forces[k], k * MS) for k in range(calls)]
    k = [0, 0]

    def update() -> None:
        i = min(k[0], calls - 1)
        k[0] += 1
        p.update(states[i], targets[i], k[0] * MS, 1e-3)

    stamp = [0]
    hand = MemoryHand(clock=lambda: stamp[0])
    hand.configure()
    hand.activate()
    pipeline = HandPipeline(hand.limits.lower, hand.limits.upper, HandPipelineParams(mode="adaptive"), dcp=dcp)
    target = Port("target", HandTarget(np.full(6, 1.0), "adaptive"))
    task = HandControl(hand, pipeline, target=target, authority=FixedAuthority(), clock=lambda: stamp[0])

    def task_step() -> None:
        k[1] += 1
        stamp[0] = k[1] * MS
        hand.inject(forces=forces[min(k[1], calls - 1)])
        task.step(k[1] * MS, 1e-3)

    return hot_cold({"adaptive update": update, "task.step (MemoryHand)": task_step}, hot_calls=1000, cold_calls=300)


def stats(values: list[float]) -> dict:
    a = np.asarray(values)
    return {
        "n": int(a.size),
        "p50": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated grasp length per round (default 4)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    n = int(args.seconds * 1000)
    dcp = Dcp.from_sigmoid()
    adaptive, position, task, closing = [], [], [], []
    by_phase: dict[str, list[float]] = {"free": [], "window": [], "adaptive": []}
    for _ in range(args.rounds):
        t, ph, c = time_pipeline("adaptive", n, dcp)
        adaptive += t
        closing.append(c)
        for v, name in zip(t, ph, strict=True):
            by_phase[name].append(v)
        position += time_pipeline("position", n, dcp)[0]
        task += time_task(n, dcp)
    report = {
        "adaptive_update_us": stats(adaptive),
        "adaptive_by_phase_us": {k: stats(v) for k, v in by_phase.items() if v},
        "window_closing_step_us": {"median": statistics.median(closing), "all": closing},
        "position_update_us": stats(position),
        "task_step_with_memory_hand_us": stats(task),
        "target_p50_us_max": 100.0,
        "paper_adaptive_cycle_ms": 54.6,
    }

    def line(label, s):
        print(f"{label:<40} p50 {s['p50']:7.1f} µs  p90 {s['p90']:7.1f}  p99 {s['p99']:7.1f}  max {s['max']:8.1f}")

    line("adaptive update (all steps)", report["adaptive_update_us"])
    for name, s in report["adaptive_by_phase_us"].items():
        line(f"  phase: {name}", s)
    print(
        f"{'  step closing the window (2 fuzzy evals)':<40} median {report['window_closing_step_us']['median']:.1f} µs"
    )
    line("position update (baseline)", report["position_update_us"])
    line("task.step with MemoryHand (HAL incl.)", report["task_step_with_memory_hand_us"])
    report["hot_cold"] = cold_figures(dcp)
    print(hot_cold_report("per call, hot (back to back) and cold (after one 1 ms loop period):", report["hot_cold"]))
    p50 = report["adaptive_update_us"]["p50"]
    print(
        f"target p50 <= 100 µs: {'met' if p50 <= 100.0 else 'NOT met'}; "
        f"paper's adaptive cycle 54.6 ms = {54600.0 / p50:.0f}× our median step"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
