"""In-memory devices (``driver = "memory"``), one per kind: the HAL's equivalent of python-can's virtual bus.

They mirror commands to state the way ros2_control's GenericSystem does, let a test inject readings
(``inject(...)``), record what was sent (``sent``, copies: what the device got, whatever the caller does with
its buffers afterwards), and can simulate vanished feedback (``fail_reads``). They exist so the contract
suites and the scheduler run without MuJoCo; experiments use ``driver = "sim"``.

Each declares a ``Settings`` model like every other driver (docs/hal.md, settings convention), so ``config check``
and ``create()`` refuse an unknown or wrong setting in a ``driver = "memory"`` section with a one-line message.
``clock`` is an in-process keyword, not a setting: any callable returning nanoseconds (default
``time.monotonic_ns``).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

import numpy as np
from pydantic import Field

from teleimpedance.runtime.hal import (
    Arm,
    ArmCommand,
    ArmState,
    DataGlove,
    DeviceUnavailable,
    DexterousHand,
    DriverSettings,
    EmgSensor,
    GloveCommand,
    GloveState,
    HandCommand,
    HandState,
    HapticStylus,
    JointCommand,
    JointLimits,
    SafeModeSetting,
    SkeletonFrame,
    SkeletonTracker,
    StrictSetting,
    StylusState,
    empty_frame,
)
from teleimpedance.runtime.hal.settings import accept_settings

Clock = Callable[[], int]

# Inspire RH56 physical ranges (devices.md §2.4), as joint flexion from fully open: fingers 19°–176.7°
# mapped to 0..(176.7-19)°, thumb bend 66.6°, thumb rotation 75°.
INSPIRE_LIKE_UPPER = np.deg2rad([157.7, 157.7, 157.7, 157.7, 66.6, 75.0])


class _Settings(DriverSettings):
    """What every memory device accepts."""

    strict: StrictSetting = False


def _copy(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else a.copy()


class _Recording:
    """Keeps copies of the newest ``maxlen`` commands a device sent, for assertions in tests."""

    def __init__(self, clock: Clock | None, maxlen: int = 10_000) -> None:
        if clock is not None and not callable(clock):
            raise TypeError(f"clock must be a callable returning ns, got {clock!r}")
        self.sent: deque = deque(maxlen=maxlen)
        self._clock: Clock = clock if clock is not None else time.monotonic_ns


class MemoryHand(DexterousHand, _Recording):
    """Positions follow commanded positions instantly; forces are whatever was injected."""

    driver = "memory"  # also when built directly, not through create()

    class Settings(_Settings):
        safe_mode: SafeModeSetting = "open"

    def __init__(self, settings: Settings | None = None, *, clock: Clock | None = None) -> None:
        self.settings = s = accept_settings(self.Settings, settings, "MemoryHand")
        DexterousHand.__init__(
            self,
            limits=JointLimits(np.zeros(6), INSPIRE_LIKE_UPPER.copy()),
            max_force=10.0,
            max_torque=0.5,
            max_speed=np.deg2rad(200.0),
            force_range=(0.0, 15.0),
            safe_mode=s.safe_mode,
            strict=s.strict,
        )
        _Recording.__init__(self, clock)
        self._positions = np.zeros(6)
        self._forces = np.zeros(6)
        self.fail_reads = False

    def inject(self, *, positions=None, forces=None) -> None:
        if positions is not None:
            self._positions = np.asarray(positions, dtype=float)
        if forces is not None:
            self._forces = np.asarray(forces, dtype=float)

    def _read_raw(self) -> HandState:
        if self.fail_reads:
            raise DeviceUnavailable("memory hand: feedback stopped (fail_reads=True)")
        return HandState(self._positions.copy(), np.zeros(6), self._forces.copy(), self._clock())

    def _send(self, cmd: HandCommand) -> None:
        self._positions = cmd.positions.copy()
        self.sent.append(
            HandCommand(self._positions.copy(), _copy(cmd.max_forces), _copy(cmd.torques), _copy(cmd.speeds))
        )


class MemoryEmg(EmgSensor):
    """Delivers exactly the samples pushed with :meth:`push` (copied when pushed)."""

    driver = "memory"  # also when built directly, not through create()

    class Settings(DriverSettings):
        channels: int = Field(8, ge=1, description="EMG channels of every pushed sample")
        rate_hz: float = Field(200.0, gt=0, description="nominal sample rate, Hz")
        strict: StrictSetting = False

    def __init__(self, settings: Settings | None = None) -> None:
        self.settings = s = accept_settings(self.Settings, settings, "MemoryEmg")
        super().__init__(channels=s.channels, rate_hz=s.rate_hz, sample_range=(-128.0, 127.0), strict=s.strict)
        self._stamps: list[np.ndarray] = []
        self._samples: list[np.ndarray] = []

    def push(self, stamps_ns, samples) -> None:
        self._stamps.append(np.array(stamps_ns, dtype=np.int64).reshape(-1))
        self._samples.append(np.array(samples, dtype=np.float64).reshape(-1, self.channels))

    def _read_raw(self):
        if not self._stamps:
            return np.zeros(0, np.int64), np.zeros((0, self.channels))
        stamps, samples = np.concatenate(self._stamps), np.concatenate(self._samples)
        self._stamps.clear()
        self._samples.clear()
        return stamps, samples


class MemoryStylus(HapticStylus, _Recording):
    driver = "memory"  # also when built directly, not through create()

    class Settings(_Settings):
        max_force: float = Field(7.9, gt=0, description="force norm limit, N")

    def __init__(self, settings: Settings | None = None, *, clock: Clock | None = None) -> None:
        self.settings = s = accept_settings(self.Settings, settings, "MemoryStylus")
        HapticStylus.__init__(self, max_force=s.max_force, strict=s.strict)
        _Recording.__init__(self, clock)
        self.position = np.zeros(3)
        self.rotation = np.eye(3)
        self.buttons = 0

    def _read_raw(self) -> StylusState:
        return StylusState(self.position.copy(), self.rotation.copy(), self.buttons, self._clock())

    def _send(self, force: np.ndarray) -> None:
        self.sent.append(force.copy())


class MemoryGlove(DataGlove, _Recording):
    driver = "memory"  # also when built directly, not through create()

    class Settings(_Settings):
        pass

    def __init__(self, settings: Settings | None = None, *, clock: Clock | None = None) -> None:
        self.settings = s = accept_settings(self.Settings, settings, "MemoryGlove")
        DataGlove.__init__(self, joints_per_finger=2, strict=s.strict)
        _Recording.__init__(self, clock)
        self.flexion = np.zeros((5, 2))
        self.abduction = np.zeros(5)

    def _read_raw(self) -> GloveState:
        return GloveState(self.flexion.copy(), self.abduction.copy(), self._clock())

    def _send(self, cmd: GloveCommand) -> None:
        self.sent.append(GloveCommand(cmd.force_feedback.copy(), dict(cmd.vibration), cmd.squeeze))


class MemoryArm(Arm, _Recording):
    """The end effector sits exactly at the commanded position, the joints at the commanded angles and the gripper
    at the commanded closure (an infinitely fast arm; its six joints do not move its end effector)."""

    driver = "memory"  # also when built directly, not through create()

    class Settings(_Settings):
        pass

    def __init__(self, settings: Settings | None = None, *, clock: Clock | None = None) -> None:
        self.settings = s = accept_settings(self.Settings, settings, "MemoryArm")
        Arm.__init__(
            self,
            workspace=(np.array([-0.5, -0.5, 0.0]), np.array([0.5, 0.5, 0.8])),
            max_stiffness=np.array([3000.0] * 3 + [300.0] * 3),
            safe_stiffness=np.array([200.0] * 3 + [20.0] * 3),
            strict=s.strict,
            joint_limits=(np.full(6, -np.pi), np.full(6, np.pi)),
            joint_stiffness=np.full(6, 50.0),
            max_joint_stiffness=np.full(6, 500.0),
            gripper=True,
        )
        _Recording.__init__(self, clock)
        self.position = np.array([0.3, 0.0, 0.3])
        self.rotation = np.eye(3)
        self.wrench = np.zeros(6)
        self.joints = np.zeros(6)
        self.gripper = 0.0
        self.joint_sent: deque[JointCommand] = deque(maxlen=10_000)

    def _read_raw(self) -> ArmState:
        return ArmState(
            self.position.copy(),
            self.rotation.copy(),
            np.zeros(6),
            self.wrench.copy(),
            self._clock(),
            joints=self.joints.copy(),
            gripper=self.gripper,
        )

    def _send_joints(self, cmd: JointCommand) -> None:
        self.joint_sent.append(JointCommand(cmd.positions.copy(), _copy(cmd.stiffness), cmd.gripper))
        self.joints = cmd.positions.copy()
        if cmd.gripper is not None:
            self.gripper = cmd.gripper

    def _send(self, cmd: ArmCommand) -> None:
        self.sent.append(ArmCommand(cmd.position.copy(), _copy(cmd.rotation), _copy(cmd.stiffness), _copy(cmd.damping)))
        self.position = cmd.position.copy()
        if cmd.rotation is not None:
            self.rotation = cmd.rotation.copy()


class MemorySkeleton(SkeletonTracker, _Recording):
    """Returns the newest injected frame (``inject(frame)``; its ``seq`` is numbered here), or nobody in view."""

    driver = "memory"

    class Settings(_Settings):
        rate_hz: float = Field(30.0, gt=0, description="nominal frame rate, Hz")

    def __init__(self, settings: Settings | None = None, *, clock: Clock | None = None) -> None:
        self.settings = s = accept_settings(self.Settings, settings, "MemorySkeleton")
        SkeletonTracker.__init__(self, rate_hz=s.rate_hz, strict=s.strict)
        _Recording.__init__(self, clock)
        self.frame = empty_frame()
        self.fail_reads = False

    def inject(self, frame: SkeletonFrame) -> None:
        """Make ``frame`` the newest one (a new camera frame: ``seq`` one more than the previous)."""
        seq = self.frame.seq + 1
        self.frame = SkeletonFrame(frame.joints, frame.tracking, frame.hand_states, frame.stamp_ns, seq, frame.flags)

    def _read_raw(self) -> SkeletonFrame:
        if self.fail_reads:
            raise DeviceUnavailable("skeleton/memory: reads fail (fail_reads is set)")
        return self.frame
