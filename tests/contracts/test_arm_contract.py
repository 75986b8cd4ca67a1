"""Arm contract: Cartesian state in SI units, impedance targets clipped, NaN holds the pose."""
from __future__ import annotations

import numpy as np

from teleimpedance.runtime.hal import Arm, ArmCommand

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
