"""Haptic feedback to the operator's glove: a vibration pulse per contact onset and per-finger force feedback.

Two tasks carry it, one on each side of the link (the same objects in the daemons and in the lockstep
experiments; only the port between them differs: the transport, or nothing):

- :class:`ContactFeedback` (follower side, every control tick): the hand task's result → a :class:`HandFeedback`
  on its ``feedback`` port, written at once when a pulse starts and every ``every`` ticks otherwise.
- :class:`GloveHaptics` (master side): each new :class:`HandFeedback` → one glove write (force feedback, and a
  pulse per location whose pulse counter moved; the first feedback only sets the counters' baseline).

What must hold:
- Hand fingers (little, ring, middle, index, thumb: :data:`~teleimpedance.tasks.contact.FINGER_NAMES`) map to
  glove fingers (thumb → pinky, :data:`~teleimpedance.runtime.hal.FINGERS`) by anatomy:
  little → pinky, ring → ring, middle → middle, index → index, thumb → thumb (:data:`HAND_TO_GLOVE_FINGER`).
  A finger's pulse goes to ``FINGER_TIP_LOCATION[glove finger]`` (e.g. the hand's index → ``"index_tip"``).
- Every finger onset event yields exactly one :class:`~teleimpedance.runtime.hal.Vibration` in the command
  returned by the same :meth:`VibrotactileTrigger.update` call, unless that finger's previous pulse started
  less than ``holdoff_s`` ago; such an onset is suppressed and counted in ``suppressed``. Release events and
  hand-level events produce no pulse.
- Force feedback per glove finger = clip((F − deadband) / (full_scale − deadband), 0, 1) of the hand finger's
  contact force F_n: zero until the contact threshold, 1 (exactly) from the top of the F_r range (4 N) on; linear
  between; always in [0, 1] (a NaN force gives 0).
  (The paper applies the hand's force "directly"; it gives no mapping. Below the contact threshold the
  brakes stay off so sensor noise never brakes a free finger.)
- Per-tick work is plain float arithmetic on the five fingers (no numpy: on 5 values it costs more than it
  saves).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from teleimpedance.runtime.hal import (
    FINGER_TIP_LOCATION,
    FINGERS,
    VIBRATION_LOCATIONS,
    DataGlove,
    DeviceError,
    GloveCommand,
    Vibration,
)
from teleimpedance.runtime.ports import Authority, Mode, Port

from .contact import FINGER_NAMES, HAND, ContactEvent
from .hand_pipeline import HandStepResult

#: Glove finger index (thumb..pinky order) of each hand finger (little..index, thumb order).
HAND_TO_GLOVE_FINGER: tuple[int, ...] = (4, 3, 2, 1, 0)
#: Glove vibration location of each hand finger.
HAND_FINGER_LOCATION: tuple[str, ...] = tuple(FINGER_TIP_LOCATION[FINGERS[g]] for g in HAND_TO_GLOVE_FINGER)

assert [FINGERS[g] for g in HAND_TO_GLOVE_FINGER] == ["pinky", "ring", "middle", "index", "thumb"]
assert len(FINGER_NAMES) == len(HAND_TO_GLOVE_FINGER)


@dataclass(frozen=True)
class VibrotactileParams:
    """Pulse shape and force-feedback mapping (the paper gives none of these values; ours are documented)."""

    amplitude: float = 1.0  # 0..1 of the glove's vibration range
    duration_s: float = 0.1  # one short, clearly felt pulse
    holdoff_s: float = 0.25  # a finger's next pulse no sooner than this after its previous one
    feedback_deadband_N: float = 0.15  # = the contact threshold: no brake before contact
    feedback_full_scale_N: float = 4.0  # = top of the F_r range: full brake

    def __post_init__(self) -> None:
        if not (0.0 <= self.amplitude <= 1.0):
            raise ValueError("amplitude must be in 0..1")
        if not (self.duration_s > 0.0 and self.holdoff_s >= 0.0):
            raise ValueError("duration_s must be > 0 and holdoff_s >= 0")
        if not self.feedback_full_scale_N > self.feedback_deadband_N >= 0.0:
            raise ValueError("need feedback_full_scale_N > feedback_deadband_N >= 0")


class VibrotactileTrigger:
    """Turn contact events and finger forces into pulses and force-feedback levels (see the module docstring)."""

    def __init__(self, params: VibrotactileParams | None = None) -> None:
        self.params = params or VibrotactileParams()
        self._last_pulse_ns: list[int | None] = [None] * len(FINGER_NAMES)
        self.pulses = 0
        self.suppressed = 0
        self._pulse = Vibration(self.params.amplitude, self.params.duration_s)
        self._deadband = self.params.feedback_deadband_N
        self._span = self.params.feedback_full_scale_N - self.params.feedback_deadband_N

    def feedback(self, finger_forces_N: Iterable[float]) -> tuple[float, ...]:
        """Force-feedback levels (5,) in glove order for hand finger forces (5,) in hand order, each in [0, 1]."""
        deadband, span = self._deadband, self._span
        levels = [0.0] * len(FINGERS)
        for hand_finger, force in enumerate(finger_forces_N):
            # divided, not multiplied by 1/span: exactly 1 at full scale ((4 − 0.15)·(1/3.85) is 0.9999999999999999)
            level = (float(force) - deadband) / span
            # the clamp is the bound (also for NaN: min/max would pass it through)
            levels[HAND_TO_GLOVE_FINGER[hand_finger]] = 1.0 if level >= 1.0 else level if level > 0.0 else 0.0
        return tuple(levels)

    def onsets(self, events: Iterable[ContactEvent]) -> list[ContactEvent]:
        """The finger onsets among ``events`` that start a pulse (the others are held off and counted)."""
        started = []
        holdoff_ns = self.params.holdoff_s * 1e9
        for ev in events:
            if ev.kind != "onset" or ev.finger == HAND:
                continue
            last = self._last_pulse_ns[ev.finger]
            if last is not None and ev.time_ns - last < holdoff_ns:
                self.suppressed += 1
                continue
            self._last_pulse_ns[ev.finger] = ev.time_ns
            self.pulses += 1
            started.append(ev)
        return started

    def update(self, events: Iterable[ContactEvent], finger_forces_N: Iterable[float]) -> GloveCommand:
        """The glove command for this cycle: force feedback now, plus one pulse per (not held-off) onset."""
        vibration = {HAND_FINGER_LOCATION[ev.finger]: self._pulse for ev in self.onsets(events)}
        return GloveCommand(np.array(self.feedback(finger_forces_N)), vibration)


def pulse_count(commands: Iterable[GloveCommand]) -> int:
    """Number of vibration pulses in a sequence of glove commands (for tests and reports)."""
    return sum(len(c.vibration) for c in commands)


_LOCATION_INDEX = {loc: i for i, loc in enumerate(VIBRATION_LOCATIONS)}
_FINGER_LOCATION_INDEX: tuple[int, ...] = tuple(_LOCATION_INDEX[loc] for loc in HAND_FINGER_LOCATION)
N_LOCATIONS = len(VIBRATION_LOCATIONS)


@dataclass(frozen=True, slots=True)
class HandFeedback:
    """What the operator should feel (the content of the wire's feedback message), in glove order.

    ``vib_count[i]`` counts the pulses started at ``VIBRATION_LOCATIONS[i]`` (mod 2^16); the newest one's
    amplitude, duration and onset stamp (the hand reading that showed the contact) are beside it.
    """

    force_feedback: tuple[float, ...]  # (5,) 0..1, thumb → pinky
    contact: int  # bit g set: glove finger g (thumb = 0) in contact
    vib_count: tuple[int, ...]  # (8,)
    vib_amplitude: tuple[float, ...]  # (8,) 0..1
    vib_duration: tuple[float, ...]  # (8,) s
    vib_onset_ns: tuple[int, ...]  # (8,) follower clock


class ContactFeedback:
    """Follower-side task: the hand result → :class:`HandFeedback` on ``feedback`` (module docstring).

    Must run every tick of the hand task (each result's events are seen once). ``feedback`` is written on the
    tick a pulse starts and once every ``every`` ticks: on the ticks ``k`` with ``k % every == phase``, ``k``
    from ``tick()`` (a scheduler's tick index, so the writes keep their slot when ticks are skipped, and a write
    whose tick was skipped happens on the next tick) or, without it, counted by the steps.
    """

    def __init__(
        self,
        result: Port[HandStepResult],
        params: VibrotactileParams | None = None,
        *,
        every: int = 1,
        phase: int = 0,
        tick: Callable[[], int] | None = None,
        name: str = "contact_feedback",
    ) -> None:
        if every < 1:
            raise ValueError("every must be >= 1 tick")
        if not 0 <= phase < every:
            raise ValueError(f"phase must be in [0, every = {every}), got {phase}")
        self.name = name
        self.trigger = VibrotactileTrigger(params)
        self.every = every
        self.phase = phase
        self.tick = tick
        self._slot = -1  # the newest slot a periodic write was due in: (k - phase) // every
        self._result = result.reader()
        self._newest: HandStepResult | None = None
        self._ticks = 0
        self._count = [0] * N_LOCATIONS
        self._amplitude = [0.0] * N_LOCATIONS
        self._duration = [0.0] * N_LOCATIONS
        self._onset = [0] * N_LOCATIONS
        self.feedback: Port[HandFeedback] = Port("hand_feedback")

    @property
    def pulses(self) -> int:
        return self.trigger.pulses

    def step(self, now_ns: int, period_s: float) -> None:
        r = self._result.take()
        pulse = False
        if r is not None:
            self._newest = r
            if r.events:
                p = self.trigger.params
                for ev in self.trigger.onsets(r.events):
                    i = _FINGER_LOCATION_INDEX[ev.finger]
                    self._count[i] = (self._count[i] + 1) & 0xFFFF
                    self._amplitude[i] = p.amplitude
                    self._duration[i] = p.duration_s
                    self._onset[i] = ev.time_ns
                    pulse = True
        k = self._ticks if self.tick is None else self.tick()
        self._ticks += 1
        slot = (k - self.phase) // self.every
        due = slot > self._slot
        if due:
            self._slot = slot
        if pulse or due:
            self.feedback.write(self._snapshot(), now_ns)

    def _snapshot(self) -> HandFeedback:
        r = self._newest
        if r is None:
            levels, contact = (0.0,) * len(FINGERS), 0
        else:
            levels = self.trigger.feedback(r.forces.tolist())
            contact = 0
            for hand_finger, c in enumerate(r.contact.tolist()):
                if c:
                    contact |= 1 << HAND_TO_GLOVE_FINGER[hand_finger]
        return HandFeedback(
            levels, contact, tuple(self._count), tuple(self._amplitude), tuple(self._duration), tuple(self._onset)
        )


class GloveHaptics:
    """Master-side task: each new :class:`HandFeedback` → one glove write (module docstring).

    ``pulse`` is written for every write that started pulses: value = the onset stamps (follower clock) of
    those pulses, stamp = the clock time right after the write (for the contact → vibration latency). A
    :class:`~teleimpedance.runtime.hal.DeviceError` is reported to the authority (mode ``ERROR``).
    """

    def __init__(
        self,
        glove: DataGlove,
        feedback: Port[HandFeedback],
        *,
        authority: Authority,
        clock: Callable[[], int] | None = None,
        name: str = "haptics",
    ) -> None:
        self.name = name
        self.glove = glove
        self.authority = authority
        self.clock = clock
        self._feedback = feedback.reader()
        self._seen: tuple[int, ...] | None = None
        self.writes = 0
        self.pulses = 0
        self.errors = 0
        self.newest: HandFeedback | None = None
        self.pulse: Port[tuple[int, ...]] = Port("vibration_applied")

    def step(self, now_ns: int, period_s: float) -> None:
        fb = self._feedback.take()
        if fb is None:
            return
        self.newest = fb
        if self.authority.mode == Mode.ERROR:
            return
        vibration = {}
        onsets = []
        if self._seen is not None:
            for i, (count, seen) in enumerate(zip(fb.vib_count, self._seen, strict=True)):
                if count != seen:
                    vibration[VIBRATION_LOCATIONS[i]] = Vibration(fb.vib_amplitude[i], fb.vib_duration[i])
                    onsets.append(fb.vib_onset_ns[i])
        self._seen = fb.vib_count
        try:
            self.glove.write(GloveCommand(np.array(fb.force_feedback), vibration))
        except DeviceError as exc:
            self.errors += 1
            self.authority.device_failed(self.glove, str(exc), now_ns)
            return
        self.writes += 1
        if onsets:
            self.pulses += len(onsets)
            self.pulse.write(tuple(onsets), self.clock() if self.clock is not None else now_ns)
