"""The wire protocol: fixed-size little-endian binary payloads, one declaration per message type.

Every payload starts with the 24-byte :data:`HEADER` (magic ``b"TI"``, protocol version, message type, source
id, sequence number, send time in ns on the sender's CLOCK_MONOTONIC), followed by the message body. Each
message class below is the only declaration of its body (see :mod:`.wire_layout`): the codec, the value
checks, the recorder's schemas and the byte tables of ``docs/protocol.md`` (``python -m
teleimpedance.runtime.transport.wire_doc``) all come from it. Another test commands the follower with an
encoder written from the document alone.

What must hold:
- :func:`encode` writes exactly :attr:`Layout.size` bytes, packed once from the message's plain values;
  :func:`encode_into` packs the same bytes into a preallocated buffer (``Struct.pack_into``).
- :meth:`Decoder.decode` never raises on any input: a payload of the wrong size, magic, version or type, or one
  with a value a receiver must not act on (a value that breaks its field's rule: a NaN or infinity in a
  :data:`~.wire_layout.FINITE` field, also one whose valid bit is clear; an enum value that does not exist),
  returns ``None`` and is counted by reason in :attr:`Decoder.dropped`.
- A receiver that refuses a decoded message for a reason only it can judge (its age: see
  :meth:`Decoder.reject`) moves it from ``decoded`` to ``dropped``: every payload is counted exactly once.
- Decoded vectors are tuples of floats (matrices: tuples of rows); optional fields whose valid bit is clear are
  sent as zeros and decoded as ``None``; optional fields without a valid bit are NaN when they have no value.
"""

from __future__ import annotations

import struct
from collections import Counter
from enum import IntEnum
from typing import Any, NamedTuple

from .wire_layout import (
    FINITE,
    Field,
    Floats,
    Layout,
    Matrix,
    OneOf,
    WireMessage,
    counter,
    f32,
    i64,
    pad,
    u8,
    u16,
    u32,
    u64,
    valid_bits,
)

MAGIC = b"TI"
VERSION = 1


class MsgType(IntEnum):
    HAND_COMMAND = 1
    HAND_STATE = 2
    FEEDBACK = 3
    EMG_STIFFNESS = 4
    STATUS = 5
    PING = 6
    PONG = 7
    ARM_COMMAND = 8
    ARM_STATE = 9
    MYO_COMMAND = 10
    DUAL_ARM_STATE = 11
    JOINT_COMMAND = 12
    JOINT_STATE = 13


class ControlMode(IntEnum):
    """How the follower turns a hand command into what it writes to the hand (the paper's three methods)."""

    POSITION = 0  # positions (and optional forces/torques/speeds) are written to the hand as they are
    FIXED_IMPEDANCE = 1  # impedance control towards the commanded positions with a fixed stiffness
    ADAPTIVE_IMPEDANCE = 2  # FL-DCP: stiffness identified after contact, adaptive impedance


class FollowerMode(IntEnum):
    ACTIVE = 0  # fresh commands are applied
    SAFE = 1  # the watchdog holds the hand in its safe state
    ERROR = 2  # the hand failed; the follower keeps publishing but commands nothing


class SafeReason(IntEnum):
    NONE = 0
    NO_COMMAND_YET = 1
    STALE = 2  # newest command older than the watchdog timeout
    MASTER_GONE = 3  # the master's liveliness token disappeared
    DEVICE_ERROR = 4
    STOPPING = 5


class MasterMode(IntEnum):
    """The ``mode`` of a master's status message."""

    RUNNING = 0  # commands are being sent
    ERROR = 1  # a device failed: no more commands (the follower's watchdog makes its device safe)


class MyoDecision(IntEnum):
    """A myoelectric arm's determined motion (Fukuda eq. 16's argmax): the six motions, do nothing, suspend."""

    DO_NOTHING = 0
    OPEN = 1
    CLOSE = 2
    CLOSE_PRONATION = 3
    OPEN_PRONATION = 4
    PRONATION = 5
    SUPINATION = 6
    SUSPEND = 7  # keep the previous motion


class Role(IntEnum):
    MASTER = 0
    FOLLOWER = 1
    PROBE = 2
    RECORDER = 3


