"""Joint impedance control of the hand (Hu et al. 2025, §2.3.1), the position baseline, and the force-limited
position equivalent for hands without a torque mode.

Sign convention: angles grow toward closing (the HAL's ``upper`` is fully closed), so a positive torque closes
a finger and presses it into an object; ε = q_d − q, ε̇ = q̇_d − q̇ (the paper's "ε = q − q_d" lost its
minus sign; we take the restoring form).

What must hold:
- Torque mode: τ = K_s·ε + K_d·ε̇ + τ_ff, per DOF, with K_s in N·m/rad = ``stiffness_scale`` × the stiffness
  coefficient (the paper's 1–5 scale), then saturated to [−torque_limit, ceiling] where ceiling is
  ``torque_limit`` or, when given, a per-DOF closing-torque ceiling (the adaptive controller passes
  (F_r + margin)·moment_arm so the fingertip force stays at or under F_r in static contact).
- Position baseline: the target angles, nothing else (the device's own position loop does the rest).
- Force-limited position equivalent (the real Inspire: ANGLE_SET + FORCE_SET + SPEED_SET): angle target q_d,
  force threshold F_lim = clip(K_s·ε / moment_arm, force_floor, force cap) and a fixed speed. The hand moves
  toward q_d until its fingertip force reaches F_lim. A finger closing on an object then stops where the
  object's force equals K_s·(q_d − q)/r, which is exactly the static equilibrium of the torque law above with
  the same K_s (τ = F·r = K_s·ε); free-space motion ends at q_d in both. The transient differs (the device's
  speed-limited position loop instead of a spring-damper), and a device that stops at its threshold does not
  back off if the force later exceeds it; that is the documented limit of the equivalence.
- Every function writes into ``out`` (and ``scratch``) buffers when given, so the loop path allocates no arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


def _vec(value: ArrayLike, n: int = 6) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


@dataclass(frozen=True)
class ImpedanceParams:
    """Impedance gains and limits. The paper gives the structure, not the numbers: ours are sized for an
    Inspire-like hand (0.5 N·m torque limit, fingertips about 5 cm from the joint) and documented."""

    k_fixed: float = 5.0  # stiffness coefficient before contact (and throughout in "fixed" mode) = DCP K_0
    stiffness_scale_Nm_per_rad: float | tuple[float, ...] = 0.1  # N·m/rad per unit of stiffness coefficient
    damping_Nms_per_rad: float | tuple[float, ...] = 0.004  # K_d
    feedforward_Nm: float | tuple[float, ...] = 0.0  # τ_ff (e.g. friction or spring-return compensation)
    torque_limit_Nm: float | tuple[float, ...] = 0.5  # saturation, both directions
    moment_arm_m: float | tuple[float, ...] = 0.05  # fingertip force → joint torque lever (τ = F·r)
    force_margin_N: float = 0.0  # adaptive ceiling = (F_r + margin)·r
    # The adaptive ceiling comes in as a first-order approach with this time constant from the torque (or, on a
    # hand without torque mode, the FORCE_SET threshold) in effect when it switches on; 0: in one step. A closing
    # torque that falls faster than an object's wall can follow lifts the fingertip off it, and the finger strikes
    # the wall again harder than it pressed before. The press test (hal_sim.world.stiffness.measure_backoff:
    # drops of 0.5 and 1 N onto each object's F_r and F_r + 1 N, five objects) lifts it off in 8 of 20 cases in
    # one step, 3 at 5 ms, 1 at 10 ms, none from 15 ms; 30 ms is twice that (docs/algorithms.md, "Force ceiling").
    ceiling_time_constant_s: float = 0.03
    # Force-limited position equivalent:
    force_floor_N: float = 0.2  # smallest threshold sent, so a finger can always start to move
    force_cap_N: float = 10.0  # largest threshold (the Inspire's 1000 g ≈ 9.8 N range)
    speed_rad_s: float | tuple[float, ...] = 3.5  # SPEED_SET: about a full stroke in 0.8 s (Inspire 1000)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ceiling_time_constant_s) and self.ceiling_time_constant_s >= 0.0):
            raise ValueError(f"ceiling_time_constant_s must be finite and >= 0, got {self.ceiling_time_constant_s}")

    def arrays(self) -> ImpedanceArrays:
        return ImpedanceArrays(
            scale=_vec(self.stiffness_scale_Nm_per_rad),
            damping=_vec(self.damping_Nms_per_rad),
            feedforward=_vec(self.feedforward_Nm),
            torque_limit=_vec(self.torque_limit_Nm),
            moment_arm=_vec(self.moment_arm_m),
            speed=_vec(self.speed_rad_s),
        )


@dataclass(frozen=True)
class ImpedanceArrays:
    """Per-DOF (6,) arrays of :class:`ImpedanceParams` for vectorised use."""

    scale: np.ndarray
    damping: np.ndarray
    feedforward: np.ndarray
    torque_limit: np.ndarray
    moment_arm: np.ndarray
    speed: np.ndarray


def impedance_torque(
    k_nm_per_rad: np.ndarray,
    d_nms_per_rad: np.ndarray,
    q_d: np.ndarray,
    qd_d: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    feedforward: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    out: np.ndarray | None = None,
    scratch: np.ndarray | None = None,
) -> np.ndarray:
    """τ = clip(K·(q_d − q) + D·(q̇_d − q̇) + τ_ff, lower, upper), element-wise."""
    if out is None:
        out = np.empty_like(q)
    if scratch is None:
        scratch = np.empty_like(q)
    np.subtract(q_d, q, out=out)
    out *= k_nm_per_rad
    np.subtract(qd_d, qd, out=scratch)
    scratch *= d_nms_per_rad
    out += scratch
    out += feedforward
    np.maximum(out, lower, out=out)
    np.minimum(out, upper, out=out)
    return out


def force_limited_threshold(
    k_nm_per_rad: np.ndarray,
    q_d: np.ndarray,
    q: np.ndarray,
    moment_arm: np.ndarray,
    floor_N: float,
    cap_N: np.ndarray | float,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """FORCE_SET equivalent of the stiffness law: clip(K·(q_d − q)/r, floor, cap) in N."""
    if out is None:
        out = np.empty_like(q)
    np.subtract(q_d, q, out=out)
    out *= k_nm_per_rad
    out /= moment_arm
    np.maximum(out, floor_N, out=out)
    np.minimum(out, cap_N, out=out)
    return out
