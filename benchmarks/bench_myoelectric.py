"""The myoelectric master in the 1 kHz loop: LLGMN posterior, determination, the whole step, and relearning.

    .venv/bin/python benchmarks/bench_myoelectric.py [--samples 20000] [--seconds 10] [--json FILE]

Measured side by side in one run:

1. Per call (L = 5, K = 6, M = 2; targets: posterior <= 20 µs, determination <= 10 µs): ``LLGMN.posterior`` on
   one pattern, ``determine`` on its posteriors, and ``MyoelectricMaster.step`` with a new pattern on both arms
   (two posteriors, two determinations, the task model, the intent).
2. The loop while relearning: a real-clock ``Scheduler`` at 1 kHz runs the master on both arms' patterns
   (recorded before the loop, replayed one per tick) for ``--seconds`` each: ``none`` without adaptation;
   ``default`` adaptive learning with the daemon's settings (H0 = 0.2, a pattern per 0.5 s, a relearn per 6),
   relearning in a worker process (``ProcessRelearner``); ``worker`` relearning as often as it can there (every
   motion decision enters the set and asks for a relearn: one is always in flight); ``inline`` the same
   relearning in the loop (what the worker avoids). Reported: overruns, tick execution p50 / p99 / max,
   relearns done.
3. Hot and cold per call (:mod:`teleimpedance.runtime.apps.hot_cold`): the posterior, the determination and the
   master's step back to back and each after a 1 ms sleep, what the 1 kHz loop sees.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from teleimpedance.hal_sim.motions import motion_cycle
from teleimpedance.runtime.apps.daemons.relearn_worker import ProcessRelearner
from teleimpedance.runtime.apps.experiments.myo_task import calibrate_arms
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.ports import Port
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.tasks.adaptive_learning import AdaptiveLearner, InlineRelearner, LearningSet
from teleimpedance.tasks.emg_fukuda import EmgPattern
from teleimpedance.tasks.motion_determination import RIGHT_ARM, determine
from teleimpedance.tasks.myoelectric import MyoelectricMaster
from teleimpedance.tasks.petri import TaskModel, load_task_model


def per_call(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter_ns()
        fn()
        out.append((time.perf_counter_ns() - t0) / 1e3)
    return out


def summary(us: list[float]) -> dict[str, float]:
    a = np.asarray(us)
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "n": len(a)}


def calls(models, samples: int) -> dict[str, dict[str, float]]:
    net = models["right"].net
    rng = np.random.default_rng(0)
    xs = models["right"].teacher_x[rng.integers(0, 120, samples)].tolist()
    it = iter(xs * 3)
    post = per_call(lambda: net.posterior(next(it)), samples)
    posts = [net.posterior(x) for x in xs]
    it2 = iter(posts * 3)
    det = per_call(lambda: determine(next(it2), 0.4, RIGHT_ARM), samples)
    ports = {"left": Port("l"), "right": Port("r")}
    master = MyoelectricMaster(ports, models, TaskModel(load_task_model()))
    it3 = iter(xs * 3)
    t = [0]

    def step() -> None:
        x = next(it3)
        ports["left"].write(EmgPattern(0.4, tuple(x)), t[0])
        ports["right"].write(EmgPattern(0.4, tuple(x)), t[0])
        master.step(t[0], 0.001)
        t[0] += 1_000_000

    stp = per_call(step, samples)
    return {"llgmn_posterior": summary(post), "determination": summary(det), "master_step_two_arms": summary(stp)}


def cold_figures(models) -> dict:
    """Hot and cold µs per call of the three per-tick calls (each call the next pattern, cycling)."""
    import itertools

    from teleimpedance.runtime.apps.hot_cold import hot_cold

    net = models["right"].net
    xs = models["right"].teacher_x[np.random.default_rng(1).integers(0, 120, 500)].tolist()
    it, it2, it3 = itertools.cycle(xs), itertools.cycle([net.posterior(x) for x in xs]), itertools.cycle(xs)
    ports = {"left": Port("l"), "right": Port("r")}
    master = MyoelectricMaster(ports, models, TaskModel(load_task_model()))
    t = [0]

    def step() -> None:
        x = next(it3)
        ports["left"].write(EmgPattern(0.4, tuple(x)), t[0])
        ports["right"].write(EmgPattern(0.4, tuple(x)), t[0])
        master.step(t[0], 0.001)
        t[0] += 1_000_000

    return hot_cold(
        {
            "LLGMN posterior": lambda: net.posterior(next(it)),
            "determination": lambda: determine(next(it2), 0.4, RIGHT_ARM),
            "master step, two arms": step,
        },
        hot_calls=2000,
        cold_calls=300,
    )


def recorded_patterns(models, seconds: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Both arms' (F_EMG, x) at 1 kHz for ``seconds`` of the six-motion cycle, computed before the loop."""
    from teleimpedance.hal_sim.emg import EmgSignal
    from teleimpedance.hal_sim.muscles import muscle_model
    from teleimpedance.tasks.emg_fukuda import FukudaPipeline

    out = {}
    for k, arm in enumerate(("left", "right")):
        prof = motion_cycle(int(seconds / 2.5) + 2, seed=k)
        raw = EmgSignal("amplifier", prof, seed=50 + k, muscles=muscle_model("six-muscle", "fukuda", 5)).take(
            int(seconds * 1000) + 10
        )
        out[arm] = FukudaPipeline(models[arm].fukuda).push_block(raw)
    return out