# Validity bits of a hand command's optional fields.
HAS_MAX_FORCES = 1 << 0
HAS_TORQUES = 1 << 1
HAS_SPEEDS = 1 << 2
# Validity bits of an arm command's optional fields.
HAS_ROTATION = 1 << 0
HAS_DAMPING = 1 << 1


class Header(NamedTuple):
    version: int
    msg_type: int
    source: int  # sender instance id (random per process), a new source starts a new sequence
    seq: int  # per source and stream, 1, 2, 3, ...
    send_ns: int  # sender's CLOCK_MONOTONIC at encode time


HEADER_FIELDS: tuple[Field, ...] = (
    Field("magic", "2s", 1, "", 'ASCII "TI" (0x54 0x49)', const=MAGIC),
    Field("version", "B", 1, "", f"protocol version, {VERSION}", const=VERSION),
    Field("msg_type", "B", 1, "", "message type (MsgType)", role="type"),
    Field("source", "I", 1, "", "sender instance id, random per process; a new id starts a new sequence"),
    Field("seq", "Q", 1, "", "sequence number per source and key, starting at 1"),
    Field("send_ns", "Q", 1, "ns", "sender's CLOCK_MONOTONIC when the payload was encoded"),
)
HEADER = struct.Struct("<" + "".join(f.struct_code for f in HEADER_FIELDS))
HEADER_SIZE = HEADER.size  # 24

F6 = 6  # hand DOFs, Inspire wire order: little, ring, middle, index, thumb bend, thumb rotation
N_FINGERS = 5  # glove order: thumb, index, middle, ring, pinky
N_VIB = 8  # vibration locations, runtime.hal.glove.VIBRATION_LOCATIONS order

_FOLLOWER_MODE = "FollowerMode: 0 active, 1 safe, 2 error"
_HAL_FLAGS = "HAL reading flags (1 clamped, 2 nonfinite, 4 saturated, 8 stale)"
_STIFFNESS = "Cartesian stiffness diagonal x, y, z, rx, ry, rz"
_REORDERED = (
    "commands dropped as older than or equal to the newest, as jumping implausibly far ahead of it, or from a "
    "second master while the current one is fresh"
)
_BAD = (
    "payloads on the {key} key dropped before the watchdog, every reason of §3: size, magic, version, type, "
    "value and age"
)
_RECEIVED = (
    "{what} on the {key} key that passed every check of §3 (each payload there counts once, here or in "
    "commands_bad), including the ones the watchdog then drops (reordered, foreign, not fresh)"
)
_RECV = (
    "follower clock at the start of the control tick that took that command (not when the ring was drained: a "
    "one-way latency computed from it can read below zero)"
)


class Message(WireMessage, header=HEADER_FIELDS):
    """Any message of this protocol (every payload starts with :data:`HEADER_FIELDS`)."""


class HandCommandMsg(
    Message, msg_type=MsgType.HAND_COMMAND, name="hand_command", nonfinite="non-finite value in a hand command"
):
    source_ns: int = u64("ns", "master CLOCK_MONOTONIC of the glove reading this command comes from", default=0)
    mode: int = u8(
        "",
        "ControlMode: 0 position, 1 fixed impedance, 2 adaptive impedance",
        rule=OneOf(ControlMode),
        default=ControlMode.POSITION,
    )
    valid = valid_bits()
    reserved = pad("H")
    positions: Floats = f32("rad", "desired joint angles from fully open", n=F6, rule=FINITE, kw_only=False)
    max_forces: Floats | None = f32("N", "force limit per DOF", n=F6, rule=FINITE, valid=HAS_MAX_FORCES, default=None)
    torques: Floats | None = f32(
        "N·m", "joint torques, torque mode", n=F6, rule=FINITE, valid=HAS_TORQUES, default=None
    )
    speeds: Floats | None = f32("rad/s", "maximum joint speeds", n=F6, rule=FINITE, valid=HAS_SPEEDS, default=None)


