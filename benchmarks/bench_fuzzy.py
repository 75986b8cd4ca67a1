"""Fuzzy ``evaluate`` (exact centroid) vs scikit-fuzzy's ``ControlSystemSimulation.compute``, same run.

    .venv/bin/python benchmarks/bench_fuzzy.py [--calls 5000] [--sk-calls 200] [--sk-points 1001] [--json FILE]

Both evaluate the paper's F_r system (5×5 table, same terms) on the same novel random inputs (so
scikit-fuzzy's input cache never hits). Rounds alternate the two so a noisy moment hits both. Targets
(issue #3): ``evaluate`` at most 20 µs median and at least 100× faster than scikit-fuzzy.
Also reports the largest disagreement between the two on the inputs used (scikit-fuzzy samples its
universe, ours is exact, so the difference shrinks as ``--sk-points`` grows). Beside them, ``evaluate`` hot and
cold (:mod:`teleimpedance.runtime.apps.hot_cold`: each call after a 1 ms sleep, what the follower's loop sees).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings

import numpy as np

from teleimpedance.runtime.apps.hot_cold import hot_cold
from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report
from teleimpedance.tasks.fuzzy import default_stiffness_identifier


def skfuzzy_system(system, points: int):
    import skfuzzy
    from skfuzzy import control as ctrl

    (n1, v1), (n2, v2) = system.inputs.items()
    out = system.output
    a = ctrl.Antecedent(np.linspace(*v1.universe, points), n1)
    b = ctrl.Antecedent(np.linspace(*v2.universe, points), n2)
    c = ctrl.Consequent(np.linspace(*out.universe, points), out.name)
    for var, fv in ((a, v1), (b, v2), (c, out)):
        for term, tri in fv.terms.items():
            var[term] = skfuzzy.trimf(var.universe, list(tri))
    rules = [ctrl.Rule(a[t1] & b[t2], c[to]) for t1, t2, to in system.rules]
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))

    def compute(x1, x2):
        sim.input[n1] = x1
        sim.input[n2] = x2
        sim.compute()
        return sim.output[out.name]

    return compute


def pct(values, q):
    return float(np.percentile(values, q))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--calls", type=int, default=5000, help="evaluate calls per round (default 5000)")
    ap.add_argument("--sk-calls", type=int, default=200, help="scikit-fuzzy calls per round (default 200)")
    ap.add_argument("--sk-points", type=int, default=1001, help="scikit-fuzzy universe samples (default 1001)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    warnings.filterwarnings("ignore", category=DeprecationWarning)

    system = default_stiffness_identifier().force_system
    compute = skfuzzy_system(system, args.sk_points)
    rng = np.random.default_rng(0)
    ours_all, sk_all, ratios, worst = [], [], [], 0.0
    for _ in range(args.rounds):
        xs = rng.uniform(0.0, 1.0, (args.calls, 2)).tolist()
        for x1, x2 in xs[:200]:  # warm-up
            system.evaluate(x1, x2)
        ours = []
        clock = time.perf_counter_ns
        for x1, x2 in xs:
            t0 = clock()
            system.evaluate(x1, x2)
            ours.append((clock() - t0) / 1e3)
        sk = []
        for x1, x2 in xs[: args.sk_calls]:
            t0 = clock()
            value = compute(x1, x2)
            sk.append((clock() - t0) / 1e3)
            worst = max(worst, abs(value - system.evaluate(x1, x2)))
        ours_all += ours
        sk_all += sk
        ratios.append(statistics.median(sk) / statistics.median(ours))
    report = {
        "evaluate_us": {
            "p50": pct(ours_all, 50),
            "p90": pct(ours_all, 90),
            "p99": pct(ours_all, 99),
            "max": max(ours_all),
        },
        "skfuzzy_compute_us": {
            "p50": pct(sk_all, 50),
            "p90": pct(sk_all, 90),
            "p99": pct(sk_all, 99),
            "max": max(sk_all),
            "universe_points": args.sk_points,
        },
        "speedup_median_of_rounds": statistics.median(ratios),
        "max_abs_difference": worst,
        "targets": {"evaluate_p50_us_max": 20.0, "speedup_min": 100.0},
    }
    e, s = report["evaluate_us"], report["skfuzzy_compute_us"]
    print(
        f"evaluate (exact centroid)   p50 {e['p50']:8.2f} µs  p90 {e['p90']:8.2f}  p99 {e['p99']:8.2f}  "
        f"max {e['max']:8.1f}"
    )
    print(
        f"skfuzzy compute ({args.sk_points} pts) p50 {s['p50']:8.1f} µs  p90 {s['p90']:8.1f}  "
        f"p99 {s['p99']:8.1f}  max {s['max']:8.1f}"
    )
    print(
        f"speed-up (median of per-round ratios): {report['speedup_median_of_rounds']:.0f}×   "
        f"max |ours − skfuzzy| on these inputs: {worst:.2e} N"
    )
    inputs = iter(rng.uniform(0.0, 1.0, (4000, 2)).tolist() * 2)
    report["hot_cold"] = hot_cold({"evaluate": lambda: system.evaluate(*next(inputs))}, hot_calls=2000, cold_calls=300)
    print(hot_cold_report("per call, hot (back to back) and cold (after one 1 ms loop period):", report["hot_cold"]))
    ok = e["p50"] <= 20.0 and report["speedup_median_of_rounds"] >= 100.0
    print("targets (p50 <= 20 µs, >= 100× faster):", "met" if ok else "NOT met")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
