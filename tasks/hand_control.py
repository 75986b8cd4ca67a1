"""The follower's hand task: read the hand, run :class:`~.hand_pipeline.HandPipeline` towards the operator's
target, write the command. The one hand task of the follower daemon, the grasp experiment and HIL.

Ports (see :mod:`teleimpedance.runtime.ports`):

- reads ``target`` (:class:`HandTarget`: positions, control mode and the optional force/torque/speed fields of
  the operator's newest command) and its :class:`~teleimpedance.runtime.ports.Authority`'s ``mode``;
- writes ``state`` (the :class:`HandState` read this tick), ``result`` (the pipeline's
  :class:`~.hand_pipeline.HandStepResult`: contact, F_r / K_r, K_s, the command it made), ``sent`` (the
  :class:`HandCommand` the hand accepted after clipping) and ``applied`` (value: the ``target`` port count it
  applied; stamp: the clock time right after the write that first applied a new target while active).

What must hold every step:
- ``ACTIVE`` with a target: the pipeline runs towards the target; the pipeline's command is written (in
  ``"position"`` mode the filtered target positions, with the target's own max_forces / torques / speeds).
  Before a first target the hand holds its safe command.
- ``SAFE``: the safe command latched when the mode became safe (the hand's ``safe_command()`` at that moment:
  e.g. the hold pose) is written every step; the pipeline still runs towards its positions, so contact and
  feedback stay current.
- ``ERROR``: nothing is read or written.
- A :class:`~teleimpedance.runtime.hal.DeviceError` from the hand is reported to the authority
  (``device_failed``: the mode becomes ``ERROR`` at once, the hand's safe action runs there) and counted in
  ``errors``; the step returns.
- The control mode follows the target's (``pipeline.set_mode`` on a change).
- ``SAFE`` → ``ACTIVE`` after the pipeline has run (a resume after a stall, or the first activation after the
  hand held its safe pose) starts the pipeline's resume (:meth:`~.hand_pipeline.HandPipeline.begin_resume`):
  the hand moves from where it is towards the operator's target at no more than ``resume_rate_rad_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from teleimpedance.runtime.hal import DeviceError, DexterousHand, HandCommand, HandState
from teleimpedance.runtime.ports import Authority, Mode, Port

from .hand_pipeline import HandPipeline, HandStepResult
from .hand_pipeline import Mode as ControlMode


@dataclass(frozen=True, slots=True)
class HandTarget:
    """The operator's newest target for the hand (what a master's hand command carries)."""

    positions: np.ndarray  # (6,) rad, Inspire order
    mode: ControlMode = "position"
    max_forces: np.ndarray | None = None  # (6,) N, position mode only
    torques: np.ndarray | None = None  # (6,) N·m, position mode only
    speeds: np.ndarray | None = None  # (6,) 0..1, position mode only
    source_ns: int = 0  # when the operator's reading behind it was taken (the master's clock)


class HandControl:
    """The hand task (see the module docstring)."""

    def __init__(
        self,
        hand: DexterousHand,
        pipeline: HandPipeline,
        *,
        target: Port[HandTarget],
        authority: Authority,
        clock: Callable[[], int] = time.monotonic_ns,
        name: str = "hand",
    ) -> None:
        self.name = name
        self.hand = hand
        self.pipeline = pipeline
        self.target = target
        self.authority = authority
        self.clock = clock
        self.state: Port[HandState] = Port("hand_state")
        self.result: Port[HandStepResult] = Port("hand_result")
        self.sent: Port[HandCommand] = Port("hand_sent")
        self.applied: Port[int] = Port("target_applied")
        self.safe_command: HandCommand | None = None
        self.errors = 0
        self._mode = Mode.SAFE
        self._applied_count = target.count

    def step(self, now_ns: int, period_s: float) -> None:
        mode = self.authority.mode
        if mode == Mode.ERROR:
            self._mode = mode
            return
        hand = self.hand
        try:
            state = hand.read()
            self.state.write(state, now_ns)
            if self.safe_command is None or (mode == Mode.SAFE and self._mode != Mode.SAFE):
                self.safe_command = hand.safe_command()  # latched: the hold pose of this moment
            if mode == Mode.ACTIVE and self._mode == Mode.SAFE and self.pipeline.steps:
                self.pipeline.begin_resume()  # from the safe pose to the target at the resume rate, no step
            self._mode = mode
            target = self.target.value if mode == Mode.ACTIVE else None
            pipeline = self.pipeline
            if target is not None and target.mode != pipeline.mode:
                pipeline.set_mode(target.mode)
            result = pipeline.update(
                state, self.safe_command.positions if target is None else target.positions, now_ns, period_s
            )
            self.result.write(result, now_ns)
            assert result.command is not None  # update() sets the command on every path
            if target is None:
                cmd = self.safe_command
            elif pipeline.mode == "position":
                cmd = HandCommand(result.command.positions, target.max_forces, target.torques, target.speeds)
            else:
                cmd = result.command
            self.sent.write(hand.write(cmd), now_ns)
        except DeviceError as exc:
            self.errors += 1
            self._mode = Mode.ERROR
            self.authority.device_failed(hand, str(exc), now_ns)
            return
        if target is not None and self._applied_count != self.target.count:
            self._applied_count = self.target.count
            self.applied.write(self._applied_count, self.clock())

    def hold_safe(self, now_ns: int) -> HandCommand:
        """Write the safe command once more (the latched one; latched now if none yet): the stop of a loop.
        Raises what the hand raises."""
        if self.safe_command is None:
            self.safe_command = self.hand.safe_command()
        sent = self.hand.write(self.safe_command)
        self.sent.write(sent, now_ns)
        self._mode = Mode.SAFE
        return sent
