"""The follower's bodies as the viewer draws them: primitives from the MuJoCo model, posed by forward kinematics.

The viewer never runs physics. It compiles the same MJCF the simulated follower runs (the hand:
``hal_sim/models/scene.xml`` + ``inspire_hand.xml``; the arm: ``hal_sim/models/arm6.xml``) into a model of
its own, writes joint positions into its own ``MjData`` and calls ``mj_kinematics``: every geom's world pose
then follows from the reported positions exactly as in the follower's world.

What must hold:
- :class:`ModelGeometry` lists every visible geom (MuJoCo groups 0..2, not planes: the floor is decoration) with
  its type, size and colour, and :meth:`ModelGeometry.pose` gives their world poses for a ``qpos``.
- :class:`DofMap` turns the hand's DOF angles (the wire's ``positions``: total flexion per DOF, Inspire order)
  into ``qpos``, read from the model's fixed tendons and joint couplings (``q_distal = a0 + a1 q_proximal``), so
  that the DOF tendon lengths of the posed model equal the given angles. A DOF whose tendon cannot be inverted
  that way is a ``ValueError`` when the map is built.
- :class:`ArmIk` turns the arm's reported end-effector pose (the wire carries no joint angles) into ``qpos`` by
  damped least squares on the site ``ee``, warm-started from its previous answer (at first the keyframe
  ``home``, where the arm starts), so it follows the branch the arm is on. Its answer's forward kinematics
  match the pose within :attr:`ArmIk.tolerance` or it reports the residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: Hand DOFs in Inspire wire order (hal_sim/world/sim_world.HAND_DOFS: the names of the model's DOF tendons).
HAND_DOFS = ("little", "ring", "middle", "index", "thumb_bend", "thumb_rotation")
#: The fingertips' distal geoms, in the order of the wire's ``forces`` (little .. thumb).
FINGERTIP_GEOMS = ("little_distal", "ring_distal", "middle_distal", "index_distal", "thumb_distal")

_PRIMITIVES = {
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
}
_VISIBLE_GROUPS = 3  # MuJoCo's viewer shows geom groups 0, 1 and 2 by default


def hand_model() -> mujoco.MjModel:
    """The simulated hand with the scene, no object (what ``SimWorld(object=None)`` compiles)."""
    from teleimpedance.hal_sim.world.sim_world import load_model

    return load_model(None)


def arm_model() -> mujoco.MjModel:
    """The simulated follower arm (``SimArm``'s default model)."""
    from teleimpedance.hal_sim.arm import MODEL_PATH

    return mujoco.MjModel.from_xml_path(str(MODEL_PATH))


@dataclass(frozen=True)
class Geom:
    """One visible geom: ``kind`` is capsule, box, sphere, cylinder or ellipsoid; ``size`` MuJoCo's ``geom_size``
    (capsule and cylinder: radius, half-length; box and ellipsoid: half-sizes; sphere: radius)."""

    id: int
    name: str
    kind: str
    size: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Poses:
    """World poses of :attr:`ModelGeometry.geoms`, in that order: centres (n, 3) in m, rotations (n, 3, 3)."""

    centers: np.ndarray
    rotations: np.ndarray


class ModelGeometry:
    """A private copy of a model: its visible geoms and their poses for given joint positions."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        geoms = []
        for g in range(model.ngeom):
            kind = _PRIMITIVES.get(int(model.geom_type[g]))
            if kind is None or int(model.geom_group[g]) >= _VISIBLE_GROUPS or float(model.geom_rgba[g][3]) == 0.0:
                continue
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
            size = tuple(float(x) for x in model.geom_size[g])
            rgba = tuple(float(x) for x in model.geom_rgba[g])
            geoms.append(Geom(g, name, kind, size, rgba))
        self.geoms: tuple[Geom, ...] = tuple(geoms)
        self._ids = np.array([g.id for g in self.geoms], dtype=int)

    def index(self, name: str) -> int:
        """Position of the geom called ``name`` in :attr:`geoms` (``KeyError`` if it is not a visible geom)."""
        for i, g in enumerate(self.geoms):
            if g.name == name:
                return i
        raise KeyError(f"no visible geom named {name!r}")

    def pose(self, qpos: np.ndarray) -> Poses:
        """Forward kinematics of ``qpos`` (length ``nq``): the world pose of every visible geom."""
        q = np.asarray(qpos, dtype=float)
        if q.shape != (self.model.nq,):
            raise ValueError(f"qpos needs {self.model.nq} values, got shape {q.shape}")
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        centers = self.data.geom_xpos[self._ids].copy()
        rotations = self.data.geom_xmat[self._ids].reshape(-1, 3, 3).copy()
        return Poses(centers, rotations)

    def site_position(self, name: str) -> np.ndarray:
        """World position of site ``name`` after the last :meth:`pose`."""
        return self.data.site_xpos[self.model.site(name).id].copy()


class DofMap:
    """Hand DOF angles (rad, wire order) → ``qpos``, from the model's DOF tendons and joint couplings."""

    def __init__(self, model: mujoco.MjModel, dofs: tuple[str, ...] = HAND_DOFS) -> None:
        self.nq = model.nq
        coupled = _joint_couplings(model)
        # qpos = gain @ theta + offset
        self.gain = np.zeros((model.nq, len(dofs)))
        self.offset = np.zeros(model.nq)
        for col, name in enumerate(dofs):
            t = model.tendon(name).id
            first, count = int(model.tendon_adr[t]), int(model.tendon_num[t])
            terms: dict[int, float] = {}
            for w in range(first, first + count):
                if int(model.wrap_type[w]) != int(mujoco.mjtWrap.mjWRAP_JOINT):
                    raise ValueError(f"tendon {name!r} is not a fixed (joint) tendon")
                terms[int(model.wrap_objid[w])] = float(model.wrap_prm[w])
            free = [j for j in terms if j not in coupled or coupled[j][0] not in terms]
            if len(free) != 1:
                raise ValueError(f"DOF {name!r}: its tendon has {len(free)} free joints (needs exactly one)")
            (lead,) = free
            # theta = c_lead q_lead + sum_k c_k (a0_k + a1_k q_lead) for the joints coupled to the lead one
            slope, intercept = terms[lead], 0.0
            for j, c in terms.items():
                if j != lead:
                    other, a0, a1 = coupled[j]
                    if other != lead:
                        raise ValueError(f"DOF {name!r}: joint {j} is coupled to a joint outside its tendon")
                    slope += c * a1
                    intercept += c * a0
            if slope == 0.0:
                raise ValueError(f"DOF {name!r}: its tendon length does not depend on its joints")
            lead_adr = int(model.jnt_qposadr[lead])
            self.gain[lead_adr, col] = 1.0 / slope
            self.offset[lead_adr] = -intercept / slope
            for j in terms:
                if j != lead:
                    _, a0, a1 = coupled[j]
                    adr = int(model.jnt_qposadr[j])
                    self.gain[adr, col] = a1 / slope
                    self.offset[adr] = a0 - a1 * intercept / slope

    def qpos(self, dof_positions) -> np.ndarray:
        """``qpos`` for the DOF angles (rad); joints of no DOF stay at 0."""
        return self.gain @ np.asarray(dof_positions, dtype=float) + self.offset


def _joint_couplings(model: mujoco.MjModel) -> dict[int, tuple[int, float, float]]:
    """Active joint equalities ``q1 = a0 + a1 q2`` (linear ones only): ``{joint1: (joint2, a0, a1)}``."""
    out = {}
    for e in range(model.neq):
        if int(model.eq_type[e]) != int(mujoco.mjtEq.mjEQ_JOINT) or not bool(model.eq_active0[e]):
            continue
        a0, a1, *higher = (float(x) for x in model.eq_data[e][:5])
        if any(higher):
            continue  # a polynomial coupling: not invertible in closed form; its DOF is then reported as free
        out[int(model.eq_obj1id[e])] = (int(model.eq_obj2id[e]), a0, a1)
    return out


class ArmIk:
    """End-effector pose → joint positions of the arm model (damped least squares on site ``site``)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str = "ee",
        keyframe: str | None = "home",
        *,
        iterations: int = 30,
        damping: float = 1e-3,
        tolerance: float = 1e-4,
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = model.site(site).id
        if keyframe is not None:
            mujoco.mj_resetDataKeyframe(model, self.data, model.key(keyframe).id)
        self.q = self.data.qpos.copy()
        self.iterations = iterations
        self.damping = damping
        self.tolerance = tolerance
        self.residual = float("inf")
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._lower = np.where(model.jnt_limited, model.jnt_range[:, 0], -np.inf)
        self._upper = np.where(model.jnt_limited, model.jnt_range[:, 1], np.inf)

    def solve(self, position, rotation) -> np.ndarray:
        """Joint positions whose site pose is ``position`` (m) and ``rotation`` (3 x 3); warm-started from the
        previous answer. :attr:`residual` is the remaining error (m, and rad of orientation, the larger)."""
        m, d = self.model, self.data
        target_p = np.asarray(position, dtype=float).reshape(3)
        target_r = np.asarray(rotation, dtype=float).reshape(3, 3)
        q = self.q.copy()
        err = np.zeros(6)
        for _ in range(self.iterations):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err[:3] = target_p - d.site_xpos[self.site]
            err[3:] = _rotation_error(target_r, d.site_xmat[self.site].reshape(3, 3))
            self.residual = float(np.abs(err).max())
            if self.residual < self.tolerance:
                break
            mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.site)
            jac = np.vstack([self._jacp, self._jacr])
            step = jac.T @ np.linalg.solve(jac @ jac.T + self.damping * np.eye(6), err)
            q = np.clip(q + step, self._lower, self._upper)
        self.q = q
        return q.copy()


def _rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """The rotation vector (world frame) that turns ``current`` into ``target``."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).reshape(9))
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel
