"""The wire codec against hand-written bytes (docs/protocol.md §6) and every way a payload can be bad."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleimpedance.runtime.transport import wire

# docs/protocol.md §6, typed in by hand from the byte table (not produced by the codec).
EXAMPLE_COMMAND = bytes.fromhex(
    "54 49 01 01 04 03 02 01  01 00 00 00 00 00 00 00"
    "00 ca 9a 3b 00 00 00 00  c0 87 8b 3b 00 00 00 00"
    "00 00 00 00 00 00 00 3f  00 00 00 3f 00 00 00 3f"
    "00 00 00 3f 00 00 80 3e  00 00 00 00".replace(" ", "")
) + bytes(132 - 60)


def test_example_command_bytes_match_the_document():
    msg = wire.HandCommandMsg(positions=np.array([0.5, 0.5, 0.5, 0.5, 0.25, 0.0]), source_ns=999_000_000)
    payload = wire.encode(msg, source=0x01020304, seq=1, send_ns=1_000_000_000)
    assert len(EXAMPLE_COMMAND) == 132
    assert payload == EXAMPLE_COMMAND


def test_example_command_decodes_to_its_fields():
    header, msg = wire.Decoder(wire.MsgType.HAND_COMMAND).decode(EXAMPLE_COMMAND)
    assert header == wire.Header(1, 1, 0x01020304, 1, 1_000_000_000)
    assert msg.source_ns == 999_000_000
    assert msg.mode == wire.ControlMode.POSITION
    assert list(msg.positions) == [0.5, 0.5, 0.5, 0.5, 0.25, 0.0]
    assert msg.max_forces is None and msg.torques is None and msg.speeds is None


def test_optional_fields_follow_their_valid_bits():
    payload = bytearray(EXAMPLE_COMMAND)
    payload[33] = 0b101  # max_forces and speeds valid
    payload[60:64] = struct.pack("<f", 2.5)  # max_forces[0]
    payload[108:112] = struct.pack("<f", 3.0)  # speeds[0]
    payload[84:88] = struct.pack("<f", 9.0)  # torques[0], not valid: must be ignored
    _, msg = wire.Decoder(wire.MsgType.HAND_COMMAND).decode(bytes(payload))
    assert msg.max_forces[0] == 2.5 and msg.speeds[0] == 3.0
    assert msg.torques is None


def test_pong_bytes_by_hand():
    # header: TI v1 type 7, source 0xAABBCCDD, seq 5, send_ns (t2) 300; body: ping_source 0x11, reserved,
    # ping_seq 9, t0 100, t1 200.
    raw = (
        b"TI\x01\x07"
        + bytes.fromhex("ddccbbaa")
        + (5).to_bytes(8, "little")
        + (300).to_bytes(8, "little")
        + (0x11).to_bytes(4, "little")
        + bytes(4)
        + (9).to_bytes(8, "little")
        + (100).to_bytes(8, "little")
        + (200).to_bytes(8, "little")
    )
    assert len(raw) == 56
    header, pong = wire.Decoder(wire.MsgType.PONG).decode(raw)
    assert header.source == 0xAABBCCDD and header.seq == 5 and header.send_ns == 300
    assert (pong.ping_source, pong.ping_seq, pong.ping_send_ns, pong.ping_recv_ns) == (0x11, 9, 100, 200)
    assert wire.encode(pong, source=0xAABBCCDD, seq=5, send_ns=300) == raw


def test_sizes_are_the_documented_ones():
    assert wire.HEADER_SIZE == 24
    assert {wire.MsgType(t).name: s for t, s in wire.SIZES.items()} == {
        "HAND_COMMAND": 132,
        "HAND_STATE": 272,
        "FEEDBACK": 192,
        "EMG_STIFFNESS": 64,
        "STATUS": 88,
        "PING": 24,
        "PONG": 56,
        "ARM_COMMAND": 136,
        "ARM_STATE": 228,
        "MYO_COMMAND": 100,
        "DUAL_ARM_STATE": 208,
        "JOINT_COMMAND": 148,
        "JOINT_STATE": 212,
    }


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"", "size"),
        (b"garbage", "size"),
        (b"\xff" * 132, "magic"),
        (EXAMPLE_COMMAND[:131], "size"),  # truncated by one byte
        (EXAMPLE_COMMAND + b"\0", "size"),  # one byte too many
        (EXAMPLE_COMMAND[:2] + b"\x02" + EXAMPLE_COMMAND[3:], "version"),
        (EXAMPLE_COMMAND[:3] + b"\x02" + EXAMPLE_COMMAND[4:], "type"),
        (EXAMPLE_COMMAND[:36] + struct.pack("<f", math.nan) + EXAMPLE_COMMAND[40:], "value"),
        (EXAMPLE_COMMAND[:36] + struct.pack("<f", math.inf) + EXAMPLE_COMMAND[40:], "value"),
        (EXAMPLE_COMMAND[:32] + b"\x09" + EXAMPLE_COMMAND[33:], "value"),  # unknown control mode
    ],
)
def test_bad_payloads_are_dropped_and_counted_by_reason(payload, reason):
    d = wire.Decoder(wire.MsgType.HAND_COMMAND)
    assert d.decode(payload) is None
    assert dict(d.dropped) == {reason: 1}
    assert d.decoded == 0
    assert d.last_problem


def test_a_nan_in_an_invalid_optional_field_still_drops_the_command():
    # Senders must write zeros in invalid fields; a NaN there is a malformed payload, not a value to ignore.
    payload = EXAMPLE_COMMAND[:84] + struct.pack("<f", math.nan) + EXAMPLE_COMMAND[88:]
    d = wire.Decoder(wire.MsgType.HAND_COMMAND)
    assert d.decode(payload) is None and d.dropped["value"] == 1


def test_state_round_trip_keeps_nan_as_no_value():
    msg = wire.HandStateMsg(
        positions=np.arange(6) * 0.1,
        velocities=np.zeros(6),
        forces=np.full(6, 0.5),
        stamp_ns=7,
        mode=wire.FollowerMode.ACTIVE,
        safe_reason=0,
        contact=0b101,
        cmd_seq=42,
        commands_gaps=3,
        watchdog_trips=1,
    )
    _header, back = wire.Decoder(wire.MsgType.HAND_STATE).decode(wire.encode(msg, source=1, seq=2, send_ns=3))
    assert back.cmd_seq == 42 and back.contact == 0b101 and back.mode == 0 and back.commands_gaps == 3
    assert np.allclose(back.positions, np.arange(6) * 0.1, atol=1e-7)
    assert np.isnan(back.f_ref).all() and np.isnan(back.k_s).all()


def test_feedback_round_trip():
    msg = wire.FeedbackMsg(
        force_feedback=np.array([0.0, 0.25, 0.5, 0.75, 1.0]),
        contact=0b00011,
        vib_count=(1, 2, 0, 0, 0, 0, 0, 65535),
        vib_amplitude=np.full(8, 0.5),
        vib_duration=np.full(8, 0.1),
        vib_onset_ns=(10, 20, 0, 0, 0, 0, 0, 2**63),
    )
    raw = wire.encode(msg, source=1, seq=1, send_ns=1)
    assert len(raw) == 192
    assert raw[48:50] == b"\x01\x00" and raw[62:64] == b"\xff\xff"  # vib_count[0] and [7]
    _, back = wire.Decoder(wire.MsgType.FEEDBACK).decode(raw)
    assert back.vib_count == msg.vib_count and back.vib_onset_ns == msg.vib_onset_ns
    assert list(back.force_feedback) == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_every_type_is_rejected_on_every_other_decoder():
    samples = {
        wire.MsgType.HAND_COMMAND: wire.HandCommandMsg(np.zeros(6)),
        wire.MsgType.HAND_STATE: wire.HandStateMsg(np.zeros(6), np.zeros(6), np.zeros(6)),
        wire.MsgType.FEEDBACK: wire.FeedbackMsg(np.zeros(5)),
        wire.MsgType.EMG_STIFFNESS: wire.EmgStiffnessMsg(0.5, np.ones(6)),
        wire.MsgType.STATUS: wire.StatusMsg(role=wire.Role.MASTER),
        wire.MsgType.PING: wire.PingMsg(),
        wire.MsgType.PONG: wire.PongMsg(1, 2, 3, 4),
    }
    for t, msg in samples.items():
        raw = wire.encode(msg, source=9, seq=1, send_ns=1)
        for other in wire.MsgType:
            d = wire.Decoder(other)
            got = d.decode(raw)
            if other == t:
                assert got is not None and got[0].msg_type == t
            else:
                assert got is None and d.dropped["type"] == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.sampled_from(list(wire.MsgType)))
def test_decoder_never_raises(payload, msg_type):
    d = wire.Decoder(msg_type)
    got = d.decode(payload)
    assert (got is None) == (d.dropped_total == 1)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 300), st.integers(0, 255), st.sampled_from(list(wire.MsgType)))
def test_decoder_survives_corrupted_valid_payloads(pos, value, msg_type):
    raw = bytearray(wire.encode(wire.HandCommandMsg(np.full(6, 0.3)), source=1, seq=1, send_ns=1))
    if pos < len(raw):
        raw[pos] = value
    d = wire.Decoder(msg_type)
    d.decode(bytes(raw))
    assert d.decoded + d.dropped_total == 1


def _body_bytes(msg):
    return wire.encode(msg, source=1, seq=1, send_ns=1)


Z6, NAN6 = np.zeros(6), np.full(6, np.nan)


@pytest.mark.parametrize(
    "msg, problem",
    [
        (wire.HandStateMsg(Z6, Z6, Z6, mode=3), "unknown follower mode 3"),
        (wire.HandStateMsg(Z6, Z6, Z6, safe_reason=6), "unknown safe reason 6"),
        (wire.HandStateMsg(Z6, Z6, Z6, control_mode=3), "unknown control mode 3"),
        (wire.HandStateMsg(Z6, NAN6, Z6), "non-finite position, velocity or force in a hand state"),
        (wire.FeedbackMsg(np.array([0, 0, np.inf, 0, 0])), "non-finite force-feedback level or vibration"),
        (
            wire.FeedbackMsg(np.zeros(5), vib_duration=np.full(8, np.nan)),
            "non-finite force-feedback level or vibration",
        ),
        (wire.ArmStateMsg(np.zeros(3), np.eye(3), Z6, NAN6, Z6), "non-finite value in an arm state"),
        (wire.ArmStateMsg(np.zeros(3), np.eye(3), Z6, Z6, Z6, mode=9), "unknown follower mode 9"),
    ],
)
def test_states_and_feedback_a_daemon_acts_on_must_hold_known_enums_and_finite_floats(msg, problem):
    d = wire.Decoder(msg.msg_type)
    assert d.decode(_body_bytes(msg)) is None
    assert d.dropped == {"value": 1} and d.last_problem.startswith(problem) and d.decoded == 0


def test_optional_nan_fields_of_a_hand_state_are_still_no_value():
    d = wire.Decoder(wire.MsgType.HAND_STATE)
    assert d.decode(_body_bytes(wire.HandStateMsg(Z6, Z6, Z6, torques=None, f_ref=None))) is not None


def test_a_rejected_message_moves_from_decoded_to_dropped():
    d = wire.Decoder(wire.MsgType.PING)
    assert d.decode(_body_bytes(wire.PingMsg())) is not None and d.decoded == 1
    d.reject("age", "send_ns far away")
    assert d.decoded == 0 and d.dropped == {"age": 1} and d.dropped_total == 1 and "age" in wire.DROP_REASONS
