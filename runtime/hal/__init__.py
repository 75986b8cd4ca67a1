"""HAL contracts: device kinds, lifecycle, typed errors, readings and commands, and the driver registry.

Readings and commands are slotted dataclasses, not frozen ones (a frozen dataclass costs about three times as
much to build, which matters at 1 kHz): treat them as immutable by convention.

Everything a driver, fake or task needs is importable from here::

    from teleimpedance.runtime.hal import create, HandCommand, DeviceNotActive
    hand = create("hand", "sim", {"object": "sponge"})  # the rig-file settings; in-process objects as keywords
    hand.configure(); hand.activate()
    sent = hand.write(HandCommand(positions=hand.limits.lower))
"""

from . import flags
from .arm import Arm, ArmCommand, ArmState, JointCommand, default_damping
from .dual_arm import FOREARM_JOINTS, SIDES, ArmSideCommand, ArmSideState, DualArm, DualArmCommand, DualArmState
from .emg import EmgBlock, EmgSensor
from .errors import (
    BrokenDriver,
    CommandRejected,
    DeviceError,
    DeviceFault,
    DeviceNotActive,
    DeviceNotReady,
    DeviceUnavailable,
    InvalidSettings,
    LifecycleError,
    UnknownDriver,
)
from .glove import FINGER_TIP_LOCATION, FINGERS, VIBRATION_LOCATIONS, DataGlove, GloveCommand, GloveState, Vibration
from .hand import (
    HAND_CAPABILITIES,
    HAND_JOINT_NAMES,
    DexterousHand,
    HandCommand,
    HandState,
    JointLimits,
)
from .lifecycle import STATES, Device, State
from .registry import (
    BUILTIN_DRIVERS,
    ENTRY_POINT_GROUP,
    KINDS,
    available_drivers,
    create,
    driver_class,
    driver_names,
    register,
)
from .settings import DriverSettings, SafeModeSetting, StrictSetting
from .skeleton import (
    ARM_ANGLE_NAMES,
    JOINT,
    JOINT_NAMES,
    LEFT_HAND,
    N_JOINTS,
    RIGHT_HAND,
    HandShape,
    SkeletonFrame,
    SkeletonTracker,
    TrackingState,
    empty_frame,
)
from .stylus import HapticStylus, StylusState

__all__ = [
    "ARM_ANGLE_NAMES",
    "BUILTIN_DRIVERS",
    "ENTRY_POINT_GROUP",
    "FINGERS",
    "FINGER_TIP_LOCATION",
    "FOREARM_JOINTS",
    "HAND_CAPABILITIES",
    "HAND_JOINT_NAMES",
    "JOINT",
    "JOINT_NAMES",
    "KINDS",
    "LEFT_HAND",
    "N_JOINTS",
    "RIGHT_HAND",
    "SIDES",
    "STATES",
    "VIBRATION_LOCATIONS",
    "Arm",
    "ArmCommand",
    "ArmSideCommand",
    "ArmSideState",
    "ArmState",
    "BrokenDriver",
    "CommandRejected",
    "DataGlove",
    "Device",
    "DeviceError",
    "DeviceFault",
    "DeviceNotActive",
    "DeviceNotReady",
    "DeviceUnavailable",
    "DexterousHand",
    "DriverSettings",
    "DualArm",
    "DualArmCommand",
    "DualArmState",
    "EmgBlock",
    "EmgSensor",
    "GloveCommand",
    "GloveState",
    "HandCommand",
    "HandShape",
    "HandState",
    "HapticStylus",
    "InvalidSettings",
    "JointCommand",
    "JointLimits",
    "LifecycleError",
    "SafeModeSetting",
    "SkeletonFrame",
    "SkeletonTracker",
    "State",
    "StrictSetting",
    "StylusState",
    "TrackingState",
    "UnknownDriver",
    "Vibration",
    "available_drivers",
    "create",
    "default_damping",
    "driver_class",
    "driver_names",
    "empty_frame",
    "flags",
    "register",
]
