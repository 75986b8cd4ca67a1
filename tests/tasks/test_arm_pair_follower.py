"""The arm-pair follower task on memory arms (joints mirror commands at once): rate-limited targets, hold when
switched off, the joint hold when safe, failures to the authority."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.hal_sim.memory import MemoryArm
from teleimpedance.runtime.hal import DeviceUnavailable
from teleimpedance.runtime.ports import FixedAuthority, Mode, Port
from teleimpedance.tasks.arm_pair_follower import ArmPairFollower, PairTarget

DT = 0.01


class Switchable(FixedAuthority):
    def set(self, mode: Mode) -> None:
        self._mode = mode


def _pair(max_speed: float = 1.0):
    arms = (MemoryArm(), MemoryArm())
    for a in arms:
        a.configure()
        a.activate()
    command: Port[PairTarget] = Port("command")
    auth = Switchable()
    follower = ArmPairFollower(arms, command=command, authority=auth, max_joint_speed=max_speed)
    return arms, command, auth, follower


def _goal(value: float, engaged: bool = True, grippers=(1.0, 0.0)) -> PairTarget:
    return PairTarget(np.full((2, 6), value), grippers, engaged)


def test_targets_move_towards_the_command_at_the_speed_limit():
    arms, command, _, f = _pair(max_speed=1.0)
    command.write(_goal(0.5), 0)
    for k in range(1, 31):
        f.step(k, DT)
        expected = min(0.5, k * 1.0 * DT)
        np.testing.assert_allclose(arms[0].joints, expected, atol=1e-12)
        np.testing.assert_allclose(arms[1].joints, expected, atol=1e-12)
    assert arms[0].gripper == 1.0 and arms[1].gripper == 0.0
    assert f.engaged and f.commands_taken == 1 and f.applied.count == 1
    right, left = f.state.value
    np.testing.assert_allclose(right.joints, 0.3, atol=1e-12)  # the states read after the tick's write
    np.testing.assert_allclose(left.joints, 0.3, atol=1e-12)


def test_targets_never_wind_up_past_the_joint_limits():
    arms, command, _, f = _pair(max_speed=100.0)
    command.write(_goal(10.0), 0)
    for k in range(5):
        f.step(k, DT)
    np.testing.assert_allclose(f.targets, np.pi)  # the memory arm's limits
    command.write(_goal(0.0), 5)
    f.step(5, DT)
    np.testing.assert_allclose(arms[0].joints, np.pi - 100.0 * DT)  # back from the limit at once


def test_switched_off_the_arms_hold_and_nothing_is_written():
    arms, command, _, f = _pair(max_speed=1.0)
    command.write(_goal(0.2), 0)
    for k in range(30):
        f.step(k, DT)
    n = len(arms[0].joint_sent)
    command.write(_goal(-1.0, engaged=False, grippers=(0.0, 1.0)), 30)
    for k in range(30, 60):
        f.step(k, DT)
    assert len(arms[0].joint_sent) == n and not f.engaged
    np.testing.assert_allclose(arms[0].joints, 0.2)
    assert arms[0].gripper == 1.0  # the grippers hold too


def test_safe_holds_the_measured_joints_once_and_active_restarts_from_them():
    arms, command, auth, f = _pair(max_speed=1.0)
    command.write(_goal(0.4), 0)
    for k in range(20):
        f.step(k, DT)
    here = arms[0].joints.copy()
    auth.set(Mode.SAFE)
    f.step(20, DT)
    sent = len(arms[0].joint_sent)
    np.testing.assert_allclose(arms[0].joint_sent[-1].positions, here)  # a joint hold where it was
    f.step(21, DT)
    assert len(arms[0].joint_sent) == sent  # once
    command.write(_goal(0.4), 22)  # commands during safe are not applied
    f.step(22, DT)
    assert len(arms[0].joint_sent) == sent
    auth.set(Mode.ACTIVE)
    f.step(23, DT)
    np.testing.assert_allclose(arms[0].joints, here + 1.0 * DT)  # resumes from the measured joints


def test_an_arm_that_fails_is_reported_and_the_task_stops_writing():
    arms, command, auth, f = _pair()
    command.write(_goal(0.1), 0)
    f.step(0, DT)

    def broken():
        raise DeviceUnavailable("arm/memory: gone")

    arms[1]._read_raw = broken
    f.step(1, DT)
    assert auth.mode == Mode.ERROR and f.errors == 1
    assert auth.failures[0][0] is arms[1] and "gone" in auth.failures[0][1]
    n = len(arms[0].joint_sent)
    f.step(2, DT)
    assert len(arms[0].joint_sent) == n


def test_arms_without_joint_control_are_refused():
    arm = MemoryArm()
    arm.capabilities = frozenset()  # a Cartesian-only arm
    with pytest.raises(ValueError, match="no joint commands"):
        ArmPairFollower((arm, MemoryArm()), command=Port("c"), authority=FixedAuthority())
