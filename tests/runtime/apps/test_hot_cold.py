"""The shared hot/cold measurement: the sleep is never timed, calls alternate, the ratio is of the medians."""

from __future__ import annotations

import time

import pytest

from teleimpedance.runtime.apps.hot_cold import hot_cold, line, per_call_us, stats_us


class FakeClock:
    """A clock only the measured functions advance: what a call costs is exactly what it adds."""

    def __init__(self) -> None:
        self.ns = 0

    def __call__(self) -> int:
        return self.ns


def test_per_call_times_only_the_call_and_alternates_the_order_every_round():
    clock, order = FakeClock(), []

    def cost(name: str, ns: int):
        def fn() -> None:
            order.append(name)
            clock.ns += ns

        return fn

    t0 = time.monotonic()
    out = per_call_us({"a": cost("a", 5000), "b": cost("b", 12000)}, 3, 0.002, clock=clock)
    slept = time.monotonic() - t0
    assert out == {"a": [5.0, 5.0, 5.0], "b": [12.0, 12.0, 12.0]}  # the 2 ms sleeps are not in the figures
    assert order == ["a", "b", "b", "a", "a", "b"]  # neither always follows the wake-up directly
    assert slept >= 6 * 0.002  # but they happened: one before every call


def test_stats_and_the_ratio_of_medians():
    s = stats_us([float(x) for x in range(1, 101)])
    assert (s["n"], s["p50"], s["p99"], s["max"], s["mean"]) == (100, 50.5, 100.0, 100.0, 50.5)
    assert stats_us([])["n"] == 0
    # a function that costs more right after a sleep (a cold cache, in the real case) shows it in the ratio
    state = {"last": time.monotonic()}

    def slower_after_a_pause() -> None:
        now = time.monotonic()
        if now - state["last"] > 0.0005:
            end = time.perf_counter() + 0.0002  # 200 µs cold
        else:
            end = time.perf_counter() + 0.00002  # 20 µs hot
        while time.perf_counter() < end:
            pass
        state["last"] = time.monotonic()

    r = hot_cold(slower_after_a_pause, hot_calls=50, cold_calls=20, period_s=0.001, warmup=2)["call"]
    assert r["hot_us"]["n"] == 50 and r["cold_us"]["n"] == 20 and r["period_s"] == 0.001
    assert r["cold_us"]["p50"] >= 200.0 > r["hot_us"]["p50"] >= 20.0
    assert r["cold_over_hot"] == pytest.approx(r["cold_us"]["p50"] / r["hot_us"]["p50"])
    assert "cold (after 1 ms)" in line("x", r) and "cold/hot" in line("x", r)


@pytest.mark.parametrize("kw", [{"hot_calls": 0}, {"cold_calls": 0}, {"period_s": 0.0}])
def test_bad_arguments_are_refused(kw):
    with pytest.raises(ValueError):
        hot_cold(lambda: None, **kw)