class HandStateMsg(
    Message,
    msg_type=MsgType.HAND_STATE,
    name="hand_state",
    nonfinite="non-finite position, velocity or force in a hand state",
):
    stamp_ns: int = u64("ns", "follower CLOCK_MONOTONIC of the hand reading", default=0)
    cmd_seq: int = u64("", "seq of the newest applied command (0 = none yet)", default=0)
    cmd_source_ns: int = u64("ns", "that command's source_ns, echoed (master clock)", default=0)
    cmd_recv_ns: int = u64("ns", _RECV, default=0)
    cmd_applied_ns: int = u64("ns", "follower clock when the hand write for it returned", default=0)
    mode_since_ns: int = u64("ns", "follower clock of the last change of mode", default=0)
    mode: int = u8("", _FOLLOWER_MODE, rule=OneOf(FollowerMode), default=FollowerMode.SAFE)
    safe_reason: int = u8(
        "",
        "SafeReason: 0 none, 1 no command yet, 2 stale, 3 master gone, 4 device error, 5 stopping",
        rule=OneOf(SafeReason),
        default=SafeReason.NO_COMMAND_YET,
    )
    control_mode: int = u8(
        "", "ControlMode of the newest applied command", rule=OneOf(ControlMode), default=ControlMode.POSITION
    )
    contact: int = u8("", "bit i set: DOF i in contact (force > contact threshold)", default=0)
    hand_flags: int = u32("", _HAL_FLAGS, wraps=True, default=0)
    positions: Floats = f32("rad", "measured joint angles", n=F6, rule=FINITE, kw_only=False)
    velocities: Floats = f32("rad/s", "measured joint velocities", n=F6, rule=FINITE, kw_only=False)
    forces: Floats = f32("N", "fingertip normal forces", n=F6, rule=FINITE, kw_only=False)
    torques: Floats | None = f32(
        "N·m", "torques sent this cycle (NaN when not in torque mode)", n=F6, nan_if_none=True, default=None
    )
    f_ref: Floats | None = f32(
        "N", "F_r: identified reference force (NaN before identification)", n=F6, nan_if_none=True, default=None
    )
    k_ref: Floats | None = f32(
        "", "K_r: identified reference stiffness coefficient 1..5 (NaN before)", n=F6, nan_if_none=True, default=None
    )
    k_s: Floats | None = f32(
        "",
        "K_s: stiffness coefficient the impedance law uses now (NaN in position mode)",
        n=F6,
        nan_if_none=True,
        default=None,
    )
    commands_received: int = counter(_RECEIVED.format(what="hand commands", key="command"), default=0)
    commands_bad: int = counter(_BAD.format(key="command"), default=0)
    commands_gaps: int = counter("commands missing in the sequence", default=0)
    commands_reordered: int = counter(_REORDERED, default=0)
    watchdog_trips: int = counter("active → safe transitions", default=0)
    overruns: int = counter("control loop overruns", default=0)


class FeedbackMsg(
    Message,
    msg_type=MsgType.FEEDBACK,
    name="feedback",
    nonfinite="non-finite force-feedback level or vibration in a feedback message",
):
    force_feedback: Floats = f32(
        "", "brake level 0..1 per finger, thumb → pinky", n=N_FINGERS, rule=FINITE, kw_only=False
    )
    contact: int = u8("", "bit i set: glove finger i (thumb = 0) in contact", default=0)
    reserved = pad("3s")
    vib_count: tuple[int, ...] = u16(
        "", "vibration event counter per location; a change = a new event", n=N_VIB, wraps=True, default=(0,) * N_VIB
    )
    vib_amplitude: Floats = f32(
        "", "newest event's amplitude 0..1 per location", n=N_VIB, rule=FINITE, default=(0.0,) * N_VIB
    )
    vib_duration: Floats = f32(
        "s", "newest event's duration per location", n=N_VIB, rule=FINITE, default=(0.0,) * N_VIB
    )
    vib_onset_ns: tuple[int, ...] = u64(
        "ns", "follower clock of the newest event's cause (contact onset)", n=N_VIB, default=(0,) * N_VIB
    )


