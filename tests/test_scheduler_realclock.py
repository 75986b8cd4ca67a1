"""One smoke test of the scheduler on the real clock, with generous bounds (timing targets live in benchmarks/)."""
from __future__ import annotations

from teleimpedance.runtime.bench import run_scheduler_bench
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.scheduler import Scheduler


def test_real_clock_keeps_the_grid_and_rate_groups():
    sched = Scheduler(1000, RealClock())
    counts = {"fast": 0, "slow": 0}

    def fast(now_ns, period_s):
        counts["fast"] += 1

    def slow(now_ns, period_s):
        counts["slow"] += 1

    sched.add_task(fast, name="fast")
    sched.add_task(slow, rate_hz=100, name="slow")
    sched.run(duration_s=0.5)
    c = sched.counters
    assert c.ticks + c.skipped_periods == 500
    assert counts["fast"] == c.ticks
    assert 45 <= counts["slow"] <= 50
    # the figure is (last wake − first wake − nominal) / nominal: a late first or last wake-up on a loaded
    # machine shows as up to 10 ms here; a relative-sleep loop gains ~60 µs per tick, about +60 000 ppm
    assert abs(sched.drift_ppm()) < 20_000
    snap = sched.snapshot()
    assert snap["tick"]["lateness_us"]["p50"] < 2000


def test_bench_scheduler_reports_the_issue_fields():
    r = run_scheduler_bench(1000, 0.2, 50)
    for key in ("hz", "cycles", "lateness_us", "overruns", "drift_ppm", "rt"):
        assert key in r
    assert set(r["lateness_us"]) >= {"p50", "p99", "p999", "max"}
    assert r["cycles"] + r["skipped_periods"] >= 195
    assert "SCHED_FIFO" in r["rt"] and "applied" in r["rt"]["SCHED_FIFO"]