def loop(models, seconds: float, mode: str, patterns) -> dict[str, object]:
    """The master at 1 kHz on a real clock, its patterns replayed one per tick (the EMG front ends' cost is
    measured in bench_emg.py; here only the classifier, the determination, the task model and relearning)."""
    clock = RealClock()
    ports = {"left": Port("l"), "right": Port("r")}
    tick = {"i": 0}

    def replay(now_ns: int, period_s: float) -> None:
        i = tick["i"] % len(patterns["left"][0])
        for arm in ("left", "right"):
            force, x = patterns[arm]
            ports[arm].write(EmgPattern(float(force[i]), tuple(x[i].tolist())), now_ns)
        tick["i"] += 1

    relearners: dict = {}
    learners: dict = {}
    arm_models = dict(models)
    if mode != "none":
        for arm in ("left", "right"):
            relearners[arm] = InlineRelearner() if mode == "inline" else ProcessRelearner().start()
            # "default": the daemon's settings (H0 = 0.2, one pattern per 0.5 s, a relearn per 6 patterns);
            # otherwise every motion decision enters the set and asks for a relearn: one is always running
            stress = {} if mode == "default" else {"entropy_threshold": 10.0, "min_interval_s": 0.0, "relearn_every": 1}
            learners[arm] = AdaptiveLearner(
                models[arm].net.copy(),
                LearningSet(models[arm].teacher_x, models[arm].teacher_y),
                relearners[arm],
                **stress,
            )
            arm_models[arm] = replace(models[arm], net=learners[arm].net)
    master = MyoelectricMaster(ports, arm_models, TaskModel(load_task_model()), learners=learners)
    sched = Scheduler(1000.0, clock, name=f"myo-{mode}")
    sched.add_task(replay, name="replay")
    sched.add_task(master)
    try:
        sched.run(duration_s=seconds)
    finally:
        for r in relearners.values():
            r.close()
    snap = sched.snapshot()
    ex = snap["tick"]["execution_us"]
    master_ex = next(t for t in snap["tasks"] if t["name"] == "myoelectric")["execution_us"]
    return {
        "mode": mode,
        "ticks": snap["ticks"],
        "overruns": snap["overruns"],
        "tick_execution_us": {"p50": ex["p50"], "p99": ex["p99"], "max": ex["max"]},
        "master_execution_us": {"p50": master_ex["p50"], "p99": master_ex["p99"], "max": master_ex["max"]},
        "relearns": sum(a.stats.submitted for a in learners.values()),
        "accepted": sum(a.stats.accepted for a in learners.values()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    models = calibrate_arms(0)
    patterns = recorded_patterns(models, args.seconds)
    result = {
        "calls": calls(models, args.samples),
        "loop": [loop(models, args.seconds, m, patterns) for m in ("none", "default", "worker", "inline")],
        "hot_cold": cold_figures(models),
    }
    for name, s in result["calls"].items():
        print(f"{name:<24} median {s['median_us']:7.2f} µs   p99 {s['p99_us']:7.2f} µs")
    print(f"{'loop':<8}{'ticks':>8}{'overruns':>10}{'tick p50':>10}{'p99':>10}{'max µs':>11}{'relearns':>10}")
    for r in result["loop"]:
        t = r["tick_execution_us"]
        print(
            f"{r['mode']:<8}{r['ticks']:>8}{r['overruns']:>10}{t['p50']:>10.1f}{t['p99']:>10.1f}{t['max']:>11.1f}"
            f"{r['relearns']:>10}"
        )
    from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report

    print(hot_cold_report("per call, hot (back to back) and cold (after one 1 ms loop period):", result["hot_cold"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)


if __name__ == "__main__":
    main()
