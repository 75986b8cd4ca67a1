"""The ``Arm`` contract: a Cartesian impedance-controlled arm (the simulated follower arm).

What must hold:
- ``read()`` returns an :class:`ArmState`: end-effector ``position`` (m, (3,)) and ``rotation`` (3 × 3) in the
  arm's base frame, ``velocity`` ((6,), m/s then rad/s), measured external ``wrench`` ((6,), N then N·m), and
  ``joints`` (rad, (n,), base to tool) when the arm reports its joint angles (``None`` when it does not): a
  readout for recording and learning joint-space motion, not a command interface.
- ``write(ArmCommand)`` takes a pose target, a stiffness ((6,), N/m then N·m/rad) and optionally a damping
  ((6,), N·s/m then N·m·s/rad; default critical damping for a unit mass). The position is clipped to the
  ``workspace`` box, stiffness to ``[0, max_stiffness]``; returns the command actually sent (the arm's own
  arrays, not the caller's). A malformed command (not an ``ArmCommand``, not numeric, wrong shape, NaN) is not
  sent: the fault is counted (``command_rejected``; ``strict=True`` raises :class:`CommandRejected`) and the
  safe command (hold the current pose at ``safe_stiffness``) is sent and returned.
- ``read()`` checks the pose: a wrong shape is counted (``reading_malformed``) and raises
  :class:`DeviceFault`; a non-finite pose is returned flagged :data:`~flags.NONFINITE` and counted
  (``reading_nonfinite``), and is never used as a hold target.
- The safe action holds the last finite measured pose (the arm's own copy) at ``safe_stiffness``; with no
  finite pose known it raises :class:`DeviceFault` rather than send a NaN target.

Joint-space control (an arm with the ``"joints"`` capability; docs/hal.md): ``write_joints(JointCommand)`` takes
joint angle targets (rad, ``(n_joints,)``, base to tool, the order of ``ArmState.joints``), optionally a joint
stiffness (N·m/rad, ``(n_joints,)``; default ``joint_stiffness``) and a gripper closure (0 open .. 1 closed,
with the ``"gripper"`` capability; ``None`` keeps the gripper's target). The angles are clipped to
``joint_limits``, the stiffness to ``[0, max_joint_stiffness]``, the gripper to [0, 1]; returns what was sent.
The arm runs one controller at a time: a joint command switches it to joint impedance, a Cartesian command (the
safe command included) back to Cartesian impedance. A malformed joint command is treated like a malformed
Cartesian one (counted, the safe command sent and returned, :class:`CommandRejected` with ``strict``); on an arm
without the capability, ``write_joints`` raises :class:`DeviceFault` (a rig error, not bad input).
``ArmState.gripper`` is the gripper's measured closure (0..1) on an arm that has one.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from . import arrays
from . import flags as F
from .errors import DeviceFault
from .lifecycle import Device


@dataclass(slots=True)
class ArmState:
    position: np.ndarray  # m, (3,)
    rotation: np.ndarray  # (3, 3)
    velocity: np.ndarray  # (6,)
    wrench: np.ndarray  # (6,)
    stamp_ns: int
    flags: int = 0
    joints: np.ndarray | None = None  # rad, (n,): joint angles base to tool, if the arm reports them
    gripper: float | None = None  # measured closure 0 (open) .. 1 (closed), on an arm with a gripper


@dataclass(slots=True)
class ArmCommand:
    position: np.ndarray  # m, (3,)
    rotation: np.ndarray | None = None  # (3, 3); None keeps the current orientation target
    stiffness: np.ndarray | None = None  # (6,)
    damping: np.ndarray | None = None  # (6,)


@dataclass(slots=True)
class JointCommand:
    positions: np.ndarray  # rad, (n_joints,), base to tool
    stiffness: np.ndarray | None = None  # N·m/rad, (n_joints,); None: the arm's joint_stiffness
    gripper: float | None = None  # closure 0 (open) .. 1 (closed); None keeps the gripper's target


def default_damping(stiffness: np.ndarray, mass: float = 1.0, damping_ratio: float = 1.0) -> np.ndarray:
    """``D = 2 zeta sqrt(K m)`` per axis: the HAL's default (critical damping for a unit mass)."""
    damping: np.ndarray = 2.0 * damping_ratio * np.sqrt(np.maximum(stiffness, 0.0) * mass)
    return damping