class EmgStiffnessMsg(
    Message,
    msg_type=MsgType.EMG_STIFFNESS,
    name="emg_stiffness",
    nonfinite="non-finite value in an EMG stiffness message",
):
    stamp_ns: int = u64("ns", "master clock of the EMG block the estimate comes from", default=0)
    activation: float = f32("", "normalised co-contraction ā, 0..1", rule=FINITE, kw_only=False)
    reserved = pad("I")
    stiffness: Floats = f32("N/m, N·m/rad", _STIFFNESS, n=6, rule=FINITE, kw_only=False)


class StatusMsg(Message, msg_type=MsgType.STATUS, name="status"):
    role: int = u8("", "Role: 0 master, 1 follower, 2 probe, 3 recorder", kw_only=False)
    mode: int = u8(
        "",
        "FollowerMode for the follower; MasterMode for the master: 0 running, 1 error (a device failed, no more "
        "commands)",
        default=0,
    )
    peer_present: bool = u8("", "1 if the other daemon's liveliness token is present", boolean=True, default=False)
    reserved = pad("B")
    rate_hz: float = f32("Hz", "loop base rate", default=0.0)
    ticks: int = u64("", "loop ticks so far", default=0)
    overruns: int = counter("loop overruns", default=0)
    bad_payloads: int = counter("payloads dropped on every subscribed key", default=0)
    period_p50: float = f32("µs", "tick period median (recent window)", default=float("nan"))
    period_p99: float = f32("µs", "tick period 99th percentile (recent window)", default=float("nan"))
    period_max: float = f32("µs", "tick period maximum since start", default=float("nan"))
    work_p99: float = f32(
        "µs", "control work per tick (link + hand or glove task), 99th percentile", default=float("nan")
    )
    rtt_p50: float = f32("µs", "ping round trip median (NaN without samples)", default=float("nan"))
    rtt_p99: float = f32("µs", "ping round trip 99th percentile", default=float("nan"))
    offset_ns: int = i64(
        "ns",
        "the peer's clock minus own clock, from the minimum-RTT ping: on a follower the master in control (the "
        "source of its current commands), on a master the follower that answered its pings last; 0 while unknown",
        default=0,
    )
    age_p50: float = f32("µs", "age of received control messages, median", default=float("nan"))
    age_p99: float = f32("µs", "age of received control messages, 99th percentile", default=float("nan"))


class PingMsg(Message, msg_type=MsgType.PING, name="ping"):
    pass


class PongMsg(Message, msg_type=MsgType.PONG, name="pong"):
    ping_source: int = u32("", "the ping's source id (a pinger keeps only its own pongs)", kw_only=False)
    clock_domain: int = u32(
        "",
        "the responder's clock domain (transport/clock_domain.py: boot id and time namespace; 0 unknown): a pinger "
        "in the same domain reads the same CLOCK_MONOTONIC and takes the offset as 0 within the estimate's bound",
        default=0,
    )
    ping_seq: int = u64("", "the ping's seq", kw_only=False)
    ping_send_ns: int = u64("ns", "t0: the ping's send_ns (pinger clock)", kw_only=False)
    ping_recv_ns: int = u64("ns", "t1: when the responder took the ping (responder clock)", kw_only=False)


# header send_ns of a pong is t2 (responder clock when the pong was encoded).


class ArmCommandMsg(
    Message, msg_type=MsgType.ARM_COMMAND, name="arm_command", nonfinite="non-finite value in an arm command"
):
    """Arm impedance target (tele-impedance): ``runtime.hal.ArmCommand`` on the wire, plus the ā it came from."""

    source_ns: int = u64("ns", "master CLOCK_MONOTONIC of the stylus reading this command comes from", default=0)
    valid = valid_bits()
    reserved = pad("3s")
    activation: float = f32(
        "", "operator stiffness ā the stiffness was mapped from (for records)", rule=FINITE, default=0.0
    )
    position: Floats = f32("m", "end-effector target x, y, z in the arm's base frame", n=3, rule=FINITE, kw_only=False)
    rotation: Matrix | None = f32(
        "",
        "target orientation, 3 x 3 row-major; not valid: the follower keeps its orientation target",
        n=9,
        shape=(3, 3),
        rule=FINITE,
        valid=HAS_ROTATION,
        default=None,
    )
    stiffness: Floats = f32("N/m, N·m/rad", _STIFFNESS, n=6, rule=FINITE, kw_only=False)
    damping: Floats | None = f32(
        "N·s/m, N·m·s/rad",
        "Cartesian damping diagonal; not valid: 2 sqrt(K)",
        n=6,
        rule=FINITE,
        valid=HAS_DAMPING,
        default=None,
    )


