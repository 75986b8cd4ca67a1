"""Phase alignment: move a follower's tick grid so that commands arrive a little before its ticks.

Master and follower tick on grids of the same period with a phase fixed per run, so a command waits in the
ring for anything up to a whole period before the follower's next tick takes it (issue #15: the one-way p50
swung 0.4–1.5 ms between runs). :class:`PhaseAligner` moves the follower's grid (the scheduler's
:meth:`~teleimpedance.runtime.scheduler.Scheduler.shift_grid`) until the tick comes just after the arrivals.

What it measures. The arrival time of a command cannot be seen from the loop (the ring is polled on the tick;
only a callback in zenoh's thread could stamp it), and the clock offset of a ping exchange is biased by the
same wait (a ping also sits in the ring until a tick, so θ is off by half the difference of the two sides'
waits, which itself moves with the grid). What *can* be seen is, per command, ``v = (deadline − grid offset)
− send_ns``: the tick that took it against the sender's own stamp, on the grid as it was before any shift.
Commands that made the first tick after they arrived form one tight cluster of ``v`` (its width is the
sender's jitter, not the transit's); a command that arrived just after a tick is taken one period later and
lands one period above the cluster. So each command is *caught* (within half a period of the cluster's
lower quartile) or *missed* (one period above it); anything else is an *outlier* (counted, ignored). The
offset between the clocks is a constant in ``v``, so it needs no clock offset at all; clock drift moves the
cluster slowly and the reference follows it (recomputed every :attr:`window` / 4 commands).

What it does (a quantile tracker): each caught command moves the grid earlier by ``(1 − quantile) · step``,
each missed one later by ``quantile · step``, so the grid settles where a fraction ``1 − quantile`` of the
commands misses its tick, i.e. at the ``quantile`` of arrival times: a command waits a fraction of a tick, the
late tail one tick more. Until the first miss the grid moves earlier by :attr:`search_ns` per command (it
starts up to a period away). Each tick applies at most ``max_slew_ns`` of what has been asked.

What must hold:
- A shift never exceeds ``max_slew_ns`` per tick (and the scheduler's own bound); the grid moves only with at
  least ``min_samples`` commands in the window.
- It holds still (counted in :attr:`holds`, nothing asked) while ``hold`` is given (a safety action pending,
  the follower not active), while the stream is missing (no command for ``stale_ns``: the window is then
  cleared, a returning master may have another phase), while the cluster is wider than ``max_spread_ns`` or
  more than half the window missed (no phase to follow).
- Commands taken on the first tick after skipped ticks (an overrun) say nothing about the phase: ignored.
- Per command: a few integer operations; every ``window / 4`` commands one sort of the window.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Protocol


class Grid(Protocol):
    """What the aligner needs of a scheduler: the running tick's deadline, the grid's offset, a bounded shift."""

    period_ns: int
    tick_deadline_ns: int

    @property
    def grid_offset_ns(self) -> int: ...

    def shift_grid(self, delta_ns: int) -> int: ...


@dataclass
class AlignerCounters:
    commands: int = 0  # commands offered
    caught: int = 0  # taken on the first tick after their arrival (in the cluster)
    missed: int = 0  # taken one tick later
    outliers: int = 0  # neither (a sender's step, a stall): ignored
    after_skip: int = 0  # taken on the first tick after skipped ticks: ignored
    shifts: int = 0  # ticks that moved the grid
    shift_ns: int = 0  # the sum of those moves (signed)
    holds: int = 0  # ticks with a move pending that held still (hold given, stream missing, no clear phase)
    resets: int = 0  # windows cleared after the stream went missing


class PhaseAligner:
    """Aligns ``grid``'s ticks to the arrivals of a command stream (module docstring)."""

    def __init__(
        self,
        grid: Grid,
        *,
        quantile: float = 0.98,
        step_ns: int | None = None,
        search_ns: int | None = None,
        max_slew_ns: int | None = None,
        window: int = 64,
        min_samples: int = 16,
        stale_ns: int = 100_000_000,
        max_spread_ns: int | None = None,
    ) -> None:
        period = grid.period_ns
        if not 0.5 <= quantile < 1:
            raise ValueError(f"quantile must be in [0.5, 1), got {quantile}")
        if window < 4 or not 1 <= min_samples <= window:
            raise ValueError(f"need window >= 4 and 1 <= min_samples <= window, got {window}, {min_samples}")
        self.grid = grid
        self.period_ns = period
        self.quantile = quantile
        self.step_ns = period // 40 if step_ns is None else int(step_ns)
        self.search_ns = period // 100 if search_ns is None else int(search_ns)
        self.max_slew_ns = period // 40 if max_slew_ns is None else int(max_slew_ns)
        if not 0 < self.max_slew_ns <= period // 4:
            raise ValueError(f"max_slew_ns must be in (0, period / 4], got {self.max_slew_ns}")
        self.window = window
        self.min_samples = min_samples
        self.stale_ns = stale_ns
        self.max_spread_ns = period // 4 if max_spread_ns is None else int(max_spread_ns)
        self.counters = AlignerCounters()
        self._v: deque[int] = deque(maxlen=window)
        self._missed: deque[bool] = deque(maxlen=window)
        self._n_missed = 0  # the Trues in _missed
        self._ref: int | None = None  # lower quartile of the window's v
        self._spread = 0
        self._since_ref = 0
        self._searching = True
        self._pending = 0.0  # ns the grid still has to move (positive: later)
        self._prev_deadline: int | None = None
        self._last_command_deadline: int | None = None

    @property
    def pending_ns(self) -> float:
        return self._pending

    @property
    def searching(self) -> bool:
        """Whether no command has missed its tick yet (the grid moves earlier faster until one does)."""
        return self._searching

    def on_command(self, send_ns: int) -> None:
        """A command with header stamp ``send_ns`` (sender's clock) was taken on the running tick."""
        c = self.counters
        c.commands += 1
        grid, period = self.grid, self.period_ns
        deadline = grid.tick_deadline_ns
        self._last_command_deadline = deadline
        prev = self._prev_deadline
        if prev is not None and deadline - prev > period + period // 2:
            c.after_skip += 1
            return
        v = deadline - grid.grid_offset_ns - send_ns
        self._v.append(v)
        self._since_ref += 1
        if self._ref is None or self._since_ref >= self.window // 4:
            self._update_ref()
        ref = self._ref
        if ref is None or len(self._v) < self.min_samples:
            return
        d = v - ref
        half = period // 2
        if -half <= d <= half:
            c.caught += 1
            self._note(False)
            self._pending -= self.search_ns if self._searching else (1 - self.quantile) * self.step_ns
        elif half < d <= period + half:
            c.missed += 1
            self._note(True)
            self._searching = False
            self._pending += self.quantile * self.step_ns
        else:
            c.outliers += 1

    def _note(self, missed: bool) -> None:
        m = self._missed
        if len(m) == m.maxlen:
            self._n_missed -= m[0]
        m.append(missed)
        self._n_missed += missed

    def _update_ref(self) -> None:
        ordered = sorted(self._v)
        n = len(ordered)
        self._ref = ordered[n // 4]
        self._spread = ordered[(3 * n) // 4] - ordered[n // 4]
        self._since_ref = 0

    def on_tick(self, hold: bool = False) -> int:
        """Once per tick after the tick's commands: ask the grid for at most ``max_slew_ns``; returns the move
        the grid accepted (ns, positive: later)."""
        grid, c = self.grid, self.counters
        deadline = grid.tick_deadline_ns
        self._prev_deadline = deadline
        last = self._last_command_deadline
        if last is not None and deadline - last > self.stale_ns:  # the stream went missing: start over
            self._v.clear()
            self._missed.clear()
            self._n_missed = 0
            self._ref = None
            self._pending = 0.0
            self._searching = True
            self._last_command_deadline = None
            c.resets += 1
            return 0
        want = int(self._pending)
        if not want:
            return 0
        incoherent = self._spread > self.max_spread_ns or 2 * self._n_missed > len(self._missed)
        if hold or last is None or len(self._v) < self.min_samples or incoherent:
            c.holds += 1
            return 0
        step = max(-self.max_slew_ns, min(self.max_slew_ns, want))
        got = grid.shift_grid(step)
        self._pending -= got
        if got:
            c.shifts += 1
            c.shift_ns += got
        return got

    def snapshot(self) -> dict[str, int | float | bool]:
        """The counters, the window's spread and what is still pending (for a status)."""
        c = self.counters
        return {
            "commands": c.commands,
            "caught": c.caught,
            "missed": c.missed,
            "outliers": c.outliers,
            "after_skip": c.after_skip,
            "shifts": c.shifts,
            "shift_us": c.shift_ns * 1e-3,
            "holds": c.holds,
            "resets": c.resets,
            "searching": self._searching,
            "spread_us": self._spread * 1e-3,
            "pending_us": self._pending * 1e-3,
        }
