"""Daemon status: one typed status per daemon, and the job that reports it without costing the loop a tick.

Each daemon's status is a dataclass (:class:`DaemonStatus` subclass) from which everything reported is derived:
the JSON ``status`` event (:meth:`DaemonStatus.as_dict`), the live status line (:meth:`DaemonStatus.line`) and
the ``status`` wire message (:meth:`DaemonStatus.message`).

What must hold:
- :class:`StatusReporter` runs every tick and advances one status job by one piece at a time (one window's
  percentiles, then the status and its message, then the JSON or line text, then the write), so a status never
  costs one tick more than its largest piece (a 1 000-value window: ~45 µs on the CI machine). A job starts
  every ``1 / [scheduler] status_hz``; its figures are from the few ticks it takes. A job still running when
  the next is due makes that one skipped (counted in ``status_skipped``).
- Status figures come from the fixed :class:`~.common.Recent` windows, each sorted once per status; the
  scheduler's histograms (whose percentiles scan 8 704 buckets) are read only for the summary, off the loop.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, ClassVar

from teleimpedance.runtime.apps.daemons.common import Recent, StatusWriter, finite_or_none
from teleimpedance.runtime.transport import wire


@dataclass(slots=True)
class LoopStatus:
    """``loop`` of every status: scheduler counters and the recent period / work windows (µs)."""

    ticks: int
    overruns: int
    missed_deadlines: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    lateness_max_us: float
    work_p99_us: float


@dataclass(slots=True)
class LatencyStatus:
    """``latency`` of every status: the RTT window, pongs and the clock offset."""

    rtt_p50_ms: float | None
    rtt_p99_ms: float | None
    pongs: int
    pings_unanswered: int  # pings of others beyond the pongs a tick may send
    pongs_implausible: int
    pongs_unsolicited: int
    pongs_foreign: int  # answering another node's ping
    pongs_duplicate: int  # a second answer to one of our pings from one responder (one of the two is forged)
    pongs_inconsistent: int  # an offset that disagreed with the responder's round-trip history (held)
    offset_steps: int  # runs of agreeing held exchanges that replaced an offset
    offset_expired: int
    offset_ns: int | None


class DaemonStatus(ABC):
    """What every daemon's status dataclass provides; its fields (in order) are the JSON's."""

    wire_role: ClassVar[wire.Role]

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]  (subclasses are dataclasses)

    @abstractmethod
    def line(self) -> str:
        """The one-line status printed without ``--json``."""

    @abstractmethod
    def wire_mode(self) -> int:
        """The ``mode`` of the status message."""

    @abstractmethod
    def peer_present(self) -> bool:
        """Whether the other daemon's liveliness token is seen."""

    @abstractmethod
    def loop_status(self) -> LoopStatus: ...

    @abstractmethod
    def latency_status(self) -> LatencyStatus: ...

    def command_age_ms(self) -> tuple[float | None, float | None]:
        """Command-age p50/p99 (followers; a master has none: NaN in the message)."""
        return None, None

    def message(self, rate_hz: float, bad_payloads: int) -> wire.StatusMsg:
        lat, loop = self.latency_status(), self.loop_status()
        age_p50, age_p99 = self.command_age_ms()
        return wire.StatusMsg(
            role=self.wire_role,
            mode=self.wire_mode(),
            peer_present=self.peer_present(),
            rate_hz=rate_hz,
            ticks=loop.ticks,
            overruns=loop.overruns,
            bad_payloads=bad_payloads,
            period_p50=loop.period_p50_us,
            period_p99=loop.period_p99_us,
            period_max=loop.period_max_us,
            work_p99=loop.work_p99_us,
            rtt_p50=_us(lat.rtt_p50_ms),
            rtt_p99=_us(lat.rtt_p99_ms),
            offset_ns=lat.offset_ns,
            age_p50=_us(age_p50),
            age_p99=_us(age_p99),
        )


def _us(ms: float | None) -> float:
    return math.nan if ms is None else ms * 1e3


