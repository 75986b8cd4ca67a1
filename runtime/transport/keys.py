"""The zenoh key space: ``teleimpedance/<rig>/<role>/<stream>``, where ``<role>`` is the *publisher's* role.

What must hold: every stream has exactly one publishing role (pings and pongs: any role may publish its own),
one message type and one QoS; :data:`STREAMS` is the single table of them, and ``docs/protocol.md`` lists the
same table. Liveliness tokens live at ``teleimpedance/<rig>/<role>/alive``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .wire import MsgType

PREFIX = "teleimpedance"
ROLES = ("master", "follower", "probe", "recorder")
_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


@dataclass(frozen=True)
class Stream:
    name: str
    publisher: str  # role that publishes it ("*" = any role publishes its own)
    msg_type: int
    express: bool  # skip batching: the sample is sent at once
    high_rate: bool  # published from a control loop at its rate (DROP congestion control, ring subscriber)
    doc: str


STREAMS: dict[str, Stream] = {
    s.name: s
    for s in (
        Stream("command", "master", MsgType.HAND_COMMAND, True, True, "hand command, at the master's command rate"),
        Stream("emg_stiffness", "master", MsgType.EMG_STIFFNESS, True, True, "EMG stiffness estimate for the arm"),
        Stream("state", "follower", MsgType.HAND_STATE, True, True, "hand state and follower mode"),
        Stream("feedback", "follower", MsgType.FEEDBACK, True, True, "force feedback levels and vibration events"),
        Stream("status", "*", MsgType.STATUS, False, False, "low-rate status and timing summary"),
        Stream("ping", "*", MsgType.PING, True, True, "latency probe; answered on the responder's pong key"),
        Stream("pong", "*", MsgType.PONG, True, True, "answer to a ping (echoes its seq and send time)"),
        Stream(
            "arm_command",
            "master",
            MsgType.ARM_COMMAND,
            True,
            True,
            "arm pose and stiffness target (EMG tele-impedance), at the master's command rate",
        ),
        Stream(
            "arm_state", "follower", MsgType.ARM_STATE, True, True, "arm pose, twist, external wrench and follower mode"
        ),
        Stream(
            "myo_command",
            "master",
            MsgType.MYO_COMMAND,
            True,
            True,
            "myoelectric dual-arm intent: motions, α, task-model parameters, end-effector targets",
        ),
        Stream(
            "dual_arm_state",
            "follower",
            MsgType.DUAL_ARM_STATE,
            True,
            True,
            "both arms' end effectors and forearm joints, sphere forces and follower mode",
        ),
        Stream(
            "joint_command",
            "master",
            MsgType.JOINT_COMMAND,
            True,
            True,
            "joint targets and grippers of an arm pair (teleoperation by posture), per camera frame",
        ),
        Stream(
            "joint_state",
            "follower",
            MsgType.JOINT_STATE,
            True,
            True,
            "arm pair joints, targets, grippers and follower mode",
        ),
    )
}


def check_name(kind: str, name: str) -> str:
    if not _NAME.match(name):
        raise ValueError(f"{kind} {name!r} must be letters, digits, '_' or '-' (it becomes a zenoh key chunk)")
    return name


def key(rig: str, role: str, stream: str) -> str:
    """The key of ``stream`` published by ``role`` in ``rig``."""
    if stream not in STREAMS:
        raise ValueError(f"unknown stream {stream!r}; streams: {', '.join(STREAMS)}")
    pub = STREAMS[stream].publisher
    if pub != "*" and pub != role:
        raise ValueError(f"stream {stream!r} is published by the {pub}, not the {role}")
    return f"{PREFIX}/{check_name('rig name', rig)}/{check_name('role', role)}/{stream}"


def alive_key(rig: str, role: str) -> str:
    return f"{PREFIX}/{check_name('rig name', rig)}/{check_name('role', role)}/alive"


def alive_pattern(rig: str = "*") -> str:
    return f"{PREFIX}/{rig}/*/alive"


def rig_pattern(rig: str = "*") -> str:
    """Every data key of ``rig`` (``*`` = every rig)."""
    return f"{PREFIX}/{rig}/*/*"


def parse(key_expr: str) -> tuple[str, str, str] | None:
    """``(rig, role, stream)`` of a concrete key, or ``None`` if it is not one of ours."""
    parts = str(key_expr).split("/")
    if len(parts) != 4 or parts[0] != PREFIX:
        return None
    return parts[1], parts[2], parts[3]
