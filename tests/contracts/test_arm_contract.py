"""Arm contract: Cartesian state in SI units, impedance targets clipped, NaN holds the pose."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.runtime.hal import Arm, ArmCommand, CommandRejected

from .lifecycle_checks import activate, check_lifecycle


def test_identity_and_lifecycle(arm_subject):
    arm = arm_subject.device
    assert isinstance(arm, Arm) and arm.kind == "arm"
    check_lifecycle(arm, lambda: arm.write(ArmCommand(np.array([0.3, 0.0, 0.3]))))


def test_state_shapes(arm_subject):
    arm = activate(arm_subject)
    arm_subject.advance(0.01)
    s = arm.read()
    assert s.position.shape == (3,) and s.rotation.shape == (3, 3)
    assert s.velocity.shape == (6,) and s.wrench.shape == (6,)
    np.testing.assert_allclose(s.rotation @ s.rotation.T, np.eye(3), atol=1e-6)


def test_targets_are_clipped_to_workspace_and_stiffness_limits(arm_subject):
    arm = activate(arm_subject)
    lo, hi = arm.workspace
    sent = arm.write(ArmCommand(hi + 10.0, stiffness=np.full(6, 1e9)))
    np.testing.assert_allclose(sent.position, hi)
    np.testing.assert_allclose(sent.stiffness, arm.max_stiffness)
    sent = arm.write(ArmCommand(lo - 10.0, stiffness=np.full(6, -5.0)))
    np.testing.assert_allclose(sent.position, lo)
    np.testing.assert_allclose(sent.stiffness, 0.0)


def test_nan_holds_the_pose_at_safe_stiffness(arm_subject):
    arm = activate(arm_subject)
    here = arm.read().position
    sent = arm.write(ArmCommand(np.array([np.nan, 0, 0])))
    np.testing.assert_allclose(sent.position, here, atol=1e-3)
    np.testing.assert_allclose(sent.stiffness, arm.safe_stiffness)
    assert arm.faults["command_rejected"] == 1


def test_reused_buffers_cannot_change_what_was_sent_or_the_hold_pose(arm_subject):
    arm = activate(arm_subject)
    pos, rot, k = np.array([0.3, 0.0, 0.3]), np.eye(3), np.full(6, 100.0)
    sent = arm.write(ArmCommand(pos, rot, k))
    for mine, theirs in ((sent.position, pos), (sent.rotation, rot), (sent.stiffness, k)):
        assert not np.shares_memory(mine, theirs)
    state = arm.read()
    here = state.position.copy()
    state.position[:] = np.nan  # a caller scribbling on its reading must not become the hold target
    safe = arm.write(ArmCommand(np.array([np.nan, 0.0, 0.0])))
    np.testing.assert_allclose(safe.position, here)
    assert np.isfinite(safe.rotation).all()


def _malformed_arm_commands():
    pos = np.array([0.3, 0.0, 0.3])
    return {
        "None": None,
        "a bare array": pos.copy(),
        "string position": ArmCommand("abc"),
        "string rotation": ArmCommand(pos.copy(), rotation="identity"),
        "rotation 3-vector": ArmCommand(pos.copy(), rotation=np.zeros(3)),
        "short stiffness": ArmCommand(pos.copy(), stiffness=[1.0, 2.0]),
        "string damping": ArmCommand(pos.copy(), damping="critical"),
    }


def test_malformed_commands_are_typed_rejections_never_bare_errors(arm_subject):
    arm = activate(arm_subject)
    here = arm.read().position
    for n, (what, cmd) in enumerate(_malformed_arm_commands().items(), start=1):
        sent = arm.write(cmd)
        np.testing.assert_allclose(sent.position, here, atol=1e-3, err_msg=what)
        np.testing.assert_allclose(sent.stiffness, arm.safe_stiffness, err_msg=what)
        assert arm.faults["command_rejected"] == n, what
    arm.strict = True
    for cmd in _malformed_arm_commands().values():
        with pytest.raises(CommandRejected):
            arm.write(cmd)


# ------------------------------------------------------------------------------------------- joint commands
def test_joint_commands_are_clipped_and_reach_the_joints(arm_subject):
    from teleimpedance.runtime.hal import JointCommand

    arm = activate(arm_subject)
    assert {"joints", "gripper"} <= arm.capabilities and arm.n_joints == len(arm.read().joints)
    lo, hi = arm.joint_limits
    sent = arm.write_joints(JointCommand(hi + 1.0, stiffness=np.full(arm.n_joints, 1e9), gripper=3.0))
    np.testing.assert_allclose(sent.positions, hi)
    np.testing.assert_allclose(sent.stiffness, arm.max_joint_stiffness)
    assert sent.gripper == 1.0
    target = lo + 0.45 * (hi - lo)
    sent = arm.write_joints(JointCommand(target, gripper=0.25))
    np.testing.assert_allclose(sent.stiffness, arm.joint_stiffness)
    assert not np.shares_memory(sent.positions, target)
    arm_subject.advance(2.0)
    state = arm.read()
    np.testing.assert_allclose(state.joints, target, atol=0.02)
    assert state.gripper == pytest.approx(0.25, abs=1e-9)


def test_a_malformed_joint_command_sends_the_safe_command(arm_subject):
    from teleimpedance.runtime.hal import JointCommand

    arm = activate(arm_subject)
    here = arm.read().position
    for n, cmd in enumerate(
        (None, JointCommand(np.zeros(2)), JointCommand("abc"), JointCommand(np.full(arm.n_joints, np.nan))), start=1
    ):
        sent = arm.write_joints(cmd)
        np.testing.assert_allclose(sent.position, here, atol=1e-3)
        np.testing.assert_allclose(sent.stiffness, arm.safe_stiffness)
        assert arm.faults["command_rejected"] == n
    arm.strict = True
    with pytest.raises(CommandRejected):
        arm.write_joints(JointCommand(np.zeros(2)))
