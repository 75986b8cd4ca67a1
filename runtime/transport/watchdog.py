"""The follower's command watchdog: pure logic on the loop's clock, no I/O.

What must hold (all times are the follower's clock, the tick time at which a command was taken from the ring):
- Start in ``SAFE`` with reason ``NO_COMMAND_YET``.
- :meth:`CommandWatchdog.update` (called every control tick) moves ``ACTIVE`` → ``SAFE`` (reason ``STALE``) on
  the first tick at which the newest accepted command is older than ``timeout_ns``: so the hand is safe within
  the timeout plus one control cycle.
- :meth:`CommandWatchdog.offer` accepts a command only if it is newer than the newest one of the current source
  (older ones and duplicates are counted as reordered and dropped; missing ones are counted as gaps). A command
  from a new source (a restarted master) is adopted only once the current source is stale or the watchdog is
  safe; until then it is counted as foreign and dropped.
- Leaving ``SAFE`` takes ``resume_commands`` consecutive in-sequence (seq + 1) commands, each fresh (none older
  than the timeout when the next arrives). A gap restarts the count.
- :meth:`CommandWatchdog.force_safe` (master gone, device error, stopping) goes safe at once; the same resume
  rule applies afterwards.
"""
from __future__ import annotations

from dataclasses import dataclass

from .sequence import Order, SequenceTracker
from .wire import FollowerMode, SafeReason


@dataclass
class WatchdogCounters:
    accepted: int = 0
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
        self.last_recv_ns: int | None = None
        self.streak = 0
        self.seq = SequenceTracker()
        self.counters = WatchdogCounters()

    @property
    def active(self) -> bool:
        return self.mode == FollowerMode.ACTIVE

    def _stale(self, now_ns: int) -> bool:
        return self.last_recv_ns is None or now_ns - self.last_recv_ns > self.timeout_ns

    def offer(self, source: int, seq: int, recv_ns: int) -> bool:
        """Register a decoded command; ``True`` if it may be applied (newest, and the watchdog is active)."""
        adopt = self.mode != FollowerMode.ACTIVE or self._stale(recv_ns)
        if self.seq.source is not None and source != self.seq.source and adopt:
            self.streak = 0
        order = self.seq.classify(source, seq, adopt_new_source=adopt)
        if order in (Order.OLD, Order.FOREIGN):
            return False
        if self.mode == FollowerMode.SAFE and self._stale(recv_ns):
            self.streak = 0  # the previous command was not fresh: the streak starts again here
        self.streak = 1 if order == Order.GAP else self.streak + 1
        self.last_recv_ns = recv_ns
        self.counters.accepted += 1
        if self.mode == FollowerMode.SAFE and self.streak >= self.resume_commands and self.reason not in (
            SafeReason.DEVICE_ERROR, SafeReason.STOPPING
        ):
            self.mode = FollowerMode.ACTIVE
            self.reason = SafeReason.NONE
            self.since_ns = recv_ns
            self.counters.resumes += 1
        return self.mode == FollowerMode.ACTIVE

    def update(self, now_ns: int) -> FollowerMode:
        """Call once per control tick, after the tick's :meth:`offer` calls."""
        if self.mode == FollowerMode.ACTIVE and self._stale(now_ns):
            self._go_safe(SafeReason.STALE, now_ns)
        return self.mode

    def force_safe(self, reason: SafeReason, now_ns: int) -> None:
        if self.mode == FollowerMode.ACTIVE:
            self._go_safe(reason, now_ns)
        else:
            if self.reason not in (SafeReason.DEVICE_ERROR, SafeReason.STOPPING):
                self.reason = reason  # device errors and stopping are final; anything else says the newest cause
            self.streak = 0

    def _go_safe(self, reason: SafeReason, now_ns: int) -> None:
        self.mode = FollowerMode.SAFE
        self.reason = reason
        self.since_ns = now_ns
        self.streak = 0
        self.counters.trips += 1

    def snapshot(self) -> dict:
        return {
            "mode": self.mode.name.lower(), "reason": SafeReason(self.reason).name.lower(),
            "timeout_ms": self.timeout_ns / 1e6, "accepted": self.counters.accepted, "trips": self.counters.trips,
            "resumes": self.counters.resumes, **{f"seq_{k}": v for k, v in self.seq.snapshot().items()},
        }
