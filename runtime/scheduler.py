"""Fixed-rate scheduler: absolute deadlines, integer-divisor rate groups, fixed order, measured periods.

How a run goes (one *tick* per base period):

1. Sleep until the tick's absolute deadline (``deadline = start + k·period``; never a relative sleep, so
   nothing accumulates). Record the wake-up lateness ``wake − deadline``.
2. If the wake-up is a whole period or more late (the OS held us), the missed ticks are skipped: they are
   counted in ``missed_deadlines``/``skipped_periods`` and the tick index jumps so rate groups stay on the
   time grid.
3. Run every task that is due, in the order they were added. A task added with ``rate_hz = base / d`` and
   ``phase = p`` (``0 <= p < d``) is due on the ticks whose index ``k`` has ``k % d == p``; it gets the tick's
   time and its *measured* period (time since its previous run). Phases let slow groups share no tick
   (:mod:`.rate_groups` assigns them); they never change the order of the tasks within a tick.
4. Run the hooks (``fn(now_ns)``) in order: the lockstep simulator step goes here, exactly once per tick.
5. Next deadline = previous + period + the grid shift requested during the tick (:meth:`Scheduler.shift_grid`:
   at most ``max_grid_step_ns`` either way per tick, and never so early that the deadline is already past). If
   the tick's work ended after that deadline (an overrun), whole periods are skipped until the next deadline
   lies in the future, and counted; an overrun never shifts the grid.

On a :class:`~teleimpedance.runtime.clock.VirtualClock`, sleeping jumps to the deadline, so the loop runs as
fast as the tasks allow and is deterministic (tests make a task "take time" with ``clock.advance``).

Stopping: ``cycles`` ticks, ``duration_s`` of clock time, :meth:`Scheduler.request_stop` (any thread or a
signal handler), or Ctrl-C. A task that raises stops the loop in order: every task's ``stop()`` runs, every
attached device that is active runs its safe action (``deactivate()``), and :class:`TaskFailed` is raised with
the cause; the statistics stay readable for the report.
"""

from __future__ import annotations

import gc
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, get_args

from .clock import RealClock, VirtualClock
from .task import FunctionTask, Task
from .timing import TaskTiming, TimingStat

GcPolicy = Literal["normal", "disabled", "slack"]
GC_POLICIES: tuple[GcPolicy, ...] = get_args(GcPolicy)


class SafeStoppable(Protocol):
    """What the scheduler needs of an attached device: its lifecycle state and its safe action."""

    @property
    def state(self) -> str: ...

    def deactivate(self) -> None: ...


class TaskFailed(RuntimeError):
    """A task raised inside the loop; ``task`` names it and ``__cause__`` is the original exception."""

    def __init__(self, task: str, exc: BaseException) -> None:
        super().__init__(f"task {task!r} raised {type(exc).__name__}: {exc}")
        self.task = task


@dataclass
class _Entry:
    task: Task
    divisor: int
    timing: TaskTiming
    phase: int = 0
    next_due: int = 0
    last_start: int | None = None


@dataclass
class LoopCounters:
    """Counters of the whole loop (read them off the loop thread at any time)."""

    ticks: int = 0  # executed ticks
    overruns: int = 0  # ticks whose work ended after the next deadline
    missed_deadlines: int = 0  # wake-ups a whole period or more late
    skipped_periods: int = 0  # base periods skipped by either of the above
    gc_collections: int = 0  # collections run in slack time
    gc_full_collections: int = 0  # of those, collections of generation 1 or 2 (cycles that outlived gen 0)
    gc_overruns: int = 0  # of the overruns, those a slack-time collection caused (it ran past the deadline)
    grid_shifts: int = 0  # ticks whose next deadline was moved by shift_grid
    grid_shift_ns: int = 0  # the sum of those moves (the grid's offset from start + k·period)
    grid_shift_clamped: int = 0  # requests cut to max_grid_step_ns, or so the next deadline stays ahead
    start_ns: int = 0
    first_wake_ns: int = 0
    last_wake_ns: int = 0
    last_wake_index: int = 0
    first_wake_index: int = 0
    # least-squares fit of wake-up lateness (ns) against the tick index: n, Σx, Σy, Σx², Σxy (exact ints)
    fit: list[int] = field(default_factory=lambda: [0, 0, 0, 0, 0])
    stop_reason: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


