"""``[follower]`` and ``[master]`` of the rig file: each daemon's zenoh endpoints, devices and behaviour.

What must hold: the defaults make the loopback demo (follower listening on ``tcp/127.0.0.1:7447``, master
connecting to it and listening on ``tcp/127.0.0.1:7448``); every field is flat so the generated rig-file
reference (docs/config.md) lists it; the command timeout is ``command_timeout_periods`` command periods unless
``command_timeout_ms`` is set.

Every safety-relevant key has a bound here, written in the field (docs/config.md shows it): no float may be NaN
or infinite; the watchdog timeout is at most :data:`MAX_COMMAND_TIMEOUT_MS` whichever key sets it (checked with
the command rate by :func:`~.rig.parse_rig`, which also checks what needs two sections); angle lists have one
finite value per hand DOF, within ±2π, the open and closed glove poses differ on every DOF and each hand lower
limit is below its upper one.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from teleimpedance.runtime.transport.config import FOLLOWER_ENDPOINT, MASTER_ENDPOINT, EndpointConfig, TransportConfig

#: The longest watchdog timeout a rig file may set: beyond it a master that died is not noticed while the hand
#: follows its last command.
MAX_COMMAND_TIMEOUT_MS = 1000.0
#: One finite angle per hand DOF (Inspire order), within ±2π.
HandAngles = Annotated[
    list[Annotated[float, Field(ge=-2 * math.pi, le=2 * math.pi)]], Field(min_length=6, max_length=6)
]
ARM_AXES = ("+x", "-x", "+y", "-y", "+z", "-z", "x", "y", "z")


class FollowerConfig(EndpointConfig):
    listen: list[str] = Field(
        default_factory=lambda: [FOLLOWER_ENDPOINT], description="zenoh endpoints the follower listens on."
    )
    connect: list[str] = Field(default_factory=list, description="zenoh endpoints the follower connects to.")
    hand: str = Field("hand", description="Name of the hand in [devices].")
    device: Literal["hand", "arm", "dual_arm", "skeleton"] = Field(
        "hand",
        description="What the follower drives: the hand named by `hand`, the tele-impedance arm named by "
        "`arm` (docs/teleimpedance.md), the myoelectric dual arm named by `dual_arm` (docs/myoelectric.md), or the arm "
        "pair of teleoperation by posture (`skeleton_right_arm`, `skeleton_left_arm`: docs/skeleton.md).",
    )
    arm: str = Field("arm", description='Name of the arm in [devices] (when device = "arm").')
    dual_arm: str = Field("dual_arm", description='Name of the dual arm in [devices] (when device = "dual_arm").')
    dual_arm_stiffness: list[float] = Field(
        default_factory=lambda: [800.0, 800.0, 800.0, 30.0, 30.0, 30.0],
        description="Dual arm: Cartesian stiffness of both upper arms, N/m ×3 then N·m/rad ×3.",
    )
    skeleton_right_arm: str = Field(
        "right_arm", description='Name of the robot\'s right arm in [devices] (when device = "skeleton").'
    )
    skeleton_left_arm: str = Field(
        "left_arm", description='Name of the robot\'s left arm in [devices] (when device = "skeleton").'
    )
    skeleton_max_joint_speed_rad_s: float = Field(
        1.5,
        gt=0,
        le=20,
        description="Teleoperation by posture: each joint target moves towards the commanded angle at most "
        "this fast, rad/s.",
    )
    command_timeout_periods: float = Field(
        4.0,
        ge=1,
        le=200,
        description="Watchdog: commands older than this many command periods put the hand in its safe state "
        "(the resulting timeout must be at most 1000 ms).",
    )
    command_timeout_ms: float = Field(
        0.0,
        ge=0,
        le=MAX_COMMAND_TIMEOUT_MS,
        description="Watchdog timeout in ms; 0 = use command_timeout_periods. At least one command period.",
    )
    safe_mode: Literal["hold", "open", "zero_torque"] = Field(
        "hold", description="What the hand does in the safe state: hold position, open, or zero torque."
    )
    resume_commands: int = Field(
        3, ge=1, le=100, description="Consecutive in-sequence fresh commands needed to leave the safe state."
    )
    resume_rate_rad_s: float = Field(
        2.0,
        gt=0,
        le=20,
        description="Leaving the safe state, the hand's target moves towards the master's at no more than this "
        "joint speed, rad/s, until it has caught up (no step on a resume after a stall).",
    )
    safe_on_master_gone: bool = Field(
        True, description="Go safe at once when the master's liveliness token disappears (before the timeout)."
    )
    vibration_amplitude: float = Field(1.0, ge=0, le=1, description="Amplitude 0..1 of the contact-onset pulse.")
    vibration_duration_s: float = Field(0.1, gt=0, le=2, description="Duration of the contact-onset pulse, s.")
    feedback_full_scale_n: float = Field(
        4.0,
        gt=0.15,
        le=100,
        description="Fingertip force (N) that gives full force feedback (the top of the F_r range).",
    )

    def command_timeout_ns(self, transport: TransportConfig) -> int:
        if self.command_timeout_ms > 0:
            return round(self.command_timeout_ms * 1e6)
        return round(self.command_timeout_periods * 1e9 / transport.command_rate_hz)


class MasterConfig(EndpointConfig):
    listen: list[str] = Field(
        default_factory=lambda: [MASTER_ENDPOINT],
        description="zenoh endpoints the master listens on (for recorders and probes).",
    )
    connect: list[str] = Field(
        default_factory=lambda: [FOLLOWER_ENDPOINT], description="zenoh endpoints of the follower."
    )
    glove: str = Field("glove", description="Name of the data glove in [devices].")
    device: Literal["hand", "arm", "myoelectric", "skeleton"] = Field(
        "hand",
        description="What the master commands: the hand (glove → hand commands), the arm (EMG + stylus → "
        "arm commands: EMG tele-impedance, docs/teleimpedance.md), the myoelectric dual arm (two EMG "
        "sensors → motions, task model, impedance: docs/myoelectric.md), or an arm pair by posture (skeleton "
        "tracker → joint commands: docs/skeleton.md).",
    )
    skeleton: str = Field(
        "skeleton", description='Name of the skeleton tracker in [devices] (when device = "skeleton").'
    )
    skeleton_stable_frames: int = Field(
        5, ge=1, le=100, description="Hand-state switch: frames a hand state must hold to count (debounce)."
    )
    skeleton_timeout_s: float = Field(
        2.0,
        gt=0,
        le=30,
        description="Hand-state switch: from the end of the lasso to the last state of an on/off sequence, at most, s.",
    )
    skeleton_straight_rad: float = Field(
        0.15,
        gt=0,
        lt=1.5,
        description="Space-vector angles: an elbow bent less than this is straight (the rolls hold), rad.",
    )
    skeleton_joint_offsets_rad: list[float] = Field(
        default_factory=lambda: [0.0] * 12,
        description="Added to the robot joint targets, rad: the right arm's six (base to tool), then the left's.",
    )
    emg: str = Field("emg", description='Name of the EMG sensor in [devices] (when device = "arm").')
    stylus: str = Field("stylus", description='Name of the haptic stylus in [devices] (when device = "arm").')
    emg_left: str = Field("emg_left", description="Myoelectric: the left arm's EMG sensor in [devices].")
    emg_right: str = Field("emg_right", description="Myoelectric: the right arm's EMG sensor in [devices].")
    myo_model: str = Field(
        "",
        description="Myoelectric: the model written by `teleimpedance calibrate myoelectric --out` (relative to "
        'the rig file); required when device = "myoelectric".',
    )
    myo_task_model: str = Field(
        "", description="Myoelectric: a Petri-net task model (TOML); empty = the shipped reconstruction."
    )
    myo_adaptive: bool = Field(
        False, description="Myoelectric: online adaptive learning (relearning in a worker process per arm)."
    )
    myo_dwell_s: float = Field(
        0.3, ge=0, le=5, description="Myoelectric: a transition fires once its motion is held this long, s."
    )
    myo_determination_left: list[float] = Field(
        default_factory=lambda: [4.0, 4.0, 0.15, 0.3],
        description="Myoelectric: A1, A2, B1, B2 of the left arm's motion determination (eqs. 13, 15).",
    )
    myo_determination_right: list[float] = Field(
        default_factory=lambda: [4.0, 4.0, 0.2, 0.3],
        description="Myoelectric: A1, A2, B1, B2 of the right arm's motion determination.",
    )
    myo_targets: Literal["home", "bottle-task"] = Field(
        "home",
        description="Myoelectric: end-effector targets: each arm's home, or the scripted operator's wrist path "
        "of the bottle task (there is no 3-D wrist tracker driver).",
    )
    emg_calibration: str = Field(
        "",
        description="Luo calibration JSON written by `teleimpedance calibrate emg --out` (relative to the rig "
        "file); empty = uncalibrated (ū relative to the int8 full scale).",
    )
    emg_hold_s: float = Field(
        0.25, ge=0, le=10, description="Lost armband: ā holds its last value this long after the last EMG sample, s."
    )
    emg_ramp_s: float = Field(
        1.0, gt=0, le=60, description="Lost armband: then ā ramps linearly to `emg_safe_stiffness` over this time, s."
    )
    emg_safe_stiffness: float = Field(
        0.0,
        ge=0,
        le=1,
        description="Lost armband: the ā (0..1) it ramps to; 0 = the lowest arm stiffness "
        "(`arm_stiffness_n_per_m[0]`), 1 = the highest.",
    )
    emg_recover_s: float = Field(
        0.5,
        gt=0,
        le=60,
        description="EMG back: ā returns to the tracked value at no more than the full 0..1 range "
        "per this time, s (no step in the arm stiffness).",
    )
    emg_quiet_s: float = Field(
        0.0,
        ge=0,
        le=10,
        description="EMG silence after which ā is reported as `holding`, s; 0 = 1.5 sample periods. "
        "Must not exceed `emg_hold_s`.",
    )
    arm_scale: float = Field(2.0, gt=0, le=100, description="Workspace mapping: arm metres per stylus metre.")
    arm_axes: list[Literal[ARM_AXES]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: ["-z", "-x", "+y"],
        min_length=3,
        max_length=3,
        description="Workspace mapping: the stylus axis (signed) that drives arm x, y, z; each axis once.",
    )
    arm_offset_m: list[Annotated[float, Field(ge=-10, le=10)]] = Field(
        default_factory=lambda: [0.45, 0.0, 0.10],
        min_length=3,
        max_length=3,
        description="Arm target when the stylus is at its origin, m.",
    )
    arm_stiffness_n_per_m: list[Annotated[float, Field(ge=0, le=5000)]] = Field(
        default_factory=lambda: [150.0, 1500.0],
        min_length=2,
        max_length=2,
        description="Arm translational stiffness at the operator's lowest and highest ā, N/m (low ≤ high).",
    )
    arm_rot_stiffness: list[Annotated[float, Field(ge=0, le=300)]] = Field(
        default_factory=lambda: [5.0, 30.0],
        min_length=2,
        max_length=2,
        description="Arm rotational stiffness at the lowest and highest ā, N·m/rad (low ≤ high).",
    )
    arm_feedback_gain: float = Field(0.1, ge=0, le=10, description="Stylus force per unit of arm external force.")
    arm_feedback_max_n: float = Field(3.0, gt=0, le=10, description="Stylus feedback force limit (norm), N.")
    skill: str = Field(
        "",
        description="Learned skill to play in place of the stylus (a .npz from `teleimpedance learn skill`, "
        "relative to the rig file; `teleimpedance master --skill FILE` overrides it); empty = teleoperation "
        "(docs/learning.md).",
    )
    skill_button: int = Field(
        0, ge=0, le=31, description="Stylus button (bit index) the operator holds to take over from the skill."
    )
    skill_switch_speed_m_s: float = Field(
        0.2,
        gt=0,
        le=2,
        description="At a take-over or hand-back the arm target moves to the new source at most this fast, m/s.",
    )
    skill_switch_rate: float = Field(
        2.0,
        gt=0,
        le=100,
        description="At a switch ā (0..1) changes at most this much per second (the stiffness likewise).",
    )
    control_mode: Literal["position", "fixed", "adaptive"] = Field(
        "adaptive", description="Follower control: position, fixed-gain impedance, or FL-DCP adaptive impedance."
    )
    glove_window: int = Field(5, ge=1, le=200, description="Sliding-mean window of the glove filter, samples.")
    glove_open_rad: HandAngles = Field(
        default_factory=lambda: [0.0] * 6,
        description="Glove flexion per hand DOF that means fully open, rad (6 values).",
    )
    glove_closed_rad: HandAngles = Field(
        default_factory=lambda: [2.8, 2.8, 2.8, 2.8, 1.0, 0.8],
        description="Glove flexion per hand DOF that means fully closed, rad (6 values, each unlike the open one).",
    )
    hand_lower_rad: HandAngles = Field(
        default_factory=lambda: [0.0] * 6, description="Follower hand joint angles for fully open, rad (6 values)."
    )
    hand_upper_rad: HandAngles = Field(
        default_factory=lambda: [round(math.radians(d), 4) for d in (157.7, 157.7, 157.7, 157.7, 66.6, 75.0)],
        description="Follower hand joint angles for fully closed, rad (Inspire RH56 ranges; each above the lower).",
    )

    @field_validator("arm_axes")
    @classmethod
    def _each_axis_once(cls, axes: list[str]) -> list[str]:
        if len({a.lstrip("+-") for a in axes}) != len(axes):
            raise ValueError(f"must use each stylus axis once, got {axes}")
        return axes

    @field_validator("arm_stiffness_n_per_m", "arm_rot_stiffness")
    @classmethod
    def _low_below_high(cls, pair: list[float]) -> list[float]:
        if len(pair) == 2 and pair[0] > pair[1]:
            raise ValueError(f"the lowest-ā value must not exceed the highest, got {pair}")
        return pair

    @model_validator(mode="after")
    def _poses_and_limits(self) -> MasterConfig:
        same = [i for i, (o, c) in enumerate(zip(self.glove_open_rad, self.glove_closed_rad, strict=True)) if o == c]
        if same:
            raise ValueError(
                f"glove_open_rad equals glove_closed_rad on DOF {same}: the mapping divides by their difference"
            )
        low = [i for i, (lo, hi) in enumerate(zip(self.hand_lower_rad, self.hand_upper_rad, strict=True)) if lo >= hi]
        if low:
            raise ValueError(f"hand_lower_rad is not below hand_upper_rad on DOF {low}")
        if self.emg_quiet_s > self.emg_hold_s:
            raise ValueError(f"emg_quiet_s ({self.emg_quiet_s:g}) must not exceed emg_hold_s ({self.emg_hold_s:g})")
        return self
