"""What every daemon is made of: a transport, its devices (:class:`~.supervisor.DeviceSupervisor`), the link
(:class:`~.link.LinkService`), its tasks, and the status (:class:`~.status.StatusReporter`).

A daemon module (``follower``, ``master``, ``arm_follower``, ``arm_master``) declares its streams, builds its
task objects (the same ones the lockstep experiments run; only the transport adapters here differ) and its
status dataclass. :class:`Daemon` adds the rest in one order: the daemon's tasks, then ``ping`` and
``status``, every task on the loop thread.

What must hold: nothing here blocks (inlets are polled rings, outlets put with DROP, events and lines go through
the non-blocking :class:`~.common.StatusWriter`); per-tick work allocates nothing that grows (status figures
come from the fixed :class:`~.common.Recent` windows); histogram percentiles are read only by
:meth:`Daemon.summary`, off the loop; :meth:`Daemon.shutdown` never raises.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable

from teleimpedance.runtime.apps.daemons.common import EventOut, Recent, StatusWriter, every
from teleimpedance.runtime.apps.daemons.link import LinkService
from teleimpedance.runtime.apps.daemons.status import DaemonStatus, LatencyStatus, LoopStatus, StatusReporter, Windows
from teleimpedance.runtime.apps.daemons.supervisor import DeviceSupervisor
from teleimpedance.runtime.phase_align import PhaseAligner
from teleimpedance.runtime.rate_groups import RateGroup, assign_phases
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.task import FunctionTask, Task
from teleimpedance.runtime.transport.latency import summary_ms
from teleimpedance.runtime.transport.session import Inlet, Transport


class ThenMark:
    """``task``, then ``mark()``: a daemon's control task followed by the end of its tick's work."""

    def __init__(self, task: Task, mark: Callable[[], None]) -> None:
        self.name = task.name
        self.task = task
        self.mark = mark

    def step(self, now_ns: int, period_s: float) -> None:
        self.task.step(now_ns, period_s)
        self.mark()


class Daemon(ABC):
    role: str  # "follower" or "master"
    peer: str  # the other daemon's role

    def __init__(
        self,
        rig,
        transport: Transport,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        out: StatusWriter | None = None,
        json_status: bool = False,
    ) -> None:
        self.rig = rig
        self.tc = rig.transport
        self.t = transport
        self.clock = clock
        self.out = out
        self.json_status = json_status
        self.note = EventOut(out, json_status, self.role)
        self.devices = DeviceSupervisor(self.note, clock)
        self.windows = Windows()
        self.periods = self.windows.add(Recent(1000), 50, 99)  # the first task's measured period, ns
        self.work = self.windows.add(Recent(1000), 99)  # first task's start → end of the control task, ns
        self.scheduler: Scheduler | None = None
        self.reporter: StatusReporter | None = None
        self.rate_groups: list[RateGroup] = []  # the slow groups, as :meth:`attach` placed them
        self.phases: dict[str, int] = {}
        self.aligner: PhaseAligner | None = None  # a follower's, on the real clock with [scheduler] phase_align
        self._tick_start = 0

    def _open_link(self, *synced: Inlet) -> LinkService:
        """Declare the link's streams (after the daemon's own) and the RTT window."""
        self.link = LinkService(self.t, self.peer, self.note, synced=synced)
        self.windows.add(self.link.rtt_recent, 50, 99)
        return self.link

    # ------------------------------------------------------------------ build
    def attach(self, scheduler: Scheduler) -> None:
        """Add this daemon's tasks to ``scheduler`` (rates must divide its base rate), their slow groups at the
        phases :func:`~teleimpedance.runtime.rate_groups.assign_phases` gives (:attr:`rate_groups`,
        :attr:`phases`), so that no two slow groups share a tick where the divisors allow it.

        A phase never changes the tick order: within a tick the tasks run in the order of :meth:`_tasks`, then
        ``ping``, then ``status``; a task reading a port another writes on the same tick comes after it there.
        """
        self.scheduler = scheduler
        base = scheduler.rate_hz
        tasks = [(t[0], t[1], t[2] if len(t) > 2 else t[0].name) for t in self._tasks(base)]
        if self.tc.ping_rate_hz > 0:
            ping_hz = every(base, self.tc.ping_rate_hz, "transport.ping_rate_hz")
            tasks.append((FunctionTask("ping", self.link.ping_step), ping_hz, "ping"))
        status_every = round(base / every(base, self.rig.scheduler.status_hz, "scheduler.status_hz"))
        self.reporter = StatusReporter(
            self.full_status,
            self.windows,
            self.link.status_out,
            self.out,
            self.json_status,
            status_every,
            base,
            self.t.bad_payloads,
            tick=lambda: scheduler.tick_index,
        )
        groups: dict[str, RateGroup] = {}
        for _task, rate_hz, group in tasks:
            divisor = 1 if rate_hz is None else round(base / rate_hz)
            if divisor > 1:
                if group in groups and groups[group].divisor != divisor:
                    raise ValueError(f"tasks of rate group {group!r} run at different rates")
                groups.setdefault(group, RateGroup(group, divisor))
        for g in self._counted_groups(base):
            groups[g.name] = g
        groups["status"] = RateGroup("status", status_every, self.reporter.span)
        self.rate_groups = list(groups.values())
        self.phases = assign_phases(self.rate_groups)
        for task, rate_hz, group in tasks:
            slow = rate_hz is not None and round(base / rate_hz) > 1
            scheduler.add_task(task, rate_hz, phase=self.phases[group] if slow else 0)
        self.reporter.phase = self.phases["status"]
        scheduler.add_task(self.reporter)
        self._place_counted_groups(self.phases, lambda: scheduler.tick_index)
        scheduler.attach_devices(self.devices.devices)
        follower_link = getattr(self, "follower_link", None)
        if follower_link is not None and self.rig.scheduler.phase_align and not getattr(scheduler.clock, "virtual", 0):
            self.aligner = PhaseAligner(scheduler)
            follower_link.align(self.aligner)

    def _counted_groups(self, base_hz: float) -> list[RateGroup]:
        """Slow work inside every-tick tasks that counts its own slots (placed with the scheduler's groups)."""
        return []

    def _place_counted_groups(self, phases: dict[str, int], tick: Callable[[], int]) -> None:
        """Give the :meth:`_counted_groups` their phases and the scheduler's tick index."""
        return None

    @abstractmethod
    def _tasks(self, base_hz: float) -> list:
        """The daemon's own ``(task, rate_hz or None for every tick[, rate group])``, in tick order, before ping
        and status. Tasks of one rate group (default: the task's name) share their phase, so they stay on one
        tick in this order."""

    def begin_tick(self, period_s: float) -> None:
        """First thing of the first task: the tick's start (for ``work``) and its measured period."""
        self._tick_start = self.clock()
        self.periods.add(int(period_s * 1e9))

    def work_done(self) -> None:
        """After the control task: first task's start → now into the ``work`` window."""
        self.work.add(self.clock() - self._tick_start)

    def control(self, task: Task) -> ThenMark:
        """The daemon's control task, marking the end of the tick's work after it."""
        return ThenMark(task, self.work_done)

    # ------------------------------------------------------------------ reading
    @property
    def status_skipped(self) -> int:
        return self.reporter.skipped if self.reporter is not None else 0

    @abstractmethod
    def status(self) -> DaemonStatus:
        """The daemon's status (cheap enough for the loop: windows are read through :attr:`windows`)."""

    def full_status(self) -> DaemonStatus:
        s = self.status()
        s.device_problems = self.devices.status()  # type: ignore[attr-defined]
        s.status_skipped = self.status_skipped  # type: ignore[attr-defined]
        return s

    def loop_status(self) -> LoopStatus:
        assert self.scheduler is not None
        c, tick = self.scheduler.counters, self.scheduler.tick_timing
        p50, p99 = self.windows.ns(self.periods, 50, 99)
        return LoopStatus(
            ticks=c.ticks,
            overruns=c.overruns,
            missed_deadlines=c.missed_deadlines,
            period_p50_us=p50 * 1e-3,
            period_p99_us=p99 * 1e-3,
            period_max_us=tick.period.max * 1e-3,
            lateness_max_us=tick.lateness.max * 1e-3,
            work_p99_us=self.windows.ns(self.work, 99)[0] * 1e-3,
        )

    def link_latency(self) -> dict:
        """The link's ``latency`` fields (a daemon's latency status adds its own after them)."""
        return self.link.latency_status(self.windows.ms(self.link.rtt_recent, 50, 99))

    def bad_payloads(self) -> dict[str, int]:
        return {i.key: i.dropped for i in self.t.inlets}

    def published(self) -> dict[str, int]:
        return {o.stream: o.sent for o in self.t.outlets}

    def send_failures(self) -> int:
        return sum(o.failed for o in self.t.outlets)

    def summary(self) -> dict:
        """Everything for the end-of-run report: the status plus latency histograms (percentiles of up to 8 704
        buckets each: call off the loop)."""
        s = self.full_status().as_dict()
        p = self.link.pinger
        s["latency_ms"] = {
            "rtt": summary_ms(p.rtt),
            "one_way_forward": summary_ms(p.forward),
            "one_way_backward": summary_ms(p.backward),
            **{name: summary_ms(h) for name, h in self._latency_histograms().items()},
            "offset_ns": p.sync.offset_ns,
            # the peer reads our CLOCK_MONOTONIC: the offset is 0, not the symmetric estimate (clock_domain.py)
            "clock_shared": p.sync.shared,
            "offset_error_bound_ns": p.sync.error_bound_ns() if p.sync.valid else None,
        }
        # every payload each subscription took, by what became of it (decoded, dropped by reason, sequence)
        s["inlets"] = {i.key: i.snapshot() for i in self.t.inlets}
        s["published"] = self.published()
        s["pings_unanswered"] = self.link.pings_unanswered
        s["rate_groups"] = self.phases
        if self.aligner is not None:
            s["phase_align"] = self.aligner.snapshot()
        return s

    def _latency_histograms(self) -> dict:
        """The daemon's own latency histograms for ``latency_ms``, by name (after the RTT and one-way ones)."""
        return {}

    # ------------------------------------------------------------------ stop
    @abstractmethod
    def shutdown(self) -> None:
        """Leave the devices safe and released. Never raises."""


__all__ = ["Daemon", "LatencyStatus", "LoopStatus", "ThenMark"]