class Scheduler:
    """Run tasks at a base rate and integer-divisor rate groups on absolute deadlines."""

    def __init__(
        self,
        rate_hz: float,
        clock: RealClock | VirtualClock | None = None,
        *,
        gc_policy: GcPolicy = "slack",
        gc_slack_ns: int = 300_000,
        name: str = "loop",
        max_grid_step_ns: int | None = None,
    ) -> None:
        """``max_grid_step_ns``: the most :meth:`shift_grid` moves one deadline (default a twentieth of the
        period)."""
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        if gc_policy not in GC_POLICIES:  # anything else would silently run as "disabled"
            raise ValueError(f"gc_policy must be one of {GC_POLICIES}, got {gc_policy!r}")
        self.rate_hz = float(rate_hz)
        self.period_ns = round(1e9 / rate_hz)
        self.clock = clock if clock is not None else RealClock()
        self.gc_policy: GcPolicy = gc_policy
        self.gc_slack_ns = int(gc_slack_ns)
        self.name = name
        self.max_grid_step_ns = self.period_ns // 20 if max_grid_step_ns is None else int(max_grid_step_ns)
        if not 0 <= self.max_grid_step_ns < self.period_ns:
            raise ValueError(f"max_grid_step_ns must be in [0, period {self.period_ns} ns), got {max_grid_step_ns}")
        #: The running tick's base-period index and deadline (read by tasks, e.g. to count rate groups on the grid).
        self.tick_index = 0
        self.tick_deadline_ns = 0
        self._shift_ns = 0  # the shift requested during the running tick
        self._entries: list[_Entry] = []
        self._hooks: list[Callable[[int], None]] = []
        self._devices: list[SafeStoppable] = []
        self._stop = threading.Event()
        self.tick_timing = TaskTiming("tick", self.rate_hz)
        #: Per tick: the tick's execution time minus its tasks' execution times (the scheduler's own cost).
        self.overhead = TimingStat("overhead")
        self.counters = LoopCounters()
        self.running = False
        self._ran = False

    # ---------------------------------------------------------------- building
    def add_task(
        self,
        task: Task | Callable[[int, float], None],
        rate_hz: float | None = None,
        name: str | None = None,
        *,
        phase: int = 0,
    ) -> Task:
        """Add ``task`` to the end of the tick order, at ``rate_hz`` (an integer divisor ``d`` of the base rate),
        on the ticks ``k`` with ``k % d == phase`` (``0 <= phase < d``, else ``ValueError``).

        ``task`` is a :class:`Task` or a plain function ``fn(now_ns, period_s)`` (named ``name``, else after the
        function); anything else is a ``TypeError`` here, not a failure on the first tick.
        """
        if not isinstance(task, Task):
            if hasattr(task, "step") or not callable(task):
                raise TypeError(
                    f"a task has a name and step(now_ns, period_s), or is a function fn(now_ns, period_s); got {task!r}"
                )
            task = FunctionTask(name or getattr(task, "__name__", "task"), task)
        rate = self.rate_hz if rate_hz is None else float(rate_hz)
        divisor = self.rate_hz / rate
        if rate <= 0 or abs(divisor - round(divisor)) > 1e-9 or round(divisor) < 1:
            raise ValueError(
                f"task {task.name!r}: rate {rate:g} Hz is not the base rate {self.rate_hz:g} Hz divided by an integer"
            )
        d = round(divisor)
        if isinstance(phase, bool) or not isinstance(phase, int) or not 0 <= phase < d:
            raise ValueError(f"task {task.name!r}: phase {phase!r} is not an integer in [0, {d}) (its divisor {d})")
        if any(e.task.name == task.name for e in self._entries):
            raise ValueError(f"a task named {task.name!r} is already scheduled")
        self._entries.append(_Entry(task, d, TaskTiming(task.name, rate), phase, phase))
        return task

    def shift_grid(self, delta_ns: int) -> int:
        """Move the next deadline (and the whole grid after it) by ``delta_ns``; returns what was accepted.

        Requests of one tick add up; the total is cut to ``±max_grid_step_ns`` here (counted in
        ``grid_shift_clamped``) and, for an earlier deadline, again when the tick ends so the deadline stays
        ahead of the tick's end. Call it from the loop thread (a task): it is applied when the tick ends.
        """
        want = self._shift_ns + int(delta_ns)
        limit = self.max_grid_step_ns
        got = max(-limit, min(limit, want))
        if got != want:
            self.counters.grid_shift_clamped += 1
        accepted = got - self._shift_ns
        self._shift_ns = got
        return accepted

    @property
    def grid_offset_ns(self) -> int:
        """How far the grid has been moved from ``start + k·period`` so far."""
        return self.counters.grid_shift_ns

    def add_hook(self, fn: Callable[[int], None]) -> None:
        """Call ``fn(now_ns)`` once per tick after the tasks (e.g. advance a lockstep simulator)."""
        self._hooks.append(fn)

    def attach_devices(self, devices: Iterable[SafeStoppable]) -> None:
        """Devices whose safe action runs if a task fails."""
        self._devices.extend(devices)

    @property
    def tasks(self) -> list[Task]:
        return [e.task for e in self._entries]

    @property
    def task_timings(self) -> list[TaskTiming]:
        return [e.timing for e in self._entries]

    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask the loop to stop after the current tick. Safe from any thread or a signal handler."""
        if not self.counters.stop_reason:
            self.counters.stop_reason = reason
        self._stop.set()

    # ---------------------------------------------------------------- running
    def run(self, duration_s: float | None = None, cycles: int | None = None) -> LoopCounters:
        """Run until ``cycles`` ticks, ``duration_s`` of clock time, a stop request or Ctrl-C.

        A scheduler runs once: its grid, counters and statistics describe that run (a second call raises
        ``RuntimeError``; build a new scheduler).
        """
        if self._ran:
            raise RuntimeError(f"scheduler {self.name!r} has already run; create a new Scheduler for another run")
        self._ran = True
        clock = self.clock
        now = clock.now_ns
        exec_now = clock.exec_ns
        sleep_until = clock.sleep_until
        period = self.period_ns
        entries = self._entries
        hooks = self._hooks
        tick_t = self.tick_timing
        overhead = self.overhead
        c = self.counters
        stop = self._stop
        gc_slack = self.gc_policy == "slack" and not getattr(clock, "virtual", False)
        gc_thresholds = gc.get_threshold()
        fit = c.fit

        for e in entries:
            start = getattr(e.task, "start", None)
            if start is not None:
                start(now())
        self._stop.clear()
        gc_was_enabled = gc.isenabled()
        if self.gc_policy != "normal":
            gc.collect()
            gc.freeze()
            gc.disable()

        start_ns = now()
        c.start_ns = start_ns
        end_ns = None if duration_s is None else start_ns + round(duration_s * 1e9)
        deadline = start_ns
        grid0 = start_ns  # start_ns + every grid shift so far: deadline = grid0 + index·period
        index = 0  # base-period index of the current deadline
        last_wake = None
        self.running = True
        failure: TaskFailed | None = None
        t_tick = None
        work = 0
        try:
            while not stop.is_set():
                if t_tick is not None:  # the previous tick, up to here: all of the loop's work but the sleep
                    spent = exec_now() - t_tick
                    tick_t.execution.record(spent)
                    overhead.record(spent - work)
                sleep_until(deadline)
                wake = now()
                t_tick = exec_now()
                work = 0
                late = wake - deadline
                tick_t.lateness.record(late)
                if late >= period:  # the OS held us for whole periods: skip them, keep the grid
                    k = late // period
                    c.missed_deadlines += 1
                    c.skipped_periods += k
                    index += k
                    deadline += k * period
                if last_wake is not None:
                    tick_t.period.record(wake - last_wake)
                else:
                    c.first_wake_ns = wake
                    c.first_wake_index = index
                last_wake = wake
                late = wake - deadline  # after a skip, lateness against this tick's own deadline
                self.tick_index = index
                self.tick_deadline_ns = deadline
                fit[0] += 1
                fit[1] += index
                fit[2] += late
                fit[3] += index * index
                fit[4] += index * late

                for e in entries:
                    if index < e.next_due:
                        continue
                    timing = e.timing
                    if e.last_start is None:
                        period_s = e.divisor * period * 1e-9
                    else:
                        d = wake - e.last_start
                        timing.period.record(d)
                        period_s = d * 1e-9
                    e.last_start = wake
                    timing.lateness.record(wake - (grid0 + e.next_due * period))
                    t0 = exec_now()
                    try:
                        e.task.step(wake, period_s)
                    except BaseException as exc:
                        if isinstance(exc, KeyboardInterrupt):
                            raise
                        failure = TaskFailed(e.task.name, exc)
                        failure.__cause__ = exc
                        raise failure from exc
                    dt = exec_now() - t0
                    work += dt
                    timing.execution.record(dt)
                    timing.runs += 1
                    budget = e.divisor * period
                    if dt > budget:
                        timing.overruns += 1
                    nxt = e.next_due + e.divisor
                    if nxt <= index:  # we fell behind this task's grid: skip to its next slot after now
                        missed = (index - nxt) // e.divisor + 1
                        timing.skipped += missed
                        nxt += missed * e.divisor
                    e.next_due = nxt

                for hook in hooks:
                    try:
                        hook(wake)
                    except BaseException as exc:
                        if isinstance(exc, KeyboardInterrupt):
                            raise
                        failure = TaskFailed(f"hook {getattr(hook, '__qualname__', repr(hook))}", exc)
                        raise failure from exc

                end = now()
                tick_t.runs += 1
                c.ticks += 1
                c.last_wake_ns = wake
                c.last_wake_index = index
                deadline += period
                index += 1
                shift = self._shift_ns
                if shift:
                    self._shift_ns = 0
                    if shift < 0 and deadline + shift <= end:  # never into the past: as early as still ahead
                        shift = min(0, end + 1 - deadline)
                        c.grid_shift_clamped += 1
                    if shift:
                        deadline += shift
                        grid0 += shift
                        c.grid_shifts += 1
                        c.grid_shift_ns += shift
                if end >= deadline:  # overrun: skip whole periods, never shift the grid
                    k = (end - deadline) // period + 1
                    c.overruns += 1
                    tick_t.overruns += 1
                    c.skipped_periods += k
                    index += k
                    deadline += k * period
                elif gc_slack and deadline - end > self.gc_slack_ns:
                    counts = gc.get_count()
                    if counts[0] > gc_thresholds[0]:
                        # the oldest generation due, as the automatic collector would pick it: cycles that
                        # survive a gen-0 collection are still collected later (after gc.freeze() the
                        # generations hold only what the loop allocated, so this stays short)
                        gen = 2 if counts[2] >= gc_thresholds[2] else 1 if counts[1] >= gc_thresholds[1] else 0
                        gc.collect(gen)
                        c.gc_collections += 1
                        c.gc_full_collections += gen > 0
                        after = now()
                        if after >= deadline:  # the collection itself overran: counted like any overrun
                            k = (after - deadline) // period + 1
                            c.overruns += 1
                            c.gc_overruns += 1
                            tick_t.overruns += 1
                            c.skipped_periods += k
                            index += k
                            deadline += k * period

                if cycles is not None and c.ticks >= cycles:
                    self.request_stop(f"{cycles} cycles done")
                elif end_ns is not None and deadline >= end_ns:
                    self.request_stop(f"{duration_s:g} s done")
            if t_tick is not None:
                spent = exec_now() - t_tick
                tick_t.execution.record(spent)
                overhead.record(spent - work)
        except KeyboardInterrupt:
            self.request_stop("interrupted (Ctrl-C)")
        except TaskFailed as exc:
            self.request_stop(str(exc))
            failure = exc
        finally:
            self.running = False
            if self.gc_policy != "normal":
                gc.unfreeze()
                if gc_was_enabled:
                    gc.enable()
            self._finish(failure)
        if failure is not None:
            raise failure
        return c

    def _finish(self, failure: TaskFailed | None) -> None:
        for e in self._entries:
            stop = getattr(e.task, "stop", None)
            if stop is not None:
                try:
                    stop()
                except Exception as exc:  # stopping must reach every task and device
                    self.counters.extra.setdefault("stop_errors", []).append(f"{e.task.name}: {exc!r}")
        if failure is not None:
            for dev in self._devices:
                if getattr(dev, "state", None) == "active":
                    try:
                        dev.deactivate()
                    except Exception as exc:
                        self.counters.extra.setdefault("stop_errors", []).append(f"{dev!r}: {exc!r}")

    # ---------------------------------------------------------------- reading
    def drift_ppm(self) -> float:
        """Schedule drift in ppm: the least-squares slope of wake-up lateness against the tick index, over the
        period.

        A loop on absolute deadlines has a flat lateness (0 ppm however late it wakes, and one late first or last
        wake-up barely moves the fit); a relative-sleep loop's lateness grows by its overshoot every tick (e.g.
        60 µs per 1 ms tick is +60 000 ppm). 0 with fewer than two ticks.
        """
        n, sx, sy, sxx, sxy = self.counters.fit
        den = n * sxx - sx * sx
        if n < 2 or den == 0:
            return 0.0
        return (n * sxy - sx * sy) / den / self.period_ns * 1e6

    def snapshot(self) -> dict[str, Any]:
        """Everything measured so far, as plain data (µs for durations). Safe to call from another thread."""
        c = self.counters
        return {
            "name": self.name,
            "rate_hz": self.rate_hz,
            "clock": type(self.clock).__name__,
            "sleep": getattr(self.clock, "sleep_method", ""),
            "ticks": c.ticks,
            "overruns": c.overruns,
            "missed_deadlines": c.missed_deadlines,
            "skipped_periods": c.skipped_periods,
            "gc_collections": c.gc_collections,
            "gc_full_collections": c.gc_full_collections,
            "gc_overruns": c.gc_overruns,
            "grid_shifts": c.grid_shifts,
            "grid_shift_us": c.grid_shift_ns * 1e-3,
            "drift_ppm": self.drift_ppm(),
            "stop_reason": c.stop_reason,
            "tick": self.tick_timing.snapshot(),
            "overhead_us": self.overhead.snapshot().as_us(),
            "tasks": [t.snapshot() for t in self.task_timings],
        }