class Arm(Device):
    kind: ClassVar[str] = "arm"

    def __init__(
        self,
        *,
        workspace: tuple[np.ndarray, np.ndarray],
        max_stiffness: np.ndarray,
        safe_stiffness: np.ndarray,
        strict: bool = False,
        joint_limits: tuple[np.ndarray, np.ndarray] | None = None,
        joint_stiffness: np.ndarray | None = None,
        max_joint_stiffness: np.ndarray | None = None,
        gripper: bool = False,
    ) -> None:
        """``joint_limits`` (rad, lower and upper per joint) and ``joint_stiffness`` / ``max_joint_stiffness``
        (N·m/rad) give the arm the ``"joints"`` capability; ``gripper`` the ``"gripper"`` one."""
        super().__init__(strict=strict)
        self.workspace = (np.asarray(workspace[0], float), np.asarray(workspace[1], float))
        caps = set()
        self.joint_limits: tuple[np.ndarray, np.ndarray] | None = None
        self.n_joints = 0
        if joint_limits is not None:
            lo, hi = np.asarray(joint_limits[0], float), np.asarray(joint_limits[1], float)
            if lo.ndim != 1 or lo.shape != hi.shape or not (lo < hi).all():
                raise ValueError("arm joint_limits must be (lower, upper) vectors with lower < upper")
            self.joint_limits, self.n_joints = (lo, hi), len(lo)
            self.joint_stiffness = np.asarray(joint_stiffness, float).reshape(self.n_joints)
            self.max_joint_stiffness = np.asarray(max_joint_stiffness, float).reshape(self.n_joints)
            caps.add("joints")
        if gripper:
            caps.add("gripper")
        self.capabilities = frozenset(caps)
        self.last_joint_command: JointCommand | None = None
        self.max_stiffness = np.asarray(max_stiffness, float).reshape(6)
        self.safe_stiffness = np.asarray(safe_stiffness, float).reshape(6)
        self._hold: tuple[list[float], list[float]] | None = None  # last finite (position, rotation row-major)
        self.last_command: ArmCommand | None = None

    def read(self) -> ArmState:
        self._require_readable()
        state = self._read_raw()
        if self._keep_pose(state):
            return state
        self.count_fault("reading_nonfinite", f"{self._name()}: non-finite pose read; holding the last finite one")
        state.flags |= F.NONFINITE
        return state

    def _keep_pose(self, state: ArmState) -> bool:
        """Remember ``state``'s pose as the hold target if it is finite; False if it is not."""
        try:
            pos = np.asarray(state.position, dtype=np.float64)
            rot = np.asarray(state.rotation, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            self._malformed_reading(arrays.BadValue(f"pose must be numbers ({exc})"))
        if pos.shape != (3,) or rot.shape != (3, 3):
            self._malformed_reading(
                arrays.BadValue(f"pose must be position (3,) and rotation (3, 3), got {pos.shape}, {rot.shape}")
            )
        # Python floats: an own copy nobody can change, and the finiteness check in one pass.
        position, rotation = pos.tolist(), rot.ravel().tolist()
        if not (all(map(math.isfinite, position)) and all(map(math.isfinite, rotation))):
            return False
        self._hold = (position, rotation)
        return True

    def write(self, cmd: ArmCommand) -> ArmCommand:
        self._require_active()
        try:
            sent = self.clip(cmd)
        except arrays.BadValue as exc:
            self._reject(exc, "arm command")
            sent = self.safe_command()
        self._send(sent)
        self.last_command = sent
        return sent

    def clip(self, cmd: ArmCommand) -> ArmCommand:
        """The command this arm would send for ``cmd`` (owned arrays); :class:`arrays.BadValue` if malformed."""
        arrays.require(cmd, ArmCommand, "arm command")
        pos = arrays.clamp(arrays.vector(cmd.position, 3, "position"), *self.workspace)
        rot = None if cmd.rotation is None else arrays.finite_array(cmd.rotation, (3, 3), "rotation")
        k = self.safe_stiffness if cmd.stiffness is None else arrays.vector(cmd.stiffness, 6, "stiffness")
        k = arrays.clamp(k, 0.0, self.max_stiffness)
        d = None if cmd.damping is None else np.clip(arrays.vector(cmd.damping, 6, "damping"), 0.0, np.inf)
        return ArmCommand(pos, rot, k, d)

    def write_joints(self, cmd: JointCommand) -> JointCommand | ArmCommand:
        """Joint-space target (see the module docstring): what was sent, or the safe command if ``cmd`` was bad."""
        self._require_active()
        if "joints" not in self.capabilities:
            raise DeviceFault(f"{self._name()}: this arm takes no joint commands (no 'joints' capability)")
        try:
            sent = self.clip_joints(cmd)
        except arrays.BadValue as exc:
            self._reject(exc, "joint command")
            safe = self.safe_command()
            self._send(safe)
            self.last_command = safe
            return safe
        self._send_joints(sent)
        self.last_joint_command = sent
        return sent

    def clip_joints(self, cmd: JointCommand) -> JointCommand:
        """The joint command this arm would send for ``cmd`` (owned arrays); :class:`arrays.BadValue` if malformed."""
        arrays.require(cmd, JointCommand, "joint command")
        assert self.joint_limits is not None
        n = self.n_joints
        q = arrays.clamp(arrays.vector(cmd.positions, n, "joint positions"), *self.joint_limits)
        k = self.joint_stiffness if cmd.stiffness is None else arrays.vector(cmd.stiffness, n, "joint stiffness")
        k = arrays.clamp(k, 0.0, self.max_joint_stiffness)
        grip = None
        if cmd.gripper is not None:
            if "gripper" not in self.capabilities:
                raise arrays.BadValue("this arm has no gripper")
            grip = min(max(arrays.scalar(cmd.gripper, "gripper"), 0.0), 1.0)
        return JointCommand(q, k, grip)

    def _send_joints(self, cmd: JointCommand) -> None:
        """Apply an already clipped joint target (arms with the ``"joints"`` capability override this)."""
        raise DeviceFault(f"{self._name()}: declares the 'joints' capability but does not implement _send_joints")

    def safe_command(self) -> ArmCommand:
        if self._hold is None:
            self._keep_pose(self._read_raw())
        hold = self._hold
        if hold is None:
            raise DeviceFault(
                f"{self._name()}: no finite pose to hold; the arm's state is NaN: fix the model or "
                "the controller, then configure() again"
            )
        position, rotation = hold
        return ArmCommand(np.array(position), np.array(rotation).reshape(3, 3), self.safe_stiffness.copy(), None)

    def _safe_action(self) -> None:
        cmd = self.safe_command()
        self._send(cmd)
        self.last_command = cmd

    @abstractmethod
    def _read_raw(self) -> ArmState:
        """Newest end-effector state."""

    @abstractmethod
    def _send(self, cmd: ArmCommand) -> None:
        """Apply an already clipped impedance target."""