class ArmStateMsg(Message, msg_type=MsgType.ARM_STATE, name="arm_state", nonfinite="non-finite value in an arm state"):
    stamp_ns: int = u64("ns", "follower CLOCK_MONOTONIC of the arm reading", default=0)
    cmd_seq: int = u64("", "seq of the newest applied arm command (0 = none yet)", default=0)
    cmd_source_ns: int = u64("ns", "that command's source_ns, echoed (master clock)", default=0)
    cmd_recv_ns: int = u64("ns", _RECV, default=0)
    cmd_applied_ns: int = u64("ns", "follower clock when the arm write for it returned", default=0)
    mode_since_ns: int = u64("ns", "follower clock of the last change of mode", default=0)
    mode: int = u8("", _FOLLOWER_MODE, rule=OneOf(FollowerMode), default=FollowerMode.SAFE)
    safe_reason: int = u8("", "SafeReason, as in hand_state", rule=OneOf(SafeReason), default=SafeReason.NO_COMMAND_YET)
    reserved = pad("H")
    arm_flags: int = u32("", _HAL_FLAGS, wraps=True, default=0)
    position: Floats = f32("m", "measured end-effector position, base frame", n=3, rule=FINITE, kw_only=False)
    rotation: Matrix = f32(
        "", "measured end-effector orientation, 3 x 3 row-major", n=9, shape=(3, 3), rule=FINITE, kw_only=False
    )
    velocity: Floats = f32("m/s, rad/s", "end-effector twist, linear then angular", n=6, rule=FINITE, kw_only=False)
    wrench: Floats = f32(
        "N, N·m",
        "measured external wrench at the end effector (environment on arm)",
        n=6,
        rule=FINITE,
        kw_only=False,
    )
    stiffness: Floats = f32(
        "N/m, N·m/rad", "Cartesian stiffness in force now (safe stiffness when safe)", n=6, rule=FINITE, kw_only=False
    )
    saturated_steps: int = counter("control steps with the joint torques at their limits", default=0)
    commands_received: int = counter(_RECEIVED.format(what="arm commands", key="arm command"), default=0)
    commands_bad: int = counter(_BAD.format(key="arm command"), default=0)
    commands_gaps: int = counter("commands missing in the sequence", default=0)
    commands_reordered: int = counter(_REORDERED, default=0)
    watchdog_trips: int = counter("active → safe transitions", default=0)
    overruns: int = counter("control loop overruns", default=0)


_DECISION = (
    "MyoDecision: 0 do nothing, 1 open, 2 close, 3 close + pronation, 4 open + pronation, 5 pronation, "
    "6 supination, 7 suspend"
)


class MyoCommandMsg(
    Message, msg_type=MsgType.MYO_COMMAND, name="myo_command", nonfinite="non-finite value in a myoelectric command"
):
    """The myoelectric master's intent for the dual-arm follower (docs/myoelectric.md): per arm the determined
    motion and its contraction ratio, the task model's impedance scale and virtual sphere, the end-effector
    target. The follower runs the impedance filters (eqs. 18-24) on it."""

    source_ns: int = u64("ns", "master CLOCK_MONOTONIC of the EMG samples the decisions come from", default=0)
    place: int = u8("", "marked place of the task model (p0 = 0, Table 2 order)", default=0)
    left_motion: int = u8("", "left arm's " + _DECISION, rule=OneOf(MyoDecision), default=MyoDecision.DO_NOTHING)
    right_motion: int = u8("", "right arm's decision, as left_motion", rule=OneOf(MyoDecision), default=0)
    reserved = pad("B")
    alpha: Floats = f32(
        "", "contraction ratio α = F_EMG / EMG_k^max, 0..1, left then right", n=2, rule=FINITE, kw_only=False
    )
    impedance_scale: Floats = f32(
        "",
        "the place's scale of the forearm joint impedance K(α), B(α), left then right",
        n=2,
        rule=FINITE,
        kw_only=False,
    )
    position: Floats = f32(
        "m", "end-effector targets, base frame: left x, y, z then right x, y, z", n=6, rule=FINITE, kw_only=False
    )
    sphere: Floats = f32(
        "m, N/m, N·s/m",
        "virtual sphere per arm: left radius (0 = off), K_o, B_o, then the same for the right",
        n=6,
        rule=FINITE,
        kw_only=False,
    )


