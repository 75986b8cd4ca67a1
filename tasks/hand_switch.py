"""Hand-state switching (Kinect paper §4.3, reference C2): control on and off by left-hand sequences, grippers
following the hands while on.

The rules (the paper gives the sequences; the numbers are choices, docs/skeleton.md):

1. **Debounce.** A hand state is *confirmed* after ``stable_frames`` (5) consecutive frames of it. ``UNKNOWN`` and
   ``NOT_TRACKED`` frames are skipped: they neither count towards a run nor break it. Any other state starts a
   new run, so a one-frame flicker to another state delays a confirmation but never makes one.
2. **Sequences** (the left hand's confirmed states): LASSO → OPEN → CLOSED switches control **on**; LASSO →
   CLOSED → OPEN switches it **off**. The three must be consecutive confirmed states, and the last one must be
   confirmed at most ``timeout_s`` (2 s) after the last frame of the LASSO; holding the lasso itself is not timed.
3. An on-sequence while on, or an off-sequence while off, is no event. Control starts off.
4. **Grippers** follow while on: the robot's right gripper the human left hand, the left gripper the right hand
   (the mirror of the arms, docs/skeleton.md; the paper's text pairs them side by side), confirmed OPEN → 0
   (open), CLOSED → 1 (closed); anything else keeps the gripper where it is. While off they hold.

Ports: reads ``frame`` (:class:`~teleimpedance.runtime.hal.SkeletonFrame`, each new one once); writes ``events``
(``"on"`` / ``"off"``, stamped with the loop time) and keeps ``engaged``, ``grippers`` ((right, left) robot
grippers, 0..1) and the confirmed states. One frame costs a few comparisons.
"""

from __future__ import annotations

from dataclasses import dataclass

from teleimpedance.runtime.hal import LEFT_HAND, RIGHT_HAND, HandShape, SkeletonFrame
from teleimpedance.runtime.ports import Port

_SKIPPED = frozenset((int(HandShape.UNKNOWN), int(HandShape.NOT_TRACKED)))
_L, _O, _C = int(HandShape.LASSO), int(HandShape.OPEN), int(HandShape.CLOSED)
_ON, _OFF = (_L, _O, _C), (_L, _C, _O)


@dataclass(slots=True)
class Confirmed:
    state: int  # HandShape
    since_ns: int  # camera time of the frame that confirmed it
    last_ns: int  # camera time of its newest frame


class Debounce:
    """Confirms a hand state after ``stable_frames`` consecutive frames of it (rule 1)."""

    __slots__ = ("candidate", "confirmed", "count", "stable_frames")

    def __init__(self, stable_frames: int) -> None:
        if stable_frames < 1:
            raise ValueError("stable_frames must be >= 1")
        self.stable_frames = stable_frames
        self.candidate = -1
        self.count = 0
        self.confirmed: Confirmed | None = None

    def update(self, state: int, stamp_ns: int) -> Confirmed | None:
        """The newly confirmed state if this frame confirms one (a change), else ``None``."""
        if state in _SKIPPED:
            return None
        c = self.confirmed
        if c is not None and state == c.state and self.candidate == state:
            c.last_ns = stamp_ns
            return None
        if state == self.candidate:
            self.count += 1
        else:
            self.candidate, self.count = state, 1
        if self.count < self.stable_frames:
            return None
        if c is not None and c.state == state:  # back to the confirmed state after a flicker
            c.last_ns = stamp_ns
            return None
        self.confirmed = Confirmed(state, stamp_ns, stamp_ns)
        return self.confirmed


class HandSwitch:
    """The switching state machine and the gripper commands (see the module docstring)."""

    def __init__(
        self,
        frame: Port[SkeletonFrame],
        *,
        stable_frames: int = 5,
        timeout_s: float = 2.0,
        name: str = "hand_switch",
    ) -> None:
        if not timeout_s > 0:
            raise ValueError("timeout_s must be > 0")
        self.name = name
        self._frame = frame.reader()
        self.timeout_ns = round(timeout_s * 1e9)
        self.hands = (Debounce(stable_frames), Debounce(stable_frames))
        self.history: list[Confirmed] = []  # the left hand's last three confirmed states
        self.engaged = False
        self.grippers = [0.0, 0.0]  # robot (right, left)
        self.events: Port[str] = Port("switch_events")
        self.switches = {"on": 0, "off": 0}

    def step(self, now_ns: int, period_s: float) -> None:
        frame = self._frame.take()
        if frame is not None:
            self.update(frame, now_ns)

    def update(self, frame: SkeletonFrame, now_ns: int) -> str | None:
        """Feed one frame; the event it causes (``"on"``, ``"off"``) or ``None``."""
        stamp = frame.stamp_ns
        event = None
        left = self.hands[0].update(frame.hand_states[LEFT_HAND], stamp)
        if left is not None:
            event = self._sequence(left)
        right = self.hands[1].update(frame.hand_states[RIGHT_HAND], stamp)
        if self.engaged:
            for robot, confirmed in ((0, left), (1, right)):
                if confirmed is not None and confirmed.state in (_O, _C):
                    self.grippers[robot] = 1.0 if confirmed.state == _C else 0.0
        if event is not None:
            self.switches[event] += 1
            self.events.write(event, now_ns)
        return event

    def _sequence(self, confirmed: Confirmed) -> str | None:
        h = self.history
        h.append(confirmed)
        if len(h) > 3:
            del h[0]
        if len(h) < 3 or h[0].state != _L or confirmed.since_ns - h[0].last_ns > self.timeout_ns:
            return None
        states = (h[0].state, h[1].state, h[2].state)
        if states == _ON and not self.engaged:
            self.engaged = True
            # the hands' confirmed states now command the grippers
            for robot, hand in ((0, self.hands[0]), (1, self.hands[1])):
                c = hand.confirmed
                if c is not None and c.state in (_O, _C):
                    self.grippers[robot] = 1.0 if c.state == _C else 0.0
            return "on"
        if states == _OFF and self.engaged:
            self.engaged = False
            return "off"
        return None
