"""Follower task of teleoperation by posture: joint-space targets for a robot arm pair and its grippers.

Ports: reads ``command`` (the master's newest :class:`PairTarget`) and the
:class:`~teleimpedance.runtime.ports.Authority`'s mode; writes ``state`` ((right, left)
:class:`~teleimpedance.runtime.hal.ArmState`), ``targets`` ((2, 6) joint targets in force, rad) and ``applied``
(value: the ``command`` port count it applied; stamp: the clock time right after those writes).

What must hold every step (each arm read once; written at most once):
- ``ACTIVE`` and the newest command ``engaged``: each arm's joint target moves towards the commanded angles by
  at most ``max_joint_speed · period`` per joint (a first command far from the arm, or a tracker glitch, becomes
  a bounded-speed move, not a jump) and is written with the command's gripper closure
  (:meth:`~teleimpedance.runtime.hal.Arm.write_joints`). On entering ``ACTIVE`` the targets start at the
  measured joints.
- ``ACTIVE`` and not engaged (control switched off by the operator's hand): the targets stay where they are (the
  arms hold; nothing new is written).
- ``SAFE``: on entering it, each arm holds its measured joints (a joint command at the arm's default joint
  stiffness, written once): the pose it had, kept in joint space. The arms' Cartesian hold (the HAL safe action)
  can settle in another elbow configuration of the same end-effector pose; the device's own safe action still
  runs when the device is deactivated, fails or is finalized.
- ``ERROR``: nothing is read or written.
- A :class:`~teleimpedance.runtime.hal.DeviceError` of either arm is reported to the authority.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from teleimpedance.runtime.hal import Arm, ArmState, DeviceError, JointCommand
from teleimpedance.runtime.ports import Authority, Mode, Port


@dataclass(slots=True)
class PairTarget:
    """What the master asks of the arm pair: robot (right, left) joint angles, gripper closures, and whether
    control is on."""

    joints: np.ndarray  # (2, n) rad
    grippers: tuple[float, float]
    engaged: bool


class ArmPairFollower:
    def __init__(
        self,
        arms: tuple[Arm, Arm],
        *,
        command: Port[PairTarget],
        authority: Authority,
        max_joint_speed: float = 1.5,
        clock: Callable[[], int] = time.monotonic_ns,
        name: str = "arms",
    ) -> None:
        if not max_joint_speed > 0:
            raise ValueError("max_joint_speed must be > 0 rad/s")
        for arm in arms:
            if "joints" not in arm.capabilities:
                raise ValueError(f"{arm._name()} takes no joint commands: the arm pair needs two joint-space arms")
        self.name = name
        self.arms = arms
        self.command = command
        self.authority = authority
        self.max_joint_speed = float(max_joint_speed)
        self.clock = clock
        self._command = command.reader()
        self.goal: PairTarget | None = None
        self.state: Port[tuple[ArmState, ArmState]] = Port("arm_pair_state")
        self.targets = np.zeros((2, arms[0].n_joints))
        self.applied: Port[int] = Port("command_applied")
        self.commands_taken = 0
        self.errors = 0
        self.engaged = False
        self._mode = Mode.SAFE
        self._targets_valid = False
        self._busy: Arm = arms[0]  # the arm of the device call in progress (the one to blame if it raises)

    def step(self, now_ns: int, period_s: float) -> None:
        mode = self.authority.mode
        if mode == Mode.ERROR:
            self._mode = mode
            return
        self._busy = self.arms[0]
        try:
            cmd = self._command.take()
            if cmd is not None:
                self.goal = cmd
                self.commands_taken += 1
            if mode == Mode.SAFE:
                if self._mode != Mode.SAFE:
                    self._hold_joints()
            else:
                self._follow(period_s)
                if cmd is not None:
                    self.applied.write(self.command.count, self.clock())
            self._mode = mode
            right, left = self.arms
            self._busy = right
            r = right.read()
            self._busy = left
            self.state.write((r, left.read()), now_ns)
        except DeviceError as exc:
            self.errors += 1
            self._mode = Mode.ERROR
            self.authority.device_failed(self._busy, str(exc), now_ns)

    def _follow(self, period_s: float) -> None:
        if not self._targets_valid:
            st = self.state.value
            for i, arm in enumerate(self.arms):
                self._busy = arm
                joints = st[i].joints if st is not None else None
                self.targets[i] = joints if joints is not None else arm.read().joints
            self._targets_valid = True
        goal = self.goal
        self.engaged = goal is not None and goal.engaged
        if goal is None or not goal.engaged:
            return
        step = self.max_joint_speed * period_s
        self.targets += np.clip(goal.joints - self.targets, -step, step)
        for i, arm in enumerate(self.arms):
            self._busy = arm
            assert arm.joint_limits is not None  # checked at construction (the "joints" capability)
            np.clip(self.targets[i], *arm.joint_limits, out=self.targets[i])  # never wind up past a limit
            arm.write_joints(JointCommand(self.targets[i].copy(), gripper=goal.grippers[i]))

    def _hold_joints(self) -> None:
        for i, arm in enumerate(self.arms):
            self._busy = arm
            joints = arm.read().joints
            assert joints is not None  # an arm with the "joints" capability reports them
            self.targets[i] = joints
            arm.write_joints(JointCommand(joints.copy()))
        self._targets_valid = False
        self.engaged = False

    def hold_safe(self, now_ns: int) -> None:
        """Hold both arms' measured joints once more: the stop of a loop. Raises what an arm raises."""
        self._hold_joints()
        self._mode = Mode.SAFE