class DualArmStateMsg(
    Message, msg_type=MsgType.DUAL_ARM_STATE, name="dual_arm_state", nonfinite="non-finite value in a dual-arm state"
):
    stamp_ns: int = u64("ns", "follower CLOCK_MONOTONIC of the arms' reading", default=0)
    cmd_seq: int = u64("", "seq of the newest applied myoelectric command (0 = none yet)", default=0)
    cmd_source_ns: int = u64("ns", "that command's source_ns, echoed (master clock)", default=0)
    cmd_recv_ns: int = u64("ns", _RECV, default=0)
    cmd_applied_ns: int = u64("ns", "follower clock when the arms' write for it returned", default=0)
    mode_since_ns: int = u64("ns", "follower clock of the last change of mode", default=0)
    mode: int = u8("", _FOLLOWER_MODE, rule=OneOf(FollowerMode), default=FollowerMode.SAFE)
    safe_reason: int = u8("", "SafeReason, as in hand_state", rule=OneOf(SafeReason), default=SafeReason.NO_COMMAND_YET)
    place: int = u8("", "place of the newest applied command, echoed", default=0)
    reserved = pad("B")
    arm_flags: int = u32("", _HAL_FLAGS, wraps=True, default=0)
    position: Floats = f32(
        "m", "measured end-effector positions, base frame: left x, y, z then right", n=6, rule=FINITE, kw_only=False
    )
    joints: Floats = f32(
        "rad",
        "measured forearm joints: left wrist (+ pronation), left grip (0 open), right wrist, right grip",
        n=4,
        rule=FINITE,
        kw_only=False,
    )
    joint_targets: Floats = f32(
        "rad",
        "desired forearm joints from the impedance filters (eqs. 18-20), same order",
        n=4,
        rule=FINITE,
        kw_only=False,
    )
    force: Floats = f32(
        "N",
        "measured external force at each end effector: left x, y, z then right",
        n=6,
        rule=FINITE,
        kw_only=False,
    )
    sphere_force: Floats = f32(
        "N", "virtual-sphere force F_o on each end effector (eq. 23), same order", n=6, rule=FINITE, kw_only=False
    )
    commands_received: int = counter(_RECEIVED.format(what="myoelectric commands", key="myo_command"), default=0)
    commands_bad: int = counter(_BAD.format(key="myo_command"), default=0)
    commands_gaps: int = counter("commands missing in the sequence", default=0)
    commands_reordered: int = counter(_REORDERED, default=0)
    watchdog_trips: int = counter("active → safe transitions", default=0)
    overruns: int = counter("control loop overruns", default=0)


N_ARM_JOINTS = 6  # joints of each robot arm, base to tool (the sim arm's arm6: hal_sim/arm.py JOINT_NAMES)
_ROBOT_JOINTS = "robot arm joint angles, base to tool (the sim arm's order: base_yaw … tool_roll)"
# Bits of a joint command's ``tracked``: the human arm that drives the robot arm was tracked in the frame.
TRACKED_RIGHT_ARM = 1 << 0  # the robot's right arm (driven by the human left arm)
TRACKED_LEFT_ARM = 1 << 1


