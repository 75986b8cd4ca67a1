"""Phase alignment on a virtual clock: a synthetic master stream (its own grid, transit with jitter, outliers,
drift, gaps) polled by a follower loop whose grid the aligner moves."""

from __future__ import annotations

import itertools
import random
from dataclasses import dataclass, field

import pytest

from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.phase_align import PhaseAligner
from teleimpedance.runtime.scheduler import Scheduler

US, MS = 1_000, 1_000_000


@dataclass
class Stream:
    """Commands every ``every_ms`` of a master grid at ``phase_ns`` (follower clock), sent ``work_ns`` into the
    master's tick, on a master clock ``offset_ns`` ahead and ``drift_ppm`` fast; each arrives after a transit."""

    phase_ns: int
    every_ms: int = 5
    work_ns: int = 150 * US
    transit_ns: int = 120 * US
    jitter_ns: int = 30 * US
    outlier_rate: float = 0.0
    offset_ns: int = 7_777_777_777_777
    drift_ppm: float = 0.0
    gaps: list[tuple[int, int]] = field(default_factory=list)  # [start, end) follower-clock ns with no commands
    seed: int = 1

    def commands(self, until_ns: int):
        rng = random.Random(self.seed)
        period = self.every_ms * MS * (1 + self.drift_ppm * 1e-6)
        out = []
        k = 0
        while True:
            send = round(self.phase_ns + k * period + self.work_ns + rng.uniform(0, 20 * US))
            k += 1
            if send > until_ns:
                return out
            if any(a <= send < b for a, b in self.gaps):
                continue
            transit = self.transit_ns + rng.uniform(-self.jitter_ns, self.jitter_ns)
            if rng.random() < self.outlier_rate:
                transit += 5 * MS
            master_clock = round(send * (1 + self.drift_ppm * 1e-6)) + self.offset_ns
            out.append((round(send + transit), send, master_clock))


def run(stream: Stream, seconds: float, *, align: bool = True, hold=lambda now: False, **kw):
    clock = VirtualClock()
    sched = Scheduler(1000, clock, gc_policy="normal")
    aligner = PhaseAligner(sched, **kw)
    pending = sorted(stream.commands(round(seconds * 1e9)))
    taken = []  # (tick time, arrival, send on the follower clock)
    offsets = []  # the grid offset after each tick
    i = 0

    def link(now, period_s):
        nonlocal i
        while i < len(pending) and pending[i][0] <= now:
            arrival, send, master_clock = pending[i]
            taken.append((now, arrival, send))
            aligner.on_command(master_clock)
            i += 1
        if align:
            aligner.on_tick(hold(now))

    sched.add_task(link, name="link")
    sched.add_hook(lambda now: offsets.append(sched.grid_offset_ns))
    sched.run(duration_s=seconds)
    return aligner, sched, taken, offsets


def waits_after(taken, t0_ns):
    """Each command's wait in the ring (tick − arrival), for commands taken after ``t0_ns``."""
    return sorted(t - a for t, a, _ in taken if t >= t0_ns)


def pct(xs, q):
    return xs[min(len(xs) - 1, int(q / 100 * len(xs)))]


def test_without_alignment_a_command_waits_what_the_fixed_phase_dictates():
    # the follower's ticks come 50 µs before the arrivals: every command waits ~950 µs
    stream = Stream(phase_ns=-220 * US)
    _, _, taken, _ = run(stream, 2.0, align=False)
    w = waits_after(taken, 0)
    assert 900 * US < pct(w, 50) < 1000 * US


@pytest.mark.parametrize("phase_us", [-220, 0, 310, 640])
def test_a_fixed_phase_is_found_and_commands_wait_a_fraction_of_a_tick(phase_us):
    aligner, _sched, taken, offsets = run(Stream(phase_ns=phase_us * US), 8.0)
    w = waits_after(taken, 4 * 10**9)
    assert pct(w, 50) < 80 * US, pct(w, 50)
    late = sum(x > 500 * US for x in w) / len(w)
    assert late < 0.06  # the quantile tracker lets about 2 % wait one tick more
    assert not aligner.searching and aligner.counters.missed > 0
    steps = [b - a for a, b in itertools.pairwise(offsets)]
    assert max(abs(s) for s in steps) <= aligner.max_slew_ns  # never a jump


def test_drifting_clocks_are_followed():
    # a master clock 200 ppm fast: its phase walks 200 µs per second across the follower's grid
    stream = Stream(phase_ns=100 * US, drift_ppm=200.0)
    _aligner, _, taken, offsets = run(stream, 10.0)
    w = waits_after(taken, 4 * 10**9)
    assert pct(w, 50) < 100 * US, pct(w, 50)
    assert sum(x > 500 * US for x in w) / len(w) < 0.08
    assert abs(offsets[-1] - offsets[4000]) > 1 * MS  # it kept moving with the stream


def test_jitter_and_outliers_are_counted_and_do_not_move_the_phase_much():
    stream = Stream(phase_ns=400 * US, jitter_ns=80 * US, outlier_rate=0.02)
    aligner, _, taken, _ = run(stream, 8.0)
    w = waits_after(taken, 4 * 10**9)
    assert pct(w, 50) < 150 * US, pct(w, 50)
    assert aligner.counters.outliers > 0
    assert aligner.counters.outliers <= aligner.counters.commands * 0.04


def test_a_missing_stream_holds_the_grid_still_and_starts_over_when_it_returns():
    stream = Stream(phase_ns=300 * US, gaps=[(4 * 10**9, 6 * 10**9)])
    aligner, _, taken, offsets = run(stream, 10.0)
    # from 100 ms after the last command until the stream is back the grid does not move
    assert offsets[4200] == offsets[5990]
    assert aligner.counters.resets == 1
    w = waits_after(taken, 8 * 10**9)
    assert pct(w, 50) < 80 * US


def test_no_shift_while_a_safety_action_is_pending():
    stream = Stream(phase_ns=0)
    aligner, sched, _, offsets = run(stream, 3.0, hold=lambda now: now < 2 * 10**9)
    assert offsets[1990] == 0  # held the whole time
    assert aligner.counters.holds > 0
    assert sched.grid_offset_ns != 0  # and moves once the hold is lifted


def test_bad_parameters_are_refused():
    sched = Scheduler(1000, VirtualClock())
    with pytest.raises(ValueError, match="quantile"):
        PhaseAligner(sched, quantile=1.0)
    with pytest.raises(ValueError, match="max_slew_ns"):
        PhaseAligner(sched, max_slew_ns=400 * US)
