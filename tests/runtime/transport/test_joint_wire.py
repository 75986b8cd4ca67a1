"""The joint_command and joint_state messages: round trips, optional angles, non-finite values dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleimpedance.runtime.transport import keys, wire


def _roundtrip(msg):
    payload = wire.encode(msg, source=9, seq=3, send_ns=77)
    assert len(payload) == msg.layout.size
    got = wire.Decoder(msg.msg_type).decode(payload)
    assert got is not None
    return got[1]


def test_joint_command_round_trip_in_f32():
    right, left = np.linspace(-1, 1, 6), np.linspace(0.5, -0.5, 6)
    angles = np.arange(12) / 10
    msg = wire.JointCommandMsg(
        right,
        left,
        (1.0, 0.25),
        angles=angles,
        engaged=True,
        tracked=wire.TRACKED_LEFT_ARM,
        frame_seq=42,
        source_ns=123,
    )
    got = _roundtrip(msg)
    np.testing.assert_allclose(got.right, right, rtol=1e-7)
    np.testing.assert_allclose(got.left, left, rtol=1e-7)
    np.testing.assert_allclose(got.angles, angles, rtol=1e-7)
    assert got.grippers == (1.0, 0.25) and got.engaged is True and got.tracked == 2
    assert got.frame_seq == 42 and got.source_ns == 123
    assert _roundtrip(wire.JointCommandMsg(right, left, (0.0, 0.0))).angles == (0.0,) * 12  # angles optional


def test_joint_state_round_trip():
    z = np.zeros(6)
    msg = wire.JointStateMsg(z + 0.1, z - 0.1, z + 0.2, z - 0.2, (0.5, 0.0), engaged=True, cmd_seq=7, mode=0)
    got = _roundtrip(msg)
    assert got.engaged is True and got.cmd_seq == 7 and got.mode == wire.FollowerMode.ACTIVE
    np.testing.assert_allclose(got.right_target, 0.2, rtol=1e-7)


@pytest.mark.parametrize("field", ["right", "left", "grippers", "angles"])
def test_a_non_finite_target_drops_the_command(field):
    values = {"right": np.zeros(6), "left": np.zeros(6), "grippers": (0.0, 0.0), "angles": np.zeros(12)}
    bad = np.array(values[field], dtype=float)
    bad[0] = math.nan
    values[field] = bad
    msg = wire.JointCommandMsg(values["right"], values["left"], values["grippers"], angles=values["angles"])
    decoder = wire.Decoder(wire.MsgType.JOINT_COMMAND)
    assert decoder.decode(wire.encode(msg, source=1, seq=1, send_ns=1)) is None
    assert decoder.dropped["value"] == 1


def test_the_streams_are_the_masters_and_the_followers():
    assert keys.key("r", "master", "joint_command") == "teleimpedance/r/master/joint_command"
    assert keys.STREAMS["joint_state"].publisher == "follower"
    with pytest.raises(ValueError, match="published by the master"):
        keys.key("r", "follower", "joint_command")
