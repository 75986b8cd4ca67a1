"""Simulated follower arm (``driver = "sim"``, ``Arm`` contract): MuJoCo 6-DOF arm under Cartesian impedance.

The model is ``hal_sim/models/arm6.xml`` (6 torque-driven joints, a point end effector "ee" at the tip of a
tool, a table whose top is the plane z = 0). Every physics step the device runs the impedance law of
:mod:`~teleimpedance.hal_sim.arm_controller` on the newest target, the way a torque-controlled arm's own
controller does: ``tau = J^T (K (x_d - x) - D xdot) + bias`` with ``bias`` = MuJoCo's gravity and Coriolis
forces, saturated at the joint torque limits with the direction kept.

What must hold:
- Time: physics advances lazily to the injected clock's ``now`` on every ``read()``/``write()``/``sync()``,
  one 1 ms step at a time (``t0`` = time of ``configure()``). On a :class:`VirtualClock` that is exact lockstep
  (a 1 kHz loop reads once per tick, so the world advances one step per tick); on the real clock it is real
  time without threads, and a gap longer than ``max_catch_up_s`` is skipped and counted
  (``faults["sim_fell_behind"]``) instead of being simulated in one burst.
- A command written at time t takes effect from t on (physics first catches up with the old target).
- ``read()``: pose of the site "ee" (position m, rotation = the tool frame, x along the tool), twist ``J qdot``
  (m/s, rad/s), and the measured external wrench at the end effector: the force and moment the environment
  (table contact and any applied push) exerts on the tool body, moved to the "ee" point, i.e. what an ideal
  wrist force/torque sensor reads after tool-gravity compensation. A downward press on the table reads +z.
  ``joints``: the six joint angles (rad; :data:`JOINT_NAMES`, base to tool), the model's ``qpos``.
- While inactive (after ``configure()`` or ``deactivate()``) the arm holds its last target, at first the home
  pose, at ``safe_stiffness``: it never drops under gravity.
- ``damping`` is capped at ``max_damping`` (explicit damping above it would be unstable at 1 kHz); ``None``
  means the HAL default ``2 sqrt(K)``. ``clip()`` returns the cap, so ``write`` still returns what was sent.
- A diverging simulation (MuJoCo's bad-acceleration warning) fails the device (error state, counted);
  ``configure()`` restarts it at home.
- :meth:`set_push` applies a known external force (N, base frame) at the end effector until changed.
- Joint commands (capability ``"joints"``): ``write_joints`` switches the controller to joint impedance
  (:class:`~teleimpedance.hal_sim.arm_controller.JointImpedance`, ``tau = bias + K_q (q_d - q) - D_q qdot``,
  default ``K_q`` = ``joint_stiffness``, ``D_q`` = ``joint_damping``) until the next Cartesian command; the angles
  are clipped to the model's joint ranges. The gripper (capability ``"gripper"``) is kinematic: its closure moves
  towards the commanded one at ``gripper_speed`` per second (no MuJoCo geometry: the arm's tool is a brush) and is
  reported in ``ArmState.gripper``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import mujoco
import numpy as np
from pydantic import Field

from teleimpedance.hal_sim.arm_controller import CartesianImpedance, JointImpedance
from teleimpedance.runtime.clock import now_function
from teleimpedance.runtime.hal import (
    Arm,
    ArmCommand,
    ArmState,
    DeviceFault,
    DriverSettings,
    JointCommand,
    StrictSetting,
    default_damping,
)
from teleimpedance.runtime.hal.settings import accept_settings

MODEL_PATH = Path(__file__).resolve().parent / "models" / "arm6.xml"
#: The joints of ``arm6.xml`` in ``ArmState.joints`` order.
JOINT_NAMES = ("base_yaw", "shoulder_pitch", "elbow_pitch", "wrist_roll", "wrist_pitch", "tool_roll")

#: Target box for the end effector (m, base frame): over the table, 5 cm below its top so a target can press in.
WORKSPACE = ((0.20, -0.35, -0.05), (0.70, 0.35, 0.45))
#: N/m for x, y, z, then N*m/rad about x, y, z.
MAX_STIFFNESS = (3000.0, 3000.0, 3000.0, 100.0, 100.0, 100.0)
SAFE_STIFFNESS = (300.0, 300.0, 300.0, 10.0, 10.0, 10.0)
#: N*s/m and N*m*s/rad: explicit damping at 1 kHz is stable below this at max stiffness (measured: translation
#: goes unstable between 2000 and 3000 N*s/m, rotation between 40 and 80 N*m*s/rad).
MAX_DAMPING = (300.0, 300.0, 300.0, 20.0, 20.0, 20.0)
#: Joint-space impedance (N*m/rad, N*m*s/rad), base to tool: about 3 ° of sag under the shoulder's 15 N*m of
#: gravity error at the default, damping near critical for the joints' armature plus link inertia.
JOINT_STIFFNESS = (200.0, 300.0, 200.0, 20.0, 20.0, 10.0)
JOINT_DAMPING = (20.0, 30.0, 15.0, 1.0, 1.0, 0.5)
MAX_JOINT_STIFFNESS = (1000.0, 1000.0, 800.0, 100.0, 100.0, 50.0)
#: The range of arm6.xml's joints, rad (the model's ``range`` attributes), for joint targets.
JOINT_RANGE_DEG = ((-170, 170), (-120, 120), (-160, 160), (-180, 180), (-120, 120), (-180, 180))


_Vec3 = tuple[float, float, float]
_Positive = Annotated[float, Field(gt=0)]
_NonNegative = Annotated[float, Field(ge=0)]
_Vec6 = tuple[_NonNegative, _NonNegative, _NonNegative, _NonNegative, _NonNegative, _NonNegative]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (np.cross costs ~25 us per call in its axis handling; this is ~2 us)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class SimArm(Arm):
    """MuJoCo arm with a Cartesian impedance controller at the physics rate (1 kHz)."""

    class Settings(DriverSettings):
        model_path: str | None = Field(None, description="MJCF file of the arm; unset = hal_sim/models/arm6.xml")
        table: bool = Field(True, description="false: the table does not collide (free-space experiments)")
        workspace: tuple[_Vec3, _Vec3] = Field(WORKSPACE, description="end-effector target box, m: (lower, upper)")
        max_stiffness: _Vec6 = Field(MAX_STIFFNESS, description="stiffness cap, N/m ×3 then N·m/rad ×3")
        safe_stiffness: _Vec6 = Field(SAFE_STIFFNESS, description="stiffness of the safe action (hold), same units")
        max_damping: _Vec6 = Field(MAX_DAMPING, description="damping cap, N·s/m ×3 then N·m·s/rad ×3")
        torque_limits: tuple[_Positive, ...] | None = Field(
            None, description="joint torque limits, N·m per joint; unset = the model's ctrlrange"
        )
        max_catch_up_s: float = Field(0.5, gt=0, description="real clocks only: a longer gap is skipped and counted, s")
        joint_stiffness: _Vec6 = Field(JOINT_STIFFNESS, description="default joint-command stiffness, N·m/rad ×6")
        max_joint_stiffness: _Vec6 = Field(MAX_JOINT_STIFFNESS, description="joint stiffness cap, N·m/rad ×6")
        joint_damping: _Vec6 = Field(JOINT_DAMPING, description="joint-command damping, N·m·s/rad ×6")
        gripper_speed: float = Field(2.0, gt=0, description="gripper closure rate, full range per 1/speed s")
        strict: StrictSetting = False

    def __init__(self, settings: Settings | None = None, *, clock: Any = None) -> None:
        """``clock``: a VirtualClock, RealClock or callable returning ns (default CLOCK_MONOTONIC: real time)."""
        self.settings = s = accept_settings(self.Settings, settings, "SimArm")
        super().__init__(
            workspace=(np.asarray(s.workspace[0], float), np.asarray(s.workspace[1], float)),
            max_stiffness=np.asarray(s.max_stiffness, float),
            safe_stiffness=np.asarray(s.safe_stiffness, float),
            strict=s.strict,
            joint_limits=(np.radians([r[0] for r in JOINT_RANGE_DEG]), np.radians([r[1] for r in JOINT_RANGE_DEG])),
            joint_stiffness=np.asarray(s.joint_stiffness, float),
            max_joint_stiffness=np.asarray(s.max_joint_stiffness, float),
            gripper=True,
        )
        self.max_damping = np.asarray(s.max_damping, float)
        self.joint_damping = np.asarray(s.joint_damping, float)
        self.gripper_speed = s.gripper_speed
        self.joint_controller: JointImpedance | None = None
        self.joint_mode = False  # the newest command was a joint command
        self._q_target = np.zeros(6)
        self._kq = self.joint_stiffness.copy()
        self.gripper = 0.0
        self._gripper_target = 0.0
        self.clock = clock
        self._now = now_function(clock)
        self._virtual = bool(getattr(clock, "virtual", False))
        self.model_path = Path(s.model_path) if s.model_path else MODEL_PATH
        self.table = s.table
        self.max_catch_up_s = s.max_catch_up_s
        self._torque_limits = None if s.torque_limits is None else np.asarray(s.torque_limits, float)
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.controller: CartesianImpedance | None = None
        self.push = np.zeros(3)
        self._pushing = False
        self.steps = 0  # physics steps since configure()
        self._diverged = False
        self.last_scale = 1.0  # newest saturation factor (1 = not saturated)
        self.last_torques = np.zeros(6)
        self._target_pos = np.zeros(3)
        self._target_rot = np.eye(3)
        self._k = self.safe_stiffness.copy()
        self._d = default_damping(self._k)

    # ---------------------------------------------------------------- lifecycle
    def _on_configure(self) -> None:
        if not self.model_path.exists():
            raise DeviceFault(f"arm/sim: model {self.model_path} not found; pass model_path= an MJCF file")
        m = mujoco.MjModel.from_xml_path(str(self.model_path))
        if m.nu != m.nv:
            raise DeviceFault(f"arm/sim: {self.model_path.name} needs one torque motor per joint ({m.nu} != {m.nv})")
        self.model, self.data = m, mujoco.MjData(m)
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._tool = int(m.site_bodyid[self._site])
        if not self.table:  # the tip/table pair is the model's only contact
            m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        ctrl_limit = np.abs(m.actuator_ctrlrange).max(axis=1)
        limits = ctrl_limit if self._torque_limits is None else np.minimum(self._torque_limits, ctrl_limit)
        self.controller = CartesianImpedance(limits)
        self.joint_controller = JointImpedance(limits)
        self.joint_mode = False
        self.gripper = self._gripper_target = 0.0
        self.dt_ns = round(m.opt.timestep * 1e9)
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._jac = np.zeros((6, m.nv))
        mujoco.mj_resetDataKeyframe(m, self.data, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))
        mujoco.mj_forward(m, self.data)
        self._target_pos = self.data.site_xpos[self._site].copy()
        self._target_rot = self.data.site_xmat[self._site].reshape(3, 3).copy()
        self._k = self.safe_stiffness.copy()
        self._d = np.minimum(default_damping(self._k), self.max_damping)
        self.push = np.zeros(3)
        self._pushing = False
        self.steps = 0
        self._diverged = False
        w = mujoco.mjtWarning
        self._warnings = [self.data.warning[int(k)] for k in (w.mjWARN_BADQPOS, w.mjWARN_BADQVEL, w.mjWARN_BADQACC)]
        self._warned = 0
        self.t0_ns = int(self._now())

    def _on_finalize(self) -> None:
        self.model = self.data = None

    # ---------------------------------------------------------------- contract
    def clip(self, cmd: ArmCommand) -> ArmCommand:
        sent = super().clip(cmd)
        if sent.damping is None:
            return sent
        return ArmCommand(sent.position, sent.rotation, sent.stiffness, np.minimum(sent.damping, self.max_damping))

    def _send(self, cmd: ArmCommand) -> None:
        self.sync()
        self.joint_mode = False
        self._target_pos = cmd.position.copy()
        if cmd.rotation is not None:
            self._target_rot = cmd.rotation.copy()
        self._k = cmd.stiffness.copy()
        d = default_damping(self._k) if cmd.damping is None else cmd.damping
        self._d = np.minimum(d, self.max_damping)

    def _send_joints(self, cmd: JointCommand) -> None:
        self.sync()
        if len(cmd.positions) != self.model.nv:
            raise DeviceFault(
                f"{self._name()}: joint command for {len(cmd.positions)} joints, the model has {self.model.nv}"
            )
        self.joint_mode = True
        self._q_target = cmd.positions.copy()
        self._kq = cmd.stiffness.copy()
        if cmd.gripper is not None:
            self._gripper_target = cmd.gripper

    def _read_raw(self) -> ArmState:
        self.sync()
        m, d = self.model, self.data
        self._apply_push()
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)  # fills cfrc_ext (contacts + applied forces per body)
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self._site)
        twist = np.concatenate([self._jacp @ d.qvel, self._jacr @ d.qvel])
        return ArmState(
            d.site_xpos[self._site].copy(),
            d.site_xmat[self._site].reshape(3, 3).copy(),
            twist,
            self._external_wrench(),
            self.t0_ns + self.steps * self.dt_ns,
            joints=d.qpos.copy(),
            gripper=self.gripper,
        )

    # ---------------------------------------------------------------- simulation
    @property
    def sim_time_s(self) -> float:
        return self.steps * self.dt_ns / 1e9

    @property
    def target(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The impedance target in force now: ``(position, rotation, stiffness, damping)``."""
        return self._target_pos.copy(), self._target_rot.copy(), self._k.copy(), self._d.copy()

    def set_push(self, force) -> None:
        """Apply ``force`` (N, base frame) at the end effector from now on; zeros remove it."""
        f = np.asarray(force, dtype=float).reshape(3)
        if not np.isfinite(f).all():
            raise ValueError(f"push force must be finite, got {f.tolist()}")
        self.sync()
        self.push = f
        self._pushing = bool(f.any())
        if not self._pushing:
            self.data.xfrc_applied[self._tool] = 0.0

    def sync(self) -> int:
        """Advance physics to the clock's ``now``; returns the number of steps taken. Usable as a scheduler hook."""
        if self.data is None or self._diverged:
            return 0
        due = (int(self._now()) - self.t0_ns) // self.dt_ns
        n = due - self.steps
        if n <= 0:
            return 0
        limit = int(self.max_catch_up_s * 1e9) // self.dt_ns
        if not self._virtual and n > limit:
            skipped = n - limit
            self.t0_ns += skipped * self.dt_ns  # the sim lags the clock from now on; it never jumps physics
            self.count_fault("sim_fell_behind", f"{self._name()}: {n} steps late, skipped {skipped}")
            n = limit
        for _ in range(n):
            self._step()
        return n

    def _apply_push(self) -> None:
        d = self.data
        if not self._pushing:
            return
        lever = d.site_xpos[self._site] - d.xipos[self._tool]
        d.xfrc_applied[self._tool, :3] = self.push
        d.xfrc_applied[self._tool, 3:] = _cross(lever, self.push)  # the force acts at "ee", not the COM

    def _step(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)  # positions, velocities, bias forces at the start of the step
        if self.joint_mode:
            torques, scale = self.joint_controller.torques(
                d.qpos, d.qvel, d.qfrc_bias, self._q_target, self._kq, self.joint_damping
            )
        else:
            mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self._site)
            self._jac[:3], self._jac[3:] = self._jacp, self._jacr
            out = self.controller.torques(
                self._jac,
                d.site_xpos[self._site],
                d.site_xmat[self._site].reshape(3, 3),
                self._jac @ d.qvel,
                d.qfrc_bias,
                self._target_pos,
                self._target_rot,
                self._k,
                self._d,
            )
            torques, scale = out.torques, out.scale
        d.ctrl[:] = torques
        self.last_torques = torques
        self.last_scale = scale
        if self.gripper != self._gripper_target:
            step = self.gripper_speed * m.opt.timestep
            self.gripper = min(max(self._gripper_target, self.gripper - step), self.gripper + step)
        self._apply_push()
        mujoco.mj_step2(m, d)
        self.steps += 1
        w = self._warnings
        if w[0].number + w[1].number + w[2].number != self._warned:  # MuJoCo reset a blown-up state
            self._diverged = True  # stop stepping: the safe action below must not re-enter sync()
            self.fail(
                f"{self._name()}: simulation diverged at t = {self.sim_time_s:.3f} s "
                "(unstable gains?); configure() restarts it at home"
            )
            raise DeviceFault(self.error_reason)

    def _external_wrench(self) -> np.ndarray:
        """Environment wrench on the tool body at "ee": [force N, moment N*m], base frame (needs cfrc_ext)."""
        d = self.data
        c = d.cfrc_ext[self._tool]  # com-based: [moment about subtree_com of the root, force]
        force = c[3:].copy()
        ref = d.subtree_com[self.model.body_rootid[self._tool]]
        moment = c[:3] + _cross(ref - d.site_xpos[self._site], force)
        return np.concatenate([force, moment])

    @property
    def saturated_steps(self) -> int:
        if self.controller is None or self.joint_controller is None:
            return 0
        return self.controller.saturated_steps + self.joint_controller.saturated_steps

    def _safe_action(self) -> None:
        if self.data is None:
            return
        super()._safe_action()
