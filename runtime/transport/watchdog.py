"""The follower's command watchdog: pure logic on the loop's clock, no I/O.

Times are the follower's clock. Each command is offered with the tick time at which it was taken from the ring
(``recv_ns``) and its age then (``age_ns``: ``recv_ns − (send_ns − clock offset)``, see
:class:`~.session.Received`); its *time* is when it was sent on our clock, but never later than its receive:
``recv_ns − max(age_ns, 0)``. A command is *fresh* while it is no older than ``timeout_ns``: on receive
``|age_ns| ≤ timeout_ns`` (a command from more than a timeout in the future is not trusted either).

What must hold:
- Start in ``SAFE`` with reason ``NO_COMMAND_YET``.
- ``ACTIVE`` → ``SAFE`` (reason ``STALE``) at the first check at which the newest fresh command's time is
  more than ``timeout_ns`` ago. :meth:`CommandWatchdog.update` checks once per control tick, after the tick's
  offers: so the hand is safe within the timeout plus one control cycle of the newest command's time. A
  command from another source runs the check first, before it is judged: a new master's first command taken
  on the first stale tick finds the watchdog already safe, and must earn the resume. (A command of the current
  source does not: after a stall of the follower's own loop, the ring's old commands are not fresh and are
  dropped, but its newest one is, and keeps the follower active.)
- :meth:`CommandWatchdog.offer` accepts a command only if it is newer than the newest one of the current source
  by at most the tracker's ``max_jump`` (older ones and duplicates are counted as reordered and dropped, jumps
  as jumps; missing ones are counted as gaps); a run of consecutive commands the newest cannot explain re-bases
  the sequence (:mod:`.sequence`: one forged seq cannot lock the master out). A command
  from a new source (a restarted master) is adopted only once the watchdog is safe; until then it is counted
  as foreign and dropped.
- Only fresh commands are applied (``offer`` returns ``True``), and only fresh ones count towards a resume.
- Leaving ``SAFE`` takes ``resume_commands`` consecutive in-sequence (seq + 1) fresh commands taken at
  ``resume_commands`` different receive times (a burst that was queued and arrives in one tick counts once):
  the stream must be seen moving, not just replayed. A gap, a resync, a command that is not fresh, or more than
  a timeout between two of them restarts the count.
- :meth:`CommandWatchdog.force_safe` (master gone, device error, stopping) goes safe at once; the same resume
  rule applies afterwards. Device errors and stopping are final.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .sequence import Order, SequenceTracker
from .wire import FollowerMode, SafeReason

_FINAL = (SafeReason.DEVICE_ERROR, SafeReason.STOPPING)


@dataclass
class WatchdogCounters:
    accepted: int = 0  # commands in sequence from the current source (fresh or not)
    stale: int = 0  # of those, not fresh on receive: neither applied nor counted towards a resume
    trips: int = 0  # ACTIVE -> SAFE transitions
    resumes: int = 0  # SAFE -> ACTIVE transitions


class CommandWatchdog:
    def __init__(self, timeout_ns: int, resume_commands: int = 3) -> None:
        if timeout_ns <= 0:
            raise ValueError("watchdog timeout must be > 0")
        if resume_commands < 1:
            raise ValueError("resume_commands must be >= 1")
        self.timeout_ns = int(timeout_ns)
        self.resume_commands = int(resume_commands)
        self.mode = FollowerMode.SAFE
        self.reason = SafeReason.NO_COMMAND_YET
        self.since_ns = 0
        self.last_recv_ns: int | None = None  # receive time of the newest fresh command
        self.last_command_ns: int | None = (
            None  # its time (sent, on our clock, ≤ receive): what the timeout counts from
        )
        self.streak = 0
        self._streak_recv_ns: int | None = None  # receive time of the streak's newest command
        self.seq = SequenceTracker()
        self.counters = WatchdogCounters()

    @property
    def active(self) -> bool:
        return self.mode == FollowerMode.ACTIVE

    def _stale(self, now_ns: int) -> bool:
        return self.last_command_ns is None or now_ns - self.last_command_ns > self.timeout_ns

    def offer(self, source: int, seq: int, recv_ns: int, age_ns: int = 0) -> bool:
        """Register a decoded command taken at ``recv_ns``, ``age_ns`` old; ``True`` if it may be applied (newest
        of its source, fresh, and the watchdog is active)."""
        if source != self.seq.source:
            self.update(recv_ns)  # a current source that is stale trips before another one can be adopted
        adopt = self.mode != FollowerMode.ACTIVE
        if self.seq.source is not None and source != self.seq.source and adopt:
            self.streak = 0
        order = self.seq.classify(source, seq, adopt_new_source=adopt)
        if not order.accepted:  # old, foreign, or an implausible jump (see .sequence)
            return False
        self.counters.accepted += 1
        if not -self.timeout_ns <= age_ns <= self.timeout_ns:
            self.counters.stale += 1
            self.streak = 0  # a command that is not fresh breaks the run of fresh ones
            return False
        if self.mode == FollowerMode.SAFE and self._stale(recv_ns):
            self.streak = 0  # the previous fresh command is more than a timeout old: the streak starts again here
        if order in (Order.GAP, Order.RESYNC):
            self.streak = 1
        elif self.streak == 0 or recv_ns != self._streak_recv_ns:
            self.streak += 1  # a second command taken in the same tick continues the streak but does not count
        self._streak_recv_ns = recv_ns
        self.last_recv_ns = recv_ns
        self.last_command_ns = recv_ns - max(age_ns, 0)
        if self.mode == FollowerMode.SAFE and self.streak >= self.resume_commands and self.reason not in _FINAL:
            self.mode = FollowerMode.ACTIVE
            self.reason = SafeReason.NONE
            self.since_ns = recv_ns
            self.counters.resumes += 1
        return self.mode == FollowerMode.ACTIVE

    def update(self, now_ns: int) -> FollowerMode:
        """Call once per control tick (:meth:`offer` also calls it first): trips an active watchdog whose newest
        command is more than the timeout old."""
        if self.mode == FollowerMode.ACTIVE and self._stale(now_ns):
            self._go_safe(SafeReason.STALE, now_ns)
        return self.mode

    def force_safe(self, reason: SafeReason, now_ns: int) -> None:
        if self.mode == FollowerMode.ACTIVE:
            self._go_safe(reason, now_ns)
        else:
            if self.reason not in _FINAL:
                self.reason = reason  # device errors and stopping are final; anything else says the newest cause
            self.streak = 0

    def _go_safe(self, reason: SafeReason, now_ns: int) -> None:
        self.mode = FollowerMode.SAFE
        self.reason = reason
        self.since_ns = now_ns
        self.streak = 0
        self.counters.trips += 1

    def snapshot(self) -> dict[str, Any]:
        return {
            "mode": self.mode.name.lower(),
            "reason": SafeReason(self.reason).name.lower(),
            "timeout_ms": self.timeout_ns / 1e6,
            "accepted": self.counters.accepted,
            "stale": self.counters.stale,
            "trips": self.counters.trips,
            "resumes": self.counters.resumes,
            **{f"seq_{k}": v for k, v in self.seq.snapshot().items()},
        }
