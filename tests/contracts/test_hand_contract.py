"""DexterousHand contract, run against every implementation (memory, sim, inspire over its emulator, ...)."""
from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.runtime.hal import HAND_JOINT_NAMES, CommandRejected, DexterousHand, HandCommand, flags

from .lifecycle_checks import activate, check_lifecycle


def test_identity_and_limits(hand_subject):
    hand = hand_subject.device
    assert isinstance(hand, DexterousHand) and hand.kind == "hand"
    assert tuple(hand.joint_names) == HAND_JOINT_NAMES
    lower, upper = hand.limits
    assert lower.shape == (6,) and upper.shape == (6,)
    assert (lower < upper).all()
    assert (upper - lower).max() < 2 * np.pi  # radians, not degrees or counts
    assert hand.capabilities <= {"position", "force_limited_position", "torque"}
    assert "position" in hand.capabilities


def test_lifecycle(hand_subject):
    hand = hand_subject.device
    check_lifecycle(hand, lambda: hand.write(HandCommand(hand.limits.lower.copy())))


def test_read_gives_si_state_with_monotonic_stamps(hand_subject):
    hand = activate(hand_subject)
    s1 = hand.read()
    hand_subject.advance(0.01)
    s2 = hand.read()
    for s in (s1, s2):
        assert s.positions.shape == (6,) and s.velocities.shape == (6,) and s.forces.shape == (6,)
        assert np.isfinite(s.positions).all() and np.isfinite(s.forces).all()
        assert (s.positions >= hand.limits.lower - 1e-9).all() and (s.positions <= hand.limits.upper + 1e-9).all()
        assert (s.forces >= hand.force_range[0]).all() and (s.forces <= hand.force_range[1]).all()
    assert s2.stamp_ns >= s1.stamp_ns


def test_write_clips_to_limits_and_returns_what_was_sent(hand_subject):
    hand = activate(hand_subject)
    lower, upper = hand.limits
    sent = hand.write(HandCommand(positions=upper + 1.0, max_forces=np.full(6, 1e6), speeds=np.full(6, 1e6)))
    np.testing.assert_allclose(sent.positions, upper)
    np.testing.assert_allclose(sent.max_forces, hand.max_force)
    np.testing.assert_allclose(sent.speeds, hand.max_speed)
    sent = hand.write(HandCommand(positions=lower - 1.0, max_forces=np.full(6, -3.0)))
    np.testing.assert_allclose(sent.positions, lower)
    np.testing.assert_allclose(sent.max_forces, 0.0)


def test_torques_saturate_or_are_refused_without_the_capability(hand_subject):
    hand = activate(hand_subject)
    before = hand.faults["torque_unsupported"]
    sent = hand.write(HandCommand(hand.limits.lower.copy(), torques=np.full(6, 1e3)))
    if "torque" in hand.capabilities:
        np.testing.assert_allclose(sent.torques, hand.max_torque)
    else:
        assert sent.torques is None
        assert hand.faults["torque_unsupported"] == before + 1


def test_nan_commands_are_not_sent_counted_and_the_last_safe_command_is_kept(hand_subject):
    hand = activate(hand_subject)
    mid = (hand.limits.lower + hand.limits.upper) / 2
    good = hand.write(HandCommand(mid.copy()))
    bad = mid.copy()
    bad[2] = np.nan
    sent = hand.write(HandCommand(bad))
    np.testing.assert_allclose(sent.positions, good.positions)
    assert hand.faults["command_rejected"] == 1
    sent = hand.write(HandCommand(mid.copy(), max_forces=np.array([1, 1, np.inf, 1, 1, 1.0])))
    np.testing.assert_allclose(sent.positions, good.positions)
    assert hand.faults["command_rejected"] == 2
    sent = hand.write(HandCommand(np.zeros(5)))  # wrong shape: also a counted drop
    np.testing.assert_allclose(sent.positions, good.positions)
    assert hand.faults["command_rejected"] == 3


def test_strict_mode_raises_a_typed_error(hand_subject):
    hand = activate(hand_subject)
    hand.strict = True
    with pytest.raises(CommandRejected):
        hand.write(HandCommand(np.full(6, np.nan)))


def test_deactivate_runs_the_safe_action(hand_subject):
    hand = activate(hand_subject)
    hand.write(HandCommand(hand.limits.upper.copy()))
    hand.deactivate()
    assert hand.state == "inactive"
    assert hand.safe_command().positions.shape == (6,)


def test_fail_enters_error_and_configure_recovers(hand_subject):
    hand = activate(hand_subject)
    hand.fail("test fault")
    assert hand.state == "error" and hand.error_reason == "test fault"
    hand.configure()
    assert hand.state == "inactive"


def test_flags_module_names_bits():
    assert flags.describe(flags.CLAMPED | flags.NONFINITE) == ["clamped", "nonfinite"]


def test_positions_a_hair_past_a_limit_are_clamped_silently_further_is_flagged():
    from teleimpedance.hal_sim.memory import MemoryHand

    hand = MemoryHand()
    hand.configure()
    lower, upper = hand.limits
    hand.inject(positions=lower - 0.001)
    s = hand.read()
    np.testing.assert_allclose(s.positions, lower)
    assert s.flags == 0 and hand.faults["reading_repaired"] == 0
    hand.inject(positions=upper + 0.1)
    s = hand.read()
    np.testing.assert_allclose(s.positions, upper)
    assert s.flags & flags.CLAMPED and hand.faults["reading_repaired"] == 1
