"""Learning from demonstration (issue #12): DTW, alignment, LWR in the master loop, ELM, side by side in one run.

    .venv/bin/python benchmarks/bench_learning.py [--rounds 7] [--loop-s 5] [--json FILE]

Targets:
- ``dtw`` of two 300 × 4 sequences with the full path no slower than dtaidistance's C path
  (``dtw_ndim.warping_path(use_c=True)``) in the same run; ``align`` of 5 demos of ~300 samples ≤ 50 ms;
- LWR ``predict_one`` inside the 200 Hz master loop ≤ 50 µs (beside the full-weight ``predict`` of one query,
  what it saves); the skill task (player + take-over) at 200 Hz on the real clock with no overrun;
- ELM predict of one sample ≤ 10 µs; fit of 20 demos × 300 samples at L = 100 ≤ 50 ms (beside ``pinv(H) @ T``).
Rounds alternate ours and the reference so a noisy moment hits both; medians of per-round medians are reported.
Beside them, hot and cold per call (:mod:`teleimpedance.runtime.apps.hot_cold`) of the per-tick calls, cold after
a sleep of one period of the 200 Hz loop they run in (5 ms).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
from dtaidistance import dtw_ndim

from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.hal import ArmCommand, StylusState
from teleimpedance.runtime.ports import Port
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.tasks.dtw import align, dtw
from teleimpedance.tasks.elm import ExtremeLearningMachine
from teleimpedance.tasks.lwr import LocallyWeightedRegression
from teleimpedance.tasks.skill import learn_skill
from teleimpedance.tasks.skill_player import SkillPlayer
from teleimpedance.tasks.takeover import Takeover


def per_call_us(fn, calls: int) -> float:
    clock = time.perf_counter_ns
    t0 = clock()
    for _ in range(calls):
        fn()
    return (clock() - t0) / calls / 1e3


def sweep_like(n: int, rng, warp: float = 1.0) -> np.ndarray:
    s = np.linspace(0, 1, n) ** warp
    return np.c_[
        0.45 + 0.02 * np.sin(2 * np.pi * s),
        0.08 * np.sin(6 * np.pi * s),
        0.06 + 0.04 * np.cos(6 * np.pi * s),
        0.3 + 0.3 * (np.sin(6 * np.pi * s) > 0),
    ] + 0.002 * rng.standard_normal((n, 4))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--loop-s", type=float, default=5.0, help="seconds of the 200 Hz skill loop (default 5)")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    out: dict = {}

    # DTW: ours vs dtaidistance's C path, same inputs, alternating
    x, y = rng.standard_normal((300, 4)), rng.standard_normal((300, 4))
    ours, ref = [], []
    for _ in range(args.rounds):
        ours.append(per_call_us(lambda: dtw(x, y), 50))
        ref.append(per_call_us(lambda: dtw_ndim.warping_path(x, y, use_c=True, include_distance=True), 50))
    ratios = [o / r for o, r in zip(ours, ref, strict=True)]
    out["dtw_300x4"] = {
        "ours_us": statistics.median(ours),
        "dtaidistance_c_us": statistics.median(ref),
        "ratio_median": statistics.median(ratios),
    }
    demos = [sweep_like(n, rng, w) for n, w in ((280, 1.1), (300, 1.0), (310, 0.9), (295, 1.05), (320, 0.95))]
    out["align_5x300_ms"] = statistics.median(per_call_us(lambda: align(demos), 5) / 1e3 for _ in range(args.rounds))

    # LWR at one query: a skill of 3 demos × 2000 samples (10 s at 200 Hz), CV'd and a wider bandwidth
    long = [sweep_like(n, rng, w) for n, w in ((1950, 1.05), (2000, 1.0), (2050, 0.95))]
    fit = learn_skill(long, 0.005)
    out["lwr"] = {"bandwidth_cv_s2": fit.bandwidth}
    tq = rng.uniform(0, fit.skill.duration, 2000)
    for label, band in (("cv", fit.bandwidth), ("0.01", 0.01)):
        model = LocallyWeightedRegression(band).fit(np.tile(fit.times, 3), fit.aligned.reshape(-1, 4))
        it = iter(np.tile(tq, 100))
        one = [per_call_us(lambda m=model, q=it: m.predict_one(next(q)), 2000) for _ in range(args.rounds)]
        full = [per_call_us(lambda m=model, q=it: m.predict([next(q)]), 300) for _ in range(args.rounds)]
        out["lwr"][f"predict_one_us_{label}"] = statistics.median(one)
        out["lwr"][f"predict_full_us_{label}"] = statistics.median(full)

    # the skill task in a 200 Hz loop on the real clock
    skill = fit.skill
    hold: Port[bool] = Port("skill_hold", False)
    player = SkillPlayer(skill, hold=hold)
    stylus: Port[StylusState] = Port("stylus_state", StylusState(np.zeros(3), np.eye(3), 0, 0))
    operator: Port[ArmCommand] = Port("arm_command", ArmCommand(np.array([0.45, 0.0, 0.1])))
    sw = Takeover(
        skill=player.command,
        skill_activation=player.activation,
        operator=operator,
        operator_activation=Port("activation", 0.3),
        stylus=stylus,
        hold=hold,
    )
    step_us = []
    for k in range(4000):
        t0 = time.perf_counter_ns()
        player.step(k * 5_000_000, 0.005)
        sw.step(k * 5_000_000, 0.005)
        step_us.append((time.perf_counter_ns() - t0) / 1e3)
    player.restart()
    sched = Scheduler(200.0, RealClock(), name="skill")
    sched.add_task(player)
    sched.add_task(sw)
    counters = sched.run(duration_s=args.loop_s)
    snap = sched.snapshot()
    out["skill_step"] = {
        "player_plus_takeover_p50_us": float(np.percentile(step_us, 50)),
        "p99_us": float(np.percentile(step_us, 99)),
        "loop_200hz_ticks": counters.ticks,
        "loop_200hz_overruns": counters.overruns,
        "loop_tick_p99_us": snap.get("tick", {}).get("execution", {}).get("p99_us"),
    }

    # ELM: one-sample predict; fit 20 × 300 at L = 100 beside pinv
    X = np.concatenate([sweep_like(300, rng)[:, :3] for _ in range(20)])
    T = np.gradient(X, axis=0) * 100
    elm = ExtremeLearningMachine(100).fit(X, T)
    x0 = X[0]
    out["elm"] = {
        "predict_one_us": statistics.median(per_call_us(lambda: elm.predict(x0), 5000) for _ in range(args.rounds))
    }
    fits, pinvs = [], []
    for _ in range(args.rounds):
        fits.append(per_call_us(lambda: ExtremeLearningMachine(100).fit(X, T), 3) / 1e3)
        pinvs.append(per_call_us(lambda: np.linalg.pinv(elm.hidden(X)) @ T, 3) / 1e3)
    out["elm"].update({"fit_20x300_L100_ms": statistics.median(fits), "pinv_reference_ms": statistics.median(pinvs)})

    from teleimpedance.runtime.apps.hot_cold import hot_cold
    from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report

    lwr = LocallyWeightedRegression(fit.bandwidth).fit(np.tile(fit.times, 3), fit.aligned.reshape(-1, 4))
    queries, k = iter(np.tile(tq, 100)), [0]
    player.restart()

    def skill_step() -> None:
        k[0] += 1
        player.step(k[0] * 5_000_000, 0.005)
        sw.step(k[0] * 5_000_000, 0.005)

    out["hot_cold"] = hot_cold(
        {
            "LWR predict_one": lambda: lwr.predict_one(next(queries)),
            "skill step (player + take-over)": skill_step,
            "ELM predict one": lambda: elm.predict(x0),
        },
        hot_calls=2000,
        cold_calls=200,
        period_s=0.005,
    )
    d, lw, e, s = out["dtw_300x4"], out["lwr"], out["elm"], out["skill_step"]
    print("learning from demonstration (medians of per-round medians)")
    print(
        f"  dtw 300×4 + path: ours {d['ours_us']:.0f} µs, dtaidistance C {d['dtaidistance_c_us']:.0f} µs, "
        f"ratio {d['ratio_median']:.3f} (target ≤ 1)"
    )
    print(f"  align 5 × ~300: {out['align_5x300_ms']:.2f} ms (target ≤ 50)")
    print(
        f"  LWR predict_one: {lw['predict_one_us_cv']:.1f} µs at ϑ = {lw['bandwidth_cv_s2']:.2g} s² (CV), "
        f"{lw['predict_one_us_0.01']:.1f} µs at 0.01 s² (target ≤ 50); full-weight predict of one query "
        f"{lw['predict_full_us_cv']:.0f} µs"
    )
    print(
        f"  skill task (player + take-over) p50 {s['player_plus_takeover_p50_us']:.1f} µs, p99 {s['p99_us']:.1f} µs; "
        f"200 Hz loop {s['loop_200hz_ticks']} ticks, {s['loop_200hz_overruns']} overruns"
    )
    print(
        f"  ELM predict one {e['predict_one_us']:.1f} µs (target ≤ 10); "
        f"fit 20×300 L=100 {e['fit_20x300_L100_ms']:.1f} ms "
        f"(target ≤ 50; pinv(H) @ T {e['pinv_reference_ms']:.1f} ms)"
    )
    print(hot_cold_report("per call, hot (back to back) and cold (after one 5 ms loop period):", out["hot_cold"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