class JointCommandMsg(
    Message, msg_type=MsgType.JOINT_COMMAND, name="joint_command", nonfinite="non-finite value in a joint command"
):
    """Joint-space targets for a robot arm pair and its grippers (teleoperation by posture, docs/skeleton.md)."""

    source_ns: int = u64("ns", "master CLOCK_MONOTONIC of the camera frame this command comes from", default=0)
    frame_seq: int = u64("", "the tracker's frame number (SkeletonFrame.seq) of that frame", default=0)
    engaged: bool = u8(
        "", "1: control on (follow these targets); 0: off (the follower holds its arms)", boolean=True, default=False
    )
    tracked: int = u8("", "bit 0: robot right arm's driver (human left arm) tracked; bit 1: the left's", default=0)
    reserved = pad("H")
    right: Floats = f32("rad", "robot right arm targets: " + _ROBOT_JOINTS, n=N_ARM_JOINTS, rule=FINITE, kw_only=False)
    left: Floats = f32("rad", "robot left arm targets (the mirror image)", n=N_ARM_JOINTS, rule=FINITE, kw_only=False)
    grippers: Floats = f32(
        "", "gripper closure 0 (open) .. 1 (closed): robot right, left", n=2, rule=FINITE, kw_only=False
    )
    angles: Floats = f32(
        "rad",
        "space-vector angles of the human left then right arm (ARM_ANGLE_NAMES order), for records",
        n=2 * N_ARM_JOINTS,
        rule=FINITE,
        default=(0.0,) * (2 * N_ARM_JOINTS),
    )


class JointStateMsg(
    Message, msg_type=MsgType.JOINT_STATE, name="joint_state", nonfinite="non-finite value in a joint state"
):
    stamp_ns: int = u64("ns", "follower CLOCK_MONOTONIC of the arms' reading", default=0)
    cmd_seq: int = u64("", "seq of the newest applied joint command (0 = none yet)", default=0)
    cmd_source_ns: int = u64("ns", "that command's source_ns, echoed (master clock: its camera frame)", default=0)
    cmd_recv_ns: int = u64("ns", _RECV, default=0)
    cmd_applied_ns: int = u64("ns", "follower clock when the arm writes for it returned", default=0)
    mode_since_ns: int = u64("ns", "follower clock of the last change of mode", default=0)
    mode: int = u8("", _FOLLOWER_MODE, rule=OneOf(FollowerMode), default=FollowerMode.SAFE)
    safe_reason: int = u8("", "SafeReason, as in hand_state", rule=OneOf(SafeReason), default=SafeReason.NO_COMMAND_YET)
    engaged: bool = u8("", "1: the newest applied command had control on", boolean=True, default=False)
    reserved = pad("B")
    arm_flags: int = u32("", _HAL_FLAGS + ", of either arm", wraps=True, default=0)
    right: Floats = f32("rad", "robot right arm measured joints", n=N_ARM_JOINTS, rule=FINITE, kw_only=False)
    left: Floats = f32("rad", "robot left arm measured joints", n=N_ARM_JOINTS, rule=FINITE, kw_only=False)
    right_target: Floats = f32("rad", "right arm joint targets in force", n=N_ARM_JOINTS, rule=FINITE, kw_only=False)
    left_target: Floats = f32("rad", "left arm joint targets in force", n=N_ARM_JOINTS, rule=FINITE, kw_only=False)
    grippers: Floats = f32("", "measured gripper closure 0..1: right, left", n=2, rule=FINITE, kw_only=False)
    saturated_steps: int = counter("control steps with the joint torques at their limits, both arms", default=0)
    commands_received: int = counter(_RECEIVED.format(what="joint commands", key="joint command"), default=0)
    commands_bad: int = counter(_BAD.format(key="joint command"), default=0)
    commands_gaps: int = counter("commands missing in the sequence", default=0)
    commands_reordered: int = counter(_REORDERED, default=0)
    watchdog_trips: int = counter("active → safe transitions", default=0)
    overruns: int = counter("control loop overruns", default=0)


MESSAGE_CLASSES: dict[int, type[Message]] = {
    c.msg_type: c
    for c in (
        HandCommandMsg,
        HandStateMsg,
        FeedbackMsg,
        EmgStiffnessMsg,
        StatusMsg,
        PingMsg,
        PongMsg,
        ArmCommandMsg,
        ArmStateMsg,
        MyoCommandMsg,
        DualArmStateMsg,
        JointCommandMsg,
        JointStateMsg,
    )
}
LAYOUTS: dict[int, Layout] = {t: c.layout for t, c in MESSAGE_CLASSES.items()}
SIZES = {t: layout.size for t, layout in LAYOUTS.items()}