@dataclass
class Windows:
    """The recent windows a status reads, with the percentiles it takes of each, computed one window per piece
    of the status job and read back by :meth:`ms` / :meth:`ns` while the job builds the status."""

    windows: list[tuple[Recent, tuple[float, ...]]] = field(default_factory=list)
    _pct: dict[int, tuple[tuple[float, ...], list[float]]] = field(default_factory=dict)

    def add(self, window: Recent, *qs: float) -> Recent:
        self.windows.append((window, qs))
        return window

    def ns(self, window: Recent, *qs: float) -> list[float]:
        got = self._pct.get(id(window))
        return got[1] if got is not None and got[0] == qs else window.percentiles_ns(*qs)

    def ms(self, window: Recent, *qs: float) -> list[float | None]:
        """Nearest-rank percentiles of ``window`` in ms (``None`` while empty)."""
        return [finite_or_none(v * 1e-6) for v in self.ns(window, *qs)]

    def pieces(self) -> Iterator[None]:
        for window, qs in self.windows:
            self._pct[id(window)] = (qs, window.percentiles_ns(*qs))
            yield

    def clear(self) -> None:
        self._pct.clear()


class StatusReporter:
    """The status task (see the module docstring): ``status()`` builds the daemon's status dataclass."""

    name = "status"

    def __init__(
        self,
        status: Callable[[], DaemonStatus],
        windows: Windows,
        outlet,
        out: StatusWriter | None,
        json_status: bool,
        every_ticks: int,
        rate_hz: float,
        bad_payloads: Callable[[], int],
        *,
        phase: int = 0,
        tick: Callable[[], int] | None = None,
    ) -> None:
        """A job starts on the ticks ``k`` with ``k % every_ticks == phase`` (``k`` from ``tick()``, the
        scheduler's tick index, so the job keeps its slot after skipped ticks; else the steps are counted)."""
        if not 0 <= phase < every_ticks:
            raise ValueError(f"status phase {phase} is not in [0, {every_ticks})")
        self.status = status
        self.windows = windows
        self.outlet = outlet
        self.out = out
        self.json_status = json_status
        self.every = every_ticks
        self.rate_hz = rate_hz
        self.bad_payloads = bad_payloads
        self.skipped = 0
        self.phase = phase
        self.tick = tick
        self._ticks = 0
        self._slot = -1  # the newest slot a job was due in: (k - phase) // every
        self._job: Iterator[None] | None = None

    def step(self, now: int, period_s: float) -> None:
        """Every tick: start a status job when one is due, advance the running one by one piece."""
        k = self._ticks if self.tick is None else self.tick()
        self._ticks += 1
        slot = (k - self.phase) // self.every
        due = slot > self._slot
        if due:
            self._slot = slot
            if self._job is None:
                self._job = self._pieces()
            else:
                self.skipped += 1
        if self._job is not None and next(self._job, StopIteration) is StopIteration:
            self._job = None

    @property
    def span(self) -> int:
        """The ticks one status job takes: one per window, the status and its message, then (with an output)
        the text and the write."""
        return len(self.windows.windows) + 1 + (2 if self.out is not None else 0)

    def _pieces(self) -> Iterator[None]:
        try:
            yield from self.windows.pieces()
            s = self.status()
            self.outlet.send(s.message(self.rate_hz, self.bad_payloads()))
        finally:
            self.windows.clear()
        if self.out is None:
            return
        yield
        text = self.out.event_text("status", s.as_dict()) if self.json_status else s.line()
        yield
        self.out.line(text)


class MasterDaemonStatus(DaemonStatus):
    """A master's status (every master kind): its ``mode`` ("running" or an error), whether the follower's token
    is seen, its loop and latency; ``role`` (and ``device``) lead the JSON. Subclasses are dataclasses with those
    fields."""

    mode: str
    follower_present: bool
    loop: LoopStatus
    latency: LatencyStatus

    def as_dict(self) -> dict[str, Any]:
        d = DaemonStatus.as_dict(self)
        first = {k: d.pop(k) for k in ("role", "device") if k in d}
        return {**first, **d}

    def wire_mode(self) -> int:
        return wire.MasterMode.RUNNING if self.mode == "running" else wire.MasterMode.ERROR

    def peer_present(self) -> bool:
        return self.follower_present

    def loop_status(self) -> LoopStatus:
        return self.loop

    def latency_status(self) -> LatencyStatus:
        return self.latency
