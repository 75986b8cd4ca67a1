"""``SimHand`` (``driver = "sim"``): the Inspire-like MuJoCo hand behind the ``DexterousHand`` contract.

What must hold (on top of the contract in ``runtime/hal/hand.py``):
- Joint ranges, torque limits and sensors come from ``hal_sim/models/inspire_hand.xml``: DOF angles are total
  flexion in rad from fully open (fingers 157.7°, thumb bend 66.6°, thumb rotation 75°, devices.md §2.4).
- Forces are the fingertip touch sensors in N (little, ring, middle, index, thumb); the thumb-rotation entry
  is always 0 (the sim has no load sensor on that axis, so force limits never stop it).
- ``max_force`` is the Inspire's FORCE_SET ceiling (1000 g on every channel, in N, like the real driver);
  ``max_speed`` is a full stroke in 0.8 s (SPEED_SET 1000).
- A command with ``torques`` runs the hand in torque mode: the motors apply exactly the (clipped) torques until
  the next command. Otherwise the :class:`Firmware` runs position mode: each DOF's reference moves toward the
  target at the commanded speed (default ``max_speed``); while the DOF is closing and its fingertip force is at
  or above the threshold (``max_forces``, default ``max_force``) the reference stops advancing, like the real
  hand's FORCE_SET. In either mode every actuator force saturates at ``max_torque`` (the model's motor limits,
  lowered by the ``max_torque`` setting), enforced by MuJoCo's actuator ``forcerange``.
- ``read()`` syncs a real-time world to its clock first; ``stamp_ns`` comes from the injected ``clock``, else the
  world's clock (real time) or the world's simulated time (lockstep).
- A physics divergence (MuJoCo reset an unstable state) makes ``read()`` raise :class:`DeviceFault`.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from teleimpedance.hal_sim.objects import check_object_name
from teleimpedance.hal_sim.world import SimWorld
from teleimpedance.hal_sim.world.object_sequence import ObjectSequence
from teleimpedance.hal_sim.world.physics_process import (
    HOLD,
    MOTORS_OFF,
    POSITION,
    STATUS_NAMES,
    TORQUE,
    PhysicsGone,
    PhysicsProcess,
)
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.hal import (
    DeviceFault,
    DexterousHand,
    DriverSettings,
    HandCommand,
    HandState,
    JointLimits,
    SafeModeSetting,
    StrictSetting,
    flags,
)
from teleimpedance.runtime.hal.settings import accept_settings

GRAM_N = 9.80665e-3
#: FORCE_SET ceiling (devices.md §2.4): 1000 g on every channel, the register table's range and what the real
#: driver enforces (the qs-wq document's 1500 g for the thumb is unverified), so a command means the same force
#: in simulation and on the hand.
MAX_FORCE_N = np.full(6, 1000.0) * GRAM_N
#: SPEED_SET 1000 moves a DOF through its full stroke in about 0.8 s unloaded.
FULL_STROKE_S = 0.8

# Firmware gains (on the DOF angle theta). KP is stiff like the Inspire's lead-screw drive: 30 N*m/rad is
# ~11 N/mm at the fingertip, and 0.017 rad of error already saturates a finger motor. KD damps the
# ~90 Hz servo (armature 2e-4 kg*m^2) to about 0.7 of critical. MuJoCo evaluates the servo law in C.
KP = 30.0  # N*m/rad
KD = 0.08  # N*m*s/rad
#: Hysteresis of the force stop: a blocked DOF resumes advancing once its force drops below this fraction.
RELEASE_RATIO = 0.8
#: While blocked and above the threshold, the reference backs off at BACKOFF_GAIN * (force - threshold)
#: rad/s, so a stiff object is not left squeezed by the servo's tracking lag at the moment of the stop.
BACKOFF_GAIN = 0.3  # rad/(N*s)
#: A DOF counts as "position_reached" when within this angle of its target (the real hand stops a few counts off).
POSITION_TOLERANCE = np.deg2rad(1.0)
#: DOFs a fingertip force can stop: all but the thumb rotation, which has no force sensor in the sim.
FORCE_LIMITED = (True, True, True, True, True, False)


class Firmware:
    """The per-physics-step controller of one hand: torque pass-through or force-limited position servo.

    Torque mode: the actuators are plain motors (gain 1, no bias) and ``ctrl`` holds the torques; nothing runs
    per step. Position mode: the actuators are PD servos (gain KP, bias -KP*theta - KD*dtheta) and, every
    physics step, :meth:`before_step` moves each DOF's reference (``ctrl``) toward its target by at most
    ``speed * dt``; a closing DOF whose fingertip force is at or above its threshold does not advance (and
    backs off while above it) until the force falls below ``RELEASE_RATIO * threshold`` or the target opens.
    Plain Python floats: for six DOFs that is several times cheaper than numpy calls.
    """

    def __init__(self, hand: SimHand) -> None:
        self.hand = hand
        w = hand.world
        self.model, self.data = w.model, w.data
        self.actuators = [int(a) for a in w.hand_actuators]
        self.touch = [int(a) for a in w.touch_sensor_adr] + [-1]
        self.dt = w.timestep
        self.torque_mode = False
        self.target = [0.0] * 6
        self.reference = [0.0] * 6
        self.speed_step = [float(v) * self.dt for v in hand.max_speed]
        self.threshold = [float(f) for f in hand.max_force]
        self.blocked = [False] * 6
        self.hold()

    def _servo(self, on: bool) -> None:
        gain, bias = self.model.actuator_gainprm, self.model.actuator_biasprm
        for a in self.actuators:
            gain[a, 0] = KP if on else 1.0
            bias[a, 1] = -KP if on else 0.0
            bias[a, 2] = -KD if on else 0.0

    def hold(self) -> None:
        """Position mode, holding wherever the hand is now."""
        q = [float(x) for x in self.hand.world.hand_positions()]
        self.torque_mode = False
        self._servo(True)
        self.reference = q[:]
        self.target = q[:]
        self.blocked = [False] * 6
        self._write_reference()

    def _write_reference(self) -> None:
        ctrl = self.data.ctrl
        for a, r in zip(self.actuators, self.reference, strict=True):
            ctrl[a] = r

    def command(self, cmd: HandCommand) -> None:
        hand = self.hand
        if cmd.torques is not None:
            if not self.torque_mode:
                self._servo(False)
            self.torque_mode = True
            ctrl = self.data.ctrl
            for a, t in zip(self.actuators, cmd.torques, strict=True):
                ctrl[a] = float(t)
            return
        if self.torque_mode:  # entering position mode: start the ramp where the hand is
            self._servo(True)
            self.reference = [float(x) for x in hand.world.hand_positions()]
            self.blocked = [False] * 6
            self._write_reference()
        self.torque_mode = False
        self.target = [float(x) for x in cmd.positions]
        speeds = hand.max_speed if cmd.speeds is None else cmd.speeds
        self.speed_step = [float(v) * self.dt for v in speeds]
        forces = hand.max_force if cmd.max_forces is None else cmd.max_forces
        self.threshold = [float(f) for f in forces]

    def before_step(self, world) -> None:
        if self.torque_mode:
            return
        sensordata = self.data.sensordata
        ctrl = self.data.ctrl
        dt = self.dt
        for i in range(6):
            ref, tgt = self.reference[i], self.target[i]
            closing = tgt > ref
            if FORCE_LIMITED[i] and (closing or self.blocked[i]):
                force = float(sensordata[self.touch[i]])
                thr = self.threshold[i]
                over = closing and force >= thr
                blocked = over or (self.blocked[i] and closing and force > RELEASE_RATIO * thr)
            else:
                over = blocked = False
            self.blocked[i] = blocked
            max_step = self.speed_step[i]
            if blocked:
                if over:
                    ref -= min(BACKOFF_GAIN * (force - thr) * dt, max_step)
                else:
                    continue
            elif ref != tgt:
                delta = tgt - ref
                ref = tgt if -max_step <= delta <= max_step else ref + (max_step if delta > 0 else -max_step)
            else:
                continue
            self.reference[i] = ref
            ctrl[self.actuators[i]] = ref

    def on_reset(self, world) -> None:
        self.hold()

    def status(self, q: np.ndarray) -> tuple[str, ...]:
        if self.torque_mode:
            return ("torque",) * 6
        out = []
        for i in range(6):
            if self.blocked[i]:
                out.append("force_reached")
            elif abs(self.target[i] - q[i]) <= POSITION_TOLERANCE:
                out.append("position_reached")
            elif self.target[i] > q[i]:
                out.append("grasping")
            else:
                out.append("releasing")
        return tuple(out)


_Torque = Annotated[float, Field(gt=0)]


class SimHand(DexterousHand):
    """The MuJoCo hand; capabilities ``position``, ``force_limited_position`` and ``torque``."""

    class Settings(DriverSettings):
        """Rig-file settings of ``driver = "sim"`` hands."""

        object: str | None = Field(
            None, description="object in the hand's reach: one of hal_sim/objects.py OBJECT_NAMES; unset = none"
        )
        objects: list[str] | None = Field(
            None,
            min_length=1,
            description="grasp these objects one after another, swapped after each release (world/object_sequence.py)",
        )
        timestep: float = Field(0.001, gt=0, le=0.01, description="physics step, s")
        realtime: bool = Field(False, description="follow the real clock instead of lockstep")
        max_torque: _Torque | list[_Torque] | None = Field(
            None, description="actuator torque limit, N·m (one, or one per DOF), at most the model's motor limits"
        )
        force_range: tuple[float, float] = Field(
            (-0.5, 15.0), description="fingertip sensor range, N; readings beyond it are clamped"
        )
        force_noise_n: float = Field(0.0, ge=0, description="std of Gaussian noise added to each force reading, N")
        seed: int = Field(0, description="seed of the force noise")
        physics: Literal["inline", "process"] = Field(
            "inline",
            description="inline: the world steps in the loop's process on each read and write; process: in its "
            "own process on its own clock, the loop reads its newest state without waiting (needs realtime)",
        )
        physics_stall_s: float = Field(
            0.5, gt=0, le=10, description="physics = process: no new state for this long is a device error, s"
        )
        safe_mode: SafeModeSetting = "open"
        strict: StrictSetting = False

        @field_validator("object")
        @classmethod
        def _known_object(cls, v):
            if v is not None:
                check_object_name(v)
            return v

        @field_validator("objects")
        @classmethod
        def _known_objects(cls, v):
            for name in v or ():
                check_object_name(name)
            return v

        @model_validator(mode="after")
        def _process_world_is_realtime(self):
            if self.physics == "process" and not self.realtime:
                raise ValueError(
                    'physics = "process" steps on its own clock: set realtime = true '
                    '(lockstep needs physics = "inline")'
                )
            return self

        @model_validator(mode="after")
        def _one_first_object(self):
            if self.objects and self.object is not None and self.object != self.objects[0]:
                raise ValueError(f"object {self.object!r} conflicts with objects[0] {self.objects[0]!r}; give one")
            return self

    def __init__(self, settings: Settings | None = None, *, world: SimWorld | None = None, clock=None) -> None:
        """``world``: a shared :class:`SimWorld` (then ``timestep`` and ``realtime`` are the world's); ``clock``:
        anything with ``now_ns()``, for stamps (and real-time pacing)."""
        self.settings = s = accept_settings(self.Settings, settings, "SimHand")
        obj = s.objects[0] if s.objects else s.object
        self.physics: PhysicsProcess | None = None
        if s.physics == "process":
            if world is not None:
                raise ValueError('physics = "process" runs its own world: a shared world needs physics = "inline"')
            self._init_process(s, obj, clock)
            return
        if world is None:
            world = SimWorld(obj, timestep=s.timestep, realtime=s.realtime, clock=clock)
        elif obj is not None and obj != world.object:
            raise ValueError(f"object {obj!r} conflicts with the shared world's object {world.object!r}")
        self.world = world
        lower, upper = world.hand_limits
        model_torque = world.model.actuator_forcerange[world.hand_actuators, 1].copy()
        torque = model_torque if s.max_torque is None else np.minimum(model_torque, np.asarray(s.max_torque, float))
        super().__init__(
            limits=JointLimits(lower.copy(), upper.copy()),
            max_force=MAX_FORCE_N,
            max_torque=torque,
            max_speed=(upper - lower) / FULL_STROKE_S,
            force_range=s.force_range,
            safe_mode=s.safe_mode,
            strict=s.strict,
        )
        # The torque limit lives in the model: MuJoCo saturates every actuator force at forcerange.
        world.model.actuator_forcerange[world.hand_actuators, 0] = -self.max_torque
        world.model.actuator_forcerange[world.hand_actuators, 1] = self.max_torque
        self._clock = clock if clock is not None else world.clock if world.realtime else world
        self._noise = float(s.force_noise_n)
        self._rng = np.random.default_rng(s.seed)
        self._divergences = world.divergences
        self.firmware: Firmware | None = None
        self.object_sequence = ObjectSequence(list(s.objects)) if s.objects else None
        if self.object_sequence is not None:
            world.add_controller(self.object_sequence)

    def _init_process(self, s: Settings, obj: str | None, clock) -> None:
        """``physics = "process"``: the limits from a model built here (never stepped), the physics elsewhere."""
        meta = SimWorld(obj, timestep=s.timestep)
        lower, upper = meta.hand_limits
        model_torque = meta.model.actuator_forcerange[meta.hand_actuators, 1].copy()
        torque = model_torque if s.max_torque is None else np.minimum(model_torque, np.asarray(s.max_torque, float))
        super().__init__(
            limits=JointLimits(lower.copy(), upper.copy()),
            max_force=MAX_FORCE_N,
            max_torque=torque,
            max_speed=(upper - lower) / FULL_STROKE_S,
            force_range=s.force_range,
            safe_mode=s.safe_mode,
            strict=s.strict,
        )
        self.world = None  # no world in this process (a viewer finds none)
        self._clock = clock if clock is not None else RealClock()
        self._noise = float(s.force_noise_n)
        self._rng = np.random.default_rng(s.seed)
        self._divergences = 0
        self.firmware = None
        self.object_sequence = None
        self._stale_ns = 5 * meta.dt_ns
        self._no_torques = [0.0] * 6
        self.physics_target: tuple[float, ...] | None = None  # the physics side's firmware target (newest state)
        child = {"object": s.object, "objects": s.objects, "timestep": s.timestep, "max_torque": s.max_torque}
        self.physics = PhysicsProcess(child, stall_s=s.physics_stall_s)

    def report(self) -> dict:
        """What a daemon adds to its summary: the grasp episodes of an object sequence (empty without one)."""
        if self.physics is not None:
            return self.physics.report()
        return {"object_sequence": self.object_sequence.report()} if self.object_sequence is not None else {}

    # --------------------------------------------------------------- physics
    def true_forces(self) -> np.ndarray:
        """Fingertip forces (N) in DOF order without noise; thumb rotation 0."""
        f = np.zeros(6)
        f[:5] = self.world.fingertip_forces()
        return f

    # ------------------------------------------------------------- lifecycle
    def _on_configure(self) -> None:
        if self.physics is not None:
            if self.physics.alive:
                self.physics.command(HOLD, self._no_torques * 4)
            else:
                self._divergences = 0
                try:
                    self.physics.start()
                except PhysicsGone as exc:
                    raise DeviceFault(f"sim hand: {exc}") from None
            return
        self._divergences = self.world.divergences
        if self.firmware is None:
            self.firmware = Firmware(self)
        else:
            self.firmware.hold()
        self.world.add_controller(self.firmware)

    def _on_finalize(self) -> None:
        if self.physics is not None:
            if self.physics.alive:
                self.physics.command(MOTORS_OFF, self._no_torques * 4)
            self.physics.stop()
            return
        if self.firmware is not None:
            self.world.remove_controller(self.firmware)
            self.firmware.command(HandCommand(self.limits.lower, torques=np.zeros(6)))  # motors off

    # ----------------------------------------------------------------- I/O
    def _read_process(self) -> HandState:
        physics = self.physics
        assert physics is not None
        try:
            v = physics.state()
        except PhysicsGone as exc:
            self.count_fault("physics_gone", f"sim hand: {exc}")
            raise DeviceFault(f"sim hand: {exc}") from None
        if v[1] != self._divergences:
            self._divergences = v[1]
            raise DeviceFault(
                "sim hand: the physics diverged and MuJoCo reset the state; lower the torque-mode gains "
                "or the timestep, then configure() again"
            )
        forces = np.array(v[16:22])
        if self._noise:
            forces[:5] += self._rng.normal(0.0, self._noise, 5)
        self.physics_target = v[22:28]
        status = tuple(STATUS_NAMES[c] for c in v[28:34])
        stale = flags.STALE if physics.age_ns > self._stale_ns else 0
        return HandState(np.array(v[4:10]), np.array(v[10:16]), forces, self._clock.now_ns(), stale, status)

    def _send_process(self, cmd: HandCommand) -> None:
        physics = self.physics
        assert physics is not None
        if not physics.alive:
            return  # the next read reports it (a device error); a safe action must not raise here
        if cmd.torques is not None:
            physics.command(TORQUE, [0.0] * 18 + [float(t) for t in cmd.torques])
            return
        speeds = self.max_speed if cmd.speeds is None else cmd.speeds
        forces = self.max_force if cmd.max_forces is None else cmd.max_forces
        values = [float(x) for x in cmd.positions]
        values += [float(x) for x in speeds]
        values += [float(x) for x in forces]
        physics.command(POSITION, values + self._no_torques)

    def _read_raw(self) -> HandState:
        if self.physics is not None:
            return self._read_process()
        world = self.world
        world.sync()
        if world.divergences != self._divergences:
            self._divergences = world.divergences
            raise DeviceFault(
                "sim hand: the physics diverged and MuJoCo reset the state; lower the torque-mode gains "
                "or the timestep, then configure() again"
            )
        q = world.hand_positions()
        forces = self.true_forces()
        if self._noise:
            forces[:5] += self._rng.normal(0.0, self._noise, 5)
        status = self.firmware.status(q) if self.firmware is not None else ()
        return HandState(q, world.hand_velocities(), forces, self._clock.now_ns(), 0, status)

    def _send(self, cmd: HandCommand) -> None:
        if self.physics is not None:
            self._send_process(cmd)
            return
        self.world.sync()
        if self.firmware is None:  # safe action before configure(): nothing is driving the motors yet
            return
        self.firmware.command(cmd)