def layout(msg_type: int) -> Layout:
    return LAYOUTS[msg_type]


# --------------------------------------------------------------------------------------------- encode
def encode(msg: Message, *, source: int, seq: int, send_ns: int) -> bytes:
    """The payload of ``msg`` with a header (``source``, ``seq``, ``send_ns``)."""
    return msg.layout.encode(msg, source, seq, send_ns)


def encode_into(buf: bytearray, msg: Message, *, source: int, seq: int, send_ns: int) -> None:
    """The same bytes as :func:`encode`, packed into ``buf`` (at least ``msg.layout.size`` bytes; the payload is
    its first ``size`` bytes): the per-tick path, no new object per message."""
    msg.layout.encode_into(buf, msg, source, seq, send_ns)


# --------------------------------------------------------------------------------------------- decode
_header = tuple.__new__  # Header from the unpacked values: a third of the cost of Header(...)

#: ``age``: decoded, but refused by the receiver (:meth:`Decoder.reject`) because its send time is implausible.
DROP_REASONS = ("size", "magic", "version", "type", "value", "age")


class Decoder:
    """Decodes payloads of one expected type; counts every payload it drops, by reason, never raises."""

    __slots__ = ("_message", "_problem", "_size", "_unpack", "decoded", "dropped", "expected", "last_problem")

    def __init__(self, expected: int) -> None:
        self.expected = int(expected)
        lay = LAYOUTS[self.expected]
        self._unpack = lay.struct.unpack
        self._size = lay.size
        self._problem = lay.problem
        self._message = lay.message
        self.dropped: Counter[str] = Counter()
        self.decoded = 0
        self.last_problem = ""

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def _drop(self, reason: str, detail: str) -> None:
        self.dropped[reason] += 1
        self.last_problem = detail

    def reject(self, reason: str, detail: str) -> None:
        """A message this decoder decoded was refused by its receiver: counted as dropped, no longer as decoded."""
        self.decoded -= 1
        self._drop(reason, detail)

    def decode(self, payload: bytes | bytearray | memoryview) -> tuple[Header, Message] | None:
        """``(header, message)``, or ``None`` if the payload is not a valid message of the expected type."""
        try:
            buf = bytes(payload)
        except Exception as exc:  # a payload object that cannot even be read
            self._drop("size", f"unreadable payload: {exc!r}")
            return None
        n = len(buf)
        if n < HEADER_SIZE:
            self._drop("size", f"{n} bytes, shorter than the {HEADER_SIZE}-byte header")
            return None
        if buf[0:2] != MAGIC:
            self._drop("magic", f"magic {buf[0:2]!r}, expected {MAGIC!r}")
            return None
        if buf[2] != VERSION:
            self._drop("version", f"protocol version {buf[2]}, expected {VERSION}")
            return None
        if buf[3] != self.expected:
            self._drop("type", f"message type {buf[3]}, expected {self.expected}")
            return None
        if n != self._size:
            self._drop("size", f"{n} bytes, a type-{self.expected} message has {self._size}")
            return None
        v = self._unpack(buf)
        if self._problem is not None:
            problem = self._problem(v)
            if problem is not None:
                self._drop("value", problem)
                return None
        self.decoded += 1
        return _header(Header, v[1:6]), self._message(v)


def decode_any(payload: bytes | bytearray | memoryview) -> tuple[Header, Message] | None:
    """Decode a payload of any type (recorder, tools); ``None`` if invalid."""
    buf = bytes(payload)
    if len(buf) < HEADER_SIZE or buf[3] not in LAYOUTS:
        return None
    return Decoder(buf[3]).decode(buf)


def message_dict(header: Header, msg: Message) -> dict[str, Any]:
    """A JSON-ready dict of a decoded message (vectors as flat lists, NaN as None)."""
    return {
        "version": header.version,
        "msg_type": header.msg_type,
        "source": header.source,
        "seq": header.seq,
        "send_ns": header.send_ns,
        **msg.layout.as_dict(msg),
    }
