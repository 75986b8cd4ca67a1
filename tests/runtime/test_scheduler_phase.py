"""Scheduler phases and grid shifts on the virtual clock: which ticks each task runs on, where deadlines go."""

from __future__ import annotations

import pytest

from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.scheduler import Scheduler

MS = 1_000_000


def ticks_of(log, name):
    return [k for n, k in log if n == name]


def test_a_task_with_phase_p_runs_on_the_ticks_whose_index_mod_d_is_p():
    clock = VirtualClock()
    s = Scheduler(1000, clock)
    log = []
    for name, rate, phase in (("fast", None, 0), ("state", 200, 0), ("feedback", 100, 3), ("ping", 10, 7)):
        s.add_task(lambda now, p, name=name: log.append((name, s.tick_index)), rate, name=name, phase=phase)
    s.run(cycles=250)
    assert ticks_of(log, "fast") == list(range(250))
    assert ticks_of(log, "state") == list(range(0, 250, 5))
    assert ticks_of(log, "feedback") == list(range(3, 250, 10))
    assert ticks_of(log, "ping") == [7, 107, 207]
    # the order within a tick is the order added, whatever the phases
    assert [n for n, k in log if k == 3] == ["fast", "feedback"]
    assert [n for n, k in log if k == 207] == ["fast", "ping"]


def test_the_first_run_of_a_phased_task_gets_its_nominal_period_and_no_lateness():
    clock = VirtualClock()
    s = Scheduler(1000, clock)
    got = []
    s.add_task(lambda now, p: got.append((now, p)), 100, name="feedback", phase=4)
    s.run(cycles=30)
    assert [t for t, _ in got] == [4 * MS, 14 * MS, 24 * MS]
    assert [p for _, p in got] == pytest.approx([0.01, 0.01, 0.01])
    assert s.task_timings[0].lateness.max == 0


@pytest.mark.parametrize("phase", [-1, 5, 7, 1.5, True])
def test_a_phase_outside_zero_to_the_divisor_is_refused(phase):
    s = Scheduler(1000, VirtualClock())
    with pytest.raises(ValueError, match=r"phase .* \[0, 5\)"):
        s.add_task(lambda now, p: None, 200, name="state", phase=phase)


def test_after_an_overrun_a_phased_task_returns_to_its_own_slots():
    clock = VirtualClock()
    s = Scheduler(1000, clock)
    ran = []

    def fast(now, p):
        if s.tick_index == 11:
            clock.advance(3 * MS + MS // 2)  # ends at 14.5 ms: ticks 12, 13, 14 are skipped

    s.add_task(fast, name="fast")
    s.add_task(lambda now, p: ran.append(s.tick_index), 200, name="state", phase=2)
    s.run(cycles=20)
    # slot 12 passed while the loop was held: the task runs on the next executed tick, then on its phase again
    assert ran == [2, 7, 15, 17, 22]
    assert s.task_timings[1].skipped == 0
    assert s.counters.skipped_periods == 3


def test_shift_grid_moves_the_next_deadline_and_every_one_after_it():
    clock = VirtualClock()
    s = Scheduler(1000, clock)
    wakes = []

    def task(now, p):
        wakes.append(now)
        if s.tick_index == 3:
            assert s.shift_grid(40_000) == 40_000
        if s.tick_index == 6:
            assert s.shift_grid(-10_000) == -10_000

    s.add_task(task, name="t")
    s.run(cycles=10)
    assert wakes == [0, MS, 2 * MS, 3 * MS] + [k * MS + 40_000 for k in (4, 5, 6)] + [
        k * MS + 30_000 for k in (7, 8, 9)
    ]
    assert s.counters.grid_shifts == 2
    assert s.grid_offset_ns == 30_000
    assert s.tick_timing.lateness.max == 0  # lateness is against the shifted deadlines
    assert s.counters.overruns == 0


def test_shift_requests_of_one_tick_add_up_and_are_cut_to_the_bound():
    clock = VirtualClock()
    s = Scheduler(1000, clock)  # max_grid_step_ns: period / 20 = 50 µs
    accepted = []

    def task(now, p):
        if s.tick_index == 0:
            accepted.extend([s.shift_grid(30_000), s.shift_grid(30_000), s.shift_grid(30_000)])
        if s.tick_index == 2:
            accepted.append(s.shift_grid(-999_000))

    s.add_task(task, name="t")
    s.run(cycles=4)
    assert accepted == [30_000, 20_000, 0, -50_000]
    assert s.counters.grid_shift_clamped == 3
    assert s.grid_offset_ns == 0
    assert s.counters.grid_shifts == 2


def test_an_earlier_deadline_never_lands_before_the_end_of_the_tick():
    clock = VirtualClock()
    s = Scheduler(1000, clock, max_grid_step_ns=400_000)
    wakes = []

    def task(now, p):
        wakes.append(now)
        if s.tick_index == 1:
            clock.advance(900_000)  # work ends at 1.9 ms
            s.shift_grid(-300_000)  # would put the next deadline at 1.7 ms, already past

    s.add_task(task, name="t")
    s.run(cycles=4)
    assert wakes[2] == 1_900_001  # as early as still ahead of the tick's end
    assert s.counters.overruns == 0
    assert s.counters.grid_shift_clamped == 1
    assert s.grid_offset_ns == -99_999


def test_a_grid_step_bound_of_a_period_or_more_is_refused():
    with pytest.raises(ValueError, match="max_grid_step_ns"):
        Scheduler(1000, VirtualClock(), max_grid_step_ns=1_000_000)
