"""What the viewer shows as events: changes in the streams, each said once when it happens.

What must hold: an event is produced on a *change* only (the first message of a stream sets the state and says
it once), with the message's receive time; the follower's mode and safe reason, its watchdog trips (the
``watchdog_trips`` counter going up), the master's mode, fingers coming into and out of contact, the control
mode of the commands, vibration events on the glove (a location's ``vib_count`` changing), loop overruns (a
daemon's ``overruns`` counter going up; at most one event per daemon and second, saying by how much) and the
daemons' presence (liveliness). A counter that goes *down* is a restarted daemon: its new value is taken
without an event for the difference.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleimpedance.runtime.hal.glove import VIBRATION_LOCATIONS
from teleimpedance.runtime.transport import wire

FINGERS = ("little", "ring", "middle", "index", "thumb")
#: Overruns come in bursts: one event per daemon and second at most, saying how many since the last one.
OVERRUN_EVERY_NS = 1_000_000_000
_CONTROL_MODES = {
    wire.ControlMode.POSITION: "position",
    wire.ControlMode.FIXED_IMPEDANCE: "fixed impedance",
    wire.ControlMode.ADAPTIVE_IMPEDANCE: "adaptive impedance (FL-DCP)",
}


@dataclass(frozen=True)
class Event:
    t_ns: int
    level: str  # Rerun TextLog level: INFO, WARN, ERROR
    text: str


@dataclass(frozen=True)
class ModeChange:
    """A lane of the state timeline: ``entity`` (``modes/follower``, ``modes/master``) is ``state`` from ``t_ns``."""

    t_ns: int
    entity: str
    state: str


def follower_mode_name(mode: int, reason: int) -> str:
    name = wire.FollowerMode(mode).name.lower()
    if mode == wire.FollowerMode.ACTIVE or reason == wire.SafeReason.NONE:
        return name
    return f"{name} ({wire.SafeReason(reason).name.lower().replace('_', ' ')})"


class EventDetector:
    """Turns a message stream into :class:`Event` and :class:`ModeChange` items (see the module docstring)."""

    def __init__(self) -> None:
        self._last: dict[str, object] = {}
        self.events: list[Event] = []
        self.modes: list[ModeChange] = []
        self._unsaid: dict[str, int] = {}
        self._said_at: dict[str, int] = {}

    def take(self) -> tuple[list[Event], list[ModeChange]]:
        """The events and mode changes produced since the last call."""
        events, modes = self.events, self.modes
        self.events, self.modes = [], []
        return events, modes

    # ---------------------------------------------------------------- helpers
    def _changed(self, key: str, value: object) -> tuple[bool, object]:
        """(changed?, previous); the first value of ``key`` is a change from ``None``."""
        previous = self._last.get(key, None)
        self._last[key] = value
        return previous != value, previous

    def _counter(self, key: str, value: int) -> int:
        """How much ``value`` went up since the last one (0 on the first, and after a restart)."""
        previous = self._last.get(key)
        self._last[key] = value
        if previous is None or not isinstance(previous, int) or value < previous:
            return 0
        return value - previous

    def _overruns(self, t_ns: int, role: str, total: int) -> None:
        """A daemon's overrun counter: said at most once per :data:`OVERRUN_EVERY_NS`, with what it grew by."""
        grew = self._counter(f"{role}.overruns", total)
        if grew:
            self._unsaid[role] = self._unsaid.get(role, 0) + grew
        since = self._said_at.get(role)
        if self._unsaid.get(role) and (since is None or t_ns - since >= OVERRUN_EVERY_NS):
            self._say(t_ns, "WARN", f"{role} loop overran {self._unsaid[role]}× (total {total})")
            self._unsaid[role] = 0
            self._said_at[role] = t_ns

    def _say(self, t_ns: int, level: str, text: str) -> None:
        self.events.append(Event(t_ns, level, text))

    # ---------------------------------------------------------------- streams
    def follower_state(self, t_ns: int, msg: wire.HandStateMsg | wire.ArmStateMsg) -> None:
        name = follower_mode_name(msg.mode, msg.safe_reason)
        changed, previous = self._changed("follower.mode", name)
        if changed:
            level = "INFO" if msg.mode == wire.FollowerMode.ACTIVE else "WARN"
            if msg.mode == wire.FollowerMode.ERROR:
                level = "ERROR"
            self._say(t_ns, level, f"follower {previous} → {name}" if previous else f"follower {name}")
            self.modes.append(ModeChange(t_ns, "modes/follower", name))
        trips = self._counter("follower.watchdog_trips", msg.watchdog_trips)
        if trips:
            self._say(t_ns, "WARN", f"follower watchdog tripped (total {msg.watchdog_trips})")
        self._overruns(t_ns, "follower", msg.overruns)
        if isinstance(msg, wire.HandStateMsg):
            touching = tuple(f for i, f in enumerate(FINGERS) if msg.contact & (1 << i))
            changed, previous = self._changed("follower.contact", touching)
            if changed and (previous is not None or touching):
                self._say(t_ns, "INFO", f"contact: {', '.join(touching)}" if touching else "contact released")

    def command(self, t_ns: int, msg: wire.HandCommandMsg) -> None:
        changed, _ = self._changed("master.control_mode", msg.mode)
        if changed:
            self._say(t_ns, "INFO", f"master commands {_CONTROL_MODES.get(msg.mode, str(msg.mode))}")

    def feedback(self, t_ns: int, msg: wire.FeedbackMsg) -> None:
        for location, count in zip(VIBRATION_LOCATIONS, msg.vib_count, strict=True):
            key = f"feedback.vib.{location}"
            previous = self._last.get(key)
            self._last[key] = count
            if previous is not None and count != previous:
                i = VIBRATION_LOCATIONS.index(location)
                self._say(t_ns, "INFO", f"vibration at {location} (amplitude {msg.vib_amplitude[i]:.2f})")

    def status(self, t_ns: int, role: str, msg: wire.StatusMsg) -> None:
        if role == "master":
            name = wire.MasterMode(msg.mode).name.lower() if msg.mode in (0, 1) else str(msg.mode)
            changed, previous = self._changed("master.mode", name)
            if changed:
                level = "ERROR" if msg.mode == wire.MasterMode.ERROR else "INFO"
                self._say(t_ns, level, f"master {previous} → {name}" if previous else f"master {name}")
                self.modes.append(ModeChange(t_ns, "modes/master", name))
        if role != "follower":  # the follower's own overruns are said from its state (200 Hz)
            self._overruns(t_ns, role, msg.overruns)

    def presence(self, t_ns: int, role: str, present: bool) -> None:
        changed, _ = self._changed(f"presence.{role}", present)
        if changed:
            self._say(t_ns, "INFO" if present else "WARN", f"{role} {'joined' if present else 'left'}")
