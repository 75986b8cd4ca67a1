"""What a master knows of its follower's mode: the one the follower's newest state reported, while it is there.

What must hold:
- The mode and reason are those of the newest follower state (:meth:`FollowerModeView.on_state`), reported as a
  ``follower_mode`` event when they change.
- Once the follower's liveliness token goes, or no state has come for :data:`STATE_SILENCE_NS`, the mode is
  unknown: :attr:`FollowerModeView.mode` is ``None`` ("-" in the status line) and a ``follower_mode`` event with
  mode ``null`` and reason ``gone`` or ``silent`` says so. A status never shows a dead follower's last mode as
  its current one (it read "follower down active" after the follower was SIGKILLed); a follower that comes
  back reports its mode afresh.
"""

from __future__ import annotations

from teleimpedance.runtime.apps.daemons.common import EventOut
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.presence import PresenceEvent

#: A follower publishes its state at 200 Hz: 1 s without one and its last mode is no longer its mode.
STATE_SILENCE_NS = 1_000_000_000


class FollowerModeView:
    def __init__(self, note: EventOut) -> None:
        self.note = note
        self.mode: int | None = None
        self.reason = 0
        self.state_recv_ns = 0

    @property
    def mode_name(self) -> str | None:
        return None if self.mode is None else wire.FollowerMode(self.mode).name.lower()

    @property
    def reason_name(self) -> str:
        return wire.SafeReason(self.reason).name.lower()

    def on_state(self, mode: int, reason: int, now: int) -> None:
        """A follower state taken at ``now`` said ``mode`` (``reason``)."""
        self.state_recv_ns = now
        if mode != self.mode or reason != self.reason:
            self.mode, self.reason = mode, reason
            name, why = self.mode_name, self.reason_name
            self.note("follower_mode", f"follower is {name} ({why})", mode=name, reason=why, t_ns=now)

    def on_presence(self, events: list[PresenceEvent], now: int) -> None:
        for ev in events:
            if ev.role == "follower" and not ev.present:
                self._unknown("gone", now)

    def check(self, now: int) -> None:
        """Once per tick: a follower silent for :data:`STATE_SILENCE_NS` has no known mode."""
        if self.mode is not None and now - self.state_recv_ns > STATE_SILENCE_NS:
            self._unknown("silent", now)

    def _unknown(self, why: str, now: int) -> None:
        if self.mode is None:
            return
        self.mode, self.reason = None, 0
        text = "gone" if why == "gone" else "silent for 1 s"
        self.note("follower_mode", f"follower {text}: its mode is unknown", mode=None, reason=why, t_ns=now)
