"""Constant-memory timing statistics (ros2_control's statistics model plus a fixed histogram).

One :class:`TimingStat` keeps, for a stream of durations in integer nanoseconds:
- online count, sum, sum of squares, min and max (exact: Python ints do not overflow), hence mean and std;
- a fixed log-linear histogram (HdrHistogram's layout with 256 sub-buckets per power of two, so any value is
  placed in a bucket at most 1/256 ≈ 0.4 % wide, relative), from which p50/p99/p99.9 are read.

Recording costs a handful of integer operations and never allocates, so it can run on the control loop.
Reading (:meth:`TimingStat.snapshot`) copies the bucket list, which the GIL makes atomic with respect to the
loop's increments: another thread can read while the loop runs, without a lock and without stalling it.
Percentiles are the midpoint of the bucket holding the requested rank, clamped to [min, max], so their error
is at most half a bucket (≤ 0.2 %) and p100 is exactly the max.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SUB_BITS = 8
SUB_COUNT = 1 << SUB_BITS  # 256 sub-buckets per power of two
LINEAR_LIMIT = 2 * SUB_COUNT  # values below 512 ns get one bucket each
MAX_VALUE_NS = 1 << 40  # ~18 minutes; larger values land in the last bucket (max stays exact)
N_BUCKETS = ((MAX_VALUE_NS.bit_length() - SUB_BITS - 1) << SUB_BITS) + 2 * SUB_COUNT


def bucket_index(value_ns: int) -> int:
    """Bucket of a non-negative duration (values beyond :data:`MAX_VALUE_NS` go to the last bucket)."""
    if value_ns < LINEAR_LIMIT:
        return value_ns if value_ns > 0 else 0
    if value_ns >= MAX_VALUE_NS:
        return N_BUCKETS - 1
    shift = value_ns.bit_length() - SUB_BITS - 1
    return (shift << SUB_BITS) + (value_ns >> shift)


def bucket_bounds(index: int) -> tuple[int, int]:
    """``[low, high)`` in ns of bucket ``index``."""
    if index < LINEAR_LIMIT:
        return index, index + 1
    shift = (index >> SUB_BITS) - 1
    mantissa = index - (shift << SUB_BITS)
    return mantissa << shift, (mantissa + 1) << shift


@dataclass(frozen=True)
class StatSnapshot:
    """A consistent-enough copy of one :class:`TimingStat`, in ns (floats for derived values)."""

    count: int
    mean: float
    std: float
    min: int
    max: int
    p50: float
    p99: float
    p999: float
    negative: int

    def as_us(self) -> dict[str, float]:
        f = 1e-3
        return {
            "count": self.count, "mean": self.mean * f, "std": self.std * f, "min": self.min * f,
            "max": self.max * f, "p50": self.p50 * f, "p99": self.p99 * f, "p999": self.p999 * f,
        }


class TimingStat:
    """Durations of one thing (a task's execution time, a tick's lateness, ...)."""

    __slots__ = ("name", "count", "total", "total_sq", "min", "max", "negative", "buckets")

    def __init__(self, name: str = "") -> None:
        self.name = name
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self.total = 0
        self.total_sq = 0
        self.min = 0
        self.max = 0
        self.negative = 0  # values < 0 (recorded as 0): e.g. a wake-up before its deadline
        self.buckets = [0] * N_BUCKETS

    def record(self, value_ns: int) -> None:
        if value_ns < 0:
            self.negative += 1
            value_ns = 0
        if self.count:
            if value_ns < self.min:
                self.min = value_ns
            elif value_ns > self.max:
                self.max = value_ns
        else:
            self.min = self.max = value_ns
        self.count += 1
        self.total += value_ns
        self.total_sq += value_ns * value_ns
        if value_ns < LINEAR_LIMIT:
            self.buckets[value_ns] += 1
        elif value_ns >= MAX_VALUE_NS:
            self.buckets[-1] += 1
        else:
            shift = value_ns.bit_length() - SUB_BITS - 1
            self.buckets[(shift << SUB_BITS) + (value_ns >> shift)] += 1

    def snapshot(self) -> StatSnapshot:
        buckets = self.buckets[:]  # atomic under the GIL
        n, total, total_sq, lo, hi = self.count, self.total, self.total_sq, self.min, self.max
        n_hist = sum(buckets)  # the bucket copy may hold a sample or two fewer/more than the counters
        if n == 0 or n_hist == 0:
            return StatSnapshot(0, 0.0, 0.0, 0, 0, 0.0, 0.0, 0.0, self.negative)
        mean = total / n
        var = max(total_sq / n - mean * mean, 0.0)
        cum = np.cumsum(np.array(buckets, dtype=np.int64))
        p50, p99, p999 = (_percentile(cum, n_hist, q, lo, hi) for q in (0.50, 0.99, 0.999))
        return StatSnapshot(count=n, mean=mean, std=math.sqrt(var), min=lo, max=hi, p50=p50, p99=p99, p999=p999,
                            negative=self.negative)

    def histogram(self) -> list[tuple[int, int, int]]:
        """Non-empty buckets as ``(low_ns, high_ns, count)``, ascending (for plots and summaries)."""
        buckets = self.buckets[:]
        return [(*bucket_bounds(i), c) for i, c in enumerate(buckets) if c]

    def percentile(self, q: float) -> float:
        cum = np.cumsum(np.array(self.buckets[:], dtype=np.int64))
        return _percentile(cum, int(cum[-1]), q, self.min, self.max) if cum[-1] else 0.0


def _percentile(cum: np.ndarray, n: int, q: float, lo: int, hi: int) -> float:
    """Percentile ``q`` from the cumulative bucket counts ``cum``."""
    rank = max(1, math.ceil(q * n))
    i = int(np.searchsorted(cum, rank))  # first bucket whose cumulative count reaches rank
    if i >= len(cum):
        return float(hi)
    low, high = bucket_bounds(i)
    mid = low if high - low == 1 else (low + high - 1) / 2
    return float(min(max(mid, lo), hi))


class TaskTiming:
    """Everything measured for one task (or for the whole tick): execution, period, lateness, overruns."""

    __slots__ = ("name", "rate_hz", "execution", "period", "lateness", "overruns", "skipped", "runs")

    def __init__(self, name: str, rate_hz: float) -> None:
        self.name = name
        self.rate_hz = rate_hz
        self.execution = TimingStat(f"{name}.execution")
        self.period = TimingStat(f"{name}.period")
        self.lateness = TimingStat(f"{name}.lateness")
        self.overruns = 0  # runs whose execution exceeded the task's period budget
        self.skipped = 0  # due runs that were skipped because the loop fell behind
        self.runs = 0

    def snapshot(self) -> dict:
        return {
            "name": self.name,
            "rate_hz": self.rate_hz,
            "runs": self.runs,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "execution_us": self.execution.snapshot().as_us(),
            "period_us": self.period.snapshot().as_us(),
            "lateness_us": self.lateness.snapshot().as_us(),
        }
