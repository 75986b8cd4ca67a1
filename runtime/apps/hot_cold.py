"""Hot and cold per-call times: what a benchmark measures back to back, and what a loop that sleeps sees.

On these VMs code runs cold after every sleep (no halt polling; the host reuses the core): ``mj_step`` takes
11 µs back to back and 60–77 µs after a 0.9 ms sleep (issue #15). A per-task benchmark therefore reports both:

- ``hot``: the calls back to back;
- ``cold``: every timed call comes after a sleep of one loop period (``period_s``, 1 ms at 1 kHz), as in the
  daemons, where each task runs once per tick after the scheduler's sleep.

What must hold: :func:`hot_cold` times each function with ``perf_counter_ns`` around the call only (the sleep
is outside the timed span), alternates the functions call by call (and reverses the order every round, so no
function always follows the sleep's wake-up directly), runs with the collector off, and returns for each
function ``hot`` and ``cold`` statistics in µs and ``cold_over_hot`` (the ratio of the medians). It never
sleeps in the hot phase. Used by every per-task benchmark in ``benchmarks/`` (docs/benchmarks.md).
"""

from __future__ import annotations

import gc
import statistics
import time
from collections.abc import Callable, Mapping
from typing import Any

#: One loop period at the daemons' base rate (1 kHz): the sleep before each cold call.
LOOP_PERIOD_S = 1e-3


def per_call_us(
    fns: Mapping[str, Callable[[], object]],
    calls: int,
    sleep_s: float,
    clock: Callable[[], int] = time.perf_counter_ns,
    before_round: Callable[[], object] | None = None,
) -> dict[str, list[float]]:
    """Per-call times (µs) of each function, interleaved call by call, each call after ``sleep_s`` if > 0;
    ``before_round`` (untimed) runs before each round of one call per function (e.g. a new input for all)."""
    out: dict[str, list[float]] = {k: [] for k in fns}
    items = list(fns.items())
    enabled = gc.isenabled()
    gc.disable()
    try:
        for i in range(calls):
            if before_round is not None:
                before_round()
            for key, fn in items if i % 2 == 0 else items[::-1]:
                if sleep_s > 0:
                    time.sleep(sleep_s)
                t0 = clock()
                fn()
                out[key].append((clock() - t0) / 1e3)
    finally:
        if enabled:
            gc.enable()
    return out


def stats_us(values: list[float]) -> dict[str, float]:
    """p50, p99, mean and max of per-call times (µs); empty input gives NaNs."""
    if not values:
        nan = float("nan")
        return {"n": 0, "p50": nan, "p99": nan, "mean": nan, "max": nan}
    s = sorted(values)
    return {
        "n": len(s),
        "p50": statistics.median(s),
        "p99": s[min(len(s) - 1, int(0.99 * len(s)))],
        "mean": statistics.fmean(s),
        "max": s[-1],
    }


def hot_cold(
    fns: Mapping[str, Callable[[], object]] | Callable[[], object],
    *,
    hot_calls: int = 2000,
    cold_calls: int = 200,
    period_s: float = LOOP_PERIOD_S,
    warmup: int = 50,
) -> dict[str, dict[str, Any]]:
    """Hot and cold figures of each function (a single callable is named ``"call"``)."""
    if callable(fns):
        fns = {"call": fns}
    if hot_calls < 1 or cold_calls < 1 or period_s <= 0:
        raise ValueError("hot_calls and cold_calls must be at least 1 and period_s positive")
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    hot = per_call_us(fns, hot_calls, 0.0)
    cold = per_call_us(fns, cold_calls, period_s)
    out: dict[str, dict[str, Any]] = {}
    for key in fns:
        h, c = stats_us(hot[key]), stats_us(cold[key])
        ratio = c["p50"] / h["p50"] if h["p50"] > 0 else None
        out[key] = {"hot_us": h, "cold_us": c, "cold_over_hot": ratio, "period_s": period_s}
    return out


def line(label: str, r: Mapping[str, Any]) -> str:
    """One printed line: ``label  hot p50/p99  cold p50/p99  ×ratio``."""
    h, c = r["hot_us"], r["cold_us"]
    ratio, period_ms = r["cold_over_hot"], r.get("period_s", LOOP_PERIOD_S) * 1e3
    return (
        f"{label:<34} hot p50 {h['p50']:8.2f} p99 {h['p99']:8.2f} µs | cold (after {period_ms:g} ms) "
        f"p50 {c['p50']:8.2f} p99 {c['p99']:8.2f} µs | cold/hot {'-' if ratio is None else format(ratio, '.1f')}×"
    )


def report(title: str, results: Mapping[str, Mapping[str, Any]]) -> str:
    """Lines for a benchmark's output: a title and one :func:`line` per function."""
    return "\n".join([title, *(line(k, v) for k, v in results.items())])
