"""The simulated arm's own controller: Cartesian impedance, ``tau = J^T (K e - D v) + bias``, saturated.

The law (Hogan's impedance control without inertia shaping, the controller of torque-controlled cobots):

    e   = [x_d - x ; log(R_d R^T)]          position error (m) and orientation error (rotation vector, rad),
                                             both in the base frame, at the end-effector point
    v   = J qdot                             end-effector twist (m/s, rad/s)
    w   = K e - D v                          commanded wrench (N, N*m), K and D diagonal (6,)
    tau = bias + s * J^T w                   bias = gravity (+ Coriolis) compensation from the model

What must hold:
- Statically (v = 0, bias exact, J full rank) the arm is a 6-D spring: an external wrench ``w_ext`` at the
  end effector settles at ``e = -K^-1 w_ext``, so stiffness is measured as force / deflection.
- Saturation keeps the direction: ``s`` in (0, 1] is the largest factor with ``|bias_i + s tau_imp_i| <=
  tau_max_i`` for every joint, so a saturated arm pushes with a smaller wrench in the same Cartesian direction
  instead of the distorted one per-joint clipping would give. If the bias alone exceeds a limit (the arm cannot
  hold itself), the result is clipped per joint as a last resort and ``s = 0``.
- Pure numpy and no allocation beyond small temporaries: it runs every physics step (1 kHz) inside
  :class:`~teleimpedance.hal_sim.arm.SimArm`, the way a torque-controlled arm's vendor controller runs inside
  the arm (the follower only hands it targets: :mod:`teleimpedance.tasks.arm_follower`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, angle in [0, pi]) of the rotation matrix ``r`` (the matrix logarithm).

    Goes through the unit quaternion (Shepperd's method), which is accurate near 0 and near pi alike.
    Plain float arithmetic on a list: numpy scalar indexing would cost several times more per call.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(r, dtype=np.float64).tolist()
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        w, x, y, z = (r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        w, x, y, z = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        w, x, y, z = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    if w < 0.0:  # q and -q are the same rotation; take the short way round
        w, x, y, z = -w, -x, -y, -z
    sin_half = math.sqrt(x * x + y * y + z * z)
    if sin_half < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])  # small-angle limit: angle * axis ~= 2 * vector part
    f = 2.0 * math.atan2(sin_half, w) / sin_half
    return np.array([x * f, y * f, z * f])


def orientation_error(r_desired: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector of ``R_d R^T``: the rotation (base frame) that turns the current orientation into the target."""
    return rotation_vector(r_desired @ r.T)


def saturate(bias: np.ndarray, tau_imp: np.ndarray, tau_max: np.ndarray) -> tuple[np.ndarray, float]:
    """``(bias + s * tau_imp, s)`` with the largest ``s`` in [0, 1] that keeps every joint within ``tau_max``."""
    total = bias + tau_imp
    if max((abs(t) - lim for t, lim in zip(total.tolist(), tau_max.tolist(), strict=True))) <= 0.0:
        return total, 1.0
    if np.any(np.abs(bias) > tau_max):
        return np.clip(total, -tau_max, tau_max), 0.0
    s = 1.0
    for b, t, lim in zip(bias.tolist(), tau_imp.tolist(), tau_max.tolist(), strict=True):
        if t > 0.0:
            s = min(s, (lim - b) / t)
        elif t < 0.0:
            s = min(s, (-lim - b) / t)
    s = max(s, 0.0)
    return np.clip(bias + s * tau_imp, -tau_max, tau_max), s


@dataclass(slots=True)
class ImpedanceOutput:
    torques: np.ndarray  # (n,) N*m sent to the joints
    wrench: np.ndarray  # (6,) Cartesian wrench the impedance asked for (before saturation)
    error: np.ndarray  # (6,) pose error [m, rad]
    scale: float  # saturation factor s (1.0 = not saturated)


class CartesianImpedance:
    """The impedance law with its torque limits: call :meth:`torques` once per control step."""

    def __init__(self, tau_max: ArrayLike) -> None:
        self.tau_max = np.asarray(tau_max, dtype=np.float64)
        if self.tau_max.ndim != 1 or np.any(self.tau_max <= 0):
            raise ValueError("tau_max must be a vector of positive joint torque limits (N*m)")
        #: Control steps in which the saturation factor was below 1.
        self.saturated_steps = 0

    def torques(
        self,
        jac: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray,
        twist: np.ndarray,
        bias: np.ndarray,
        target_position: np.ndarray,
        target_rotation: np.ndarray,
        stiffness: np.ndarray,
        damping: np.ndarray,
    ) -> ImpedanceOutput:
        """Joint torques for one step. ``jac`` is the (6, n) end-effector Jacobian [linear; angular]."""
        err = np.empty(6)
        err[:3] = target_position - position
        err[3:] = orientation_error(target_rotation, rotation)
        wrench = stiffness * err - damping * twist
        tau, s = saturate(bias, jac.T @ wrench, self.tau_max)
        if s < 1.0:
            self.saturated_steps += 1
        return ImpedanceOutput(tau, wrench, err, s)


class JointImpedance:
    """Joint-space impedance, ``tau = bias + s (K (q_d - q) - D qdot)``, saturated like the Cartesian law (the
    arm's joint command: :meth:`~teleimpedance.runtime.hal.Arm.write_joints`).

    Statically (``qdot = 0``, bias exact) each joint is a torsion spring of stiffness ``K_i`` about its target, so an
    external torque ``t`` settles at ``q - q_d = -t / K``.
    """

    def __init__(self, tau_max: ArrayLike) -> None:
        self.tau_max = np.asarray(tau_max, dtype=np.float64)
        if self.tau_max.ndim != 1 or np.any(self.tau_max <= 0):
            raise ValueError("tau_max must be a vector of positive joint torque limits (N*m)")
        self.saturated_steps = 0

    def torques(
        self,
        q: np.ndarray,
        qdot: np.ndarray,
        bias: np.ndarray,
        target: np.ndarray,
        stiffness: np.ndarray,
        damping: np.ndarray,
    ) -> tuple[np.ndarray, float]:
        """Joint torques for one step and the saturation factor."""
        tau, s = saturate(bias, stiffness * (target - q) - damping * qdot, self.tau_max)
        if s < 1.0:
            self.saturated_steps += 1
        return tau, s
