"""Space-vector joint angles (Kinect paper §5.1, eqs. 1-4) from a skeleton frame, and the robot joint targets.

Points (the paper's Fig. 8 has no labels in the text we have; this is the reading, docs/skeleton.md): for the
operator's left arm O = SpineShoulder, D = ShoulderRight (the other shoulder), E = ShoulderLeft, F = ElbowLeft,
G = WristLeft, N = HandLeft, Q = ThumbLeft; the right arm uses the mirrored table. Angles of one arm
(:data:`~teleimpedance.runtime.hal.ARM_ANGLE_NAMES`), each an angle between two vectors by eq. 2, evaluated as
``atan2(|a × b|, a · b)`` (the same angle as the arccos of the normalised dot product, without its loss of
precision near 0 and π):

===============  =====================================  =========================================================
angle            vectors                                 sign (unsigned angles are in [0, π])
===============  =====================================  =========================================================
shoulder pitch   DE, EF                                  unsigned. DE, the full shoulder line, in place of the
                                                         paper's OE: O lies on it, so the angle is the same, with
                                                         half the noise (reference C1's 3° at 5 mm needs it)
shoulder yaw     D, O, F projected on the Kinect's XOZ   from the shoulder line DE to O→F, positive forward
                 plane (∠KOJ, K = F', J = D')            (towards the camera); = π − ∠KOJ
shoulder roll    ME = EF × DE, LE = EF × FG (eq. 3)      from ME to LE about EF, right-handed in the Kinect frame
elbow pitch      EF, FG                                  unsigned (0 = straight arm)
elbow roll       LE, GN                                  unsigned (π/2 = hand in the arm plane)
hand yaw         GN, GQ                                  unsigned
===============  =====================================  =========================================================

The operator's right arm is computed as a left arm on its points mirrored through the camera's YZ plane
(X → −X), so a mirror-symmetric posture gives the same six angles on both arms.

Singular poses hold the last value: a straight elbow (``|LE| < sin(straight_rad) |EF| |FG|``) holds the
shoulder and elbow roll (reference C1); an upper arm along the shoulder line (``|ME|`` likewise) holds the
shoulder roll; an O→F or shoulder line with no horizontal extent holds the yaw; a vector of zero length holds
the angles built on it. An arm with a point that is not tracked keeps all its last angles (``held`` counts it).

Robot joint targets (``Posture.joints``, the sim arm's joints base_yaw, shoulder_pitch, elbow_pitch, wrist_roll,
wrist_pitch, tool_roll): the human left arm drives the robot's right arm and the human right arm its left arm (the
paper's mirror, §6.1). The paper maps its angles one to one onto Baxter's joints; arm6's shoulder is a
yaw-pitch pair, whose exact angles for the upper arm are the azimuth and elevation of EF in the robot base frame of
eq. 4 (``X_B = −Z_K, Y_B = X_K, Z_B = Y_K``: forward, the robot's left, up; a reflection, det −1: it is the
mirror): ``base_yaw = atan2(y_B, x_B)`` (held while the upper arm is within ``vertical_rad`` of vertical),
``shoulder_pitch = atan2(−z_B, hypot(x_B, y_B))`` (positive down). Then ``elbow_pitch = −ε`` (a flexed human
elbow lifts the forearm), ``wrist_roll = ρ``, ``wrist_pitch = η − π/2``, ``tool_roll = h − HAND_YAW_NEUTRAL``;
the robot's left arm is the mirror image (base_yaw, wrist_roll and tool_roll change sign), plus ``offsets``.

What must hold: noise-free frames of the simulated body (hal_sim/skeleton.py) give its ground-truth angles within
1e-9 rad away from singular poses; the computation is plain float arithmetic (about 10 µs per frame for both arms).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teleimpedance.runtime.hal import JOINT, SkeletonFrame, SkeletonTracker, TrackingState
from teleimpedance.runtime.ports import Port

#: The thumb angle h at which the robot's tool roll is zero, rad.
HAND_YAW_NEUTRAL = 0.5
#: Robot arms in ``Posture.joints`` order, and the human arm (``SkeletonFrame`` side) that drives each.
ROBOT_ARMS = ("right", "left")
_POINTS = {
    "left": ("SpineShoulder", "ShoulderRight", "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft", "ThumbLeft"),
    "right": ("SpineShoulder", "ShoulderLeft", "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "ThumbRight"),
}
_ROWS = {side: tuple(JOINT[n] for n in names) for side, names in _POINTS.items()}
_ROWS_L, _ROWS_R = _ROWS["left"], _ROWS["right"]
assert int(TrackingState.NOT_TRACKED) == 0  # compute() tests tracking by truth value


@dataclass(slots=True)
class Posture:
    """One frame's angles: ``angles[i]`` of the human arm ``("left", "right")[i]`` (ARM_ANGLE_NAMES order, rad),
    ``joints[j]`` the targets of robot arm ``ROBOT_ARMS[j]`` (rad), ``tracked[i]``: human arm i was fully tracked
    in this frame (else its values are the held ones)."""

    angles: np.ndarray  # (2, 6)
    joints: np.ndarray  # (2, 6)
    tracked: tuple[bool, bool]
    stamp_ns: int  # the frame's camera time
    seq: int  # the frame's seq


class SpaceVectorArm:
    """The held state and the computation for one human arm (see the module docstring)."""

    __slots__ = ("angles", "held", "joints", "mirror", "side", "sin_straight", "sin_vertical")

    def __init__(self, side: str, *, straight_rad: float = 0.15, vertical_rad: float = 0.1) -> None:
        self.side = side
        self.mirror = side == "right"
        self.sin_straight = math.sin(straight_rad)
        self.sin_vertical = math.sin(vertical_rad)
        self.angles = [math.pi / 2, 0.0, 0.0, 0.0, math.pi / 2, HAND_YAW_NEUTRAL]
        self.joints = [0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0]
        self.held = 0  # frames whose points were not all tracked

    def update(self, points: Sequence[Sequence[float]]) -> None:
        """New angles and robot joints from the seven points (O, D, E, F, G, N, Q), camera frame, m.

        Written out in scalars: the vector helpers above cost a function call each, which is half the time.
        """
        o, d, e, f, g, n, q = points
        m = -1.0 if self.mirror else 1.0  # mirror through the YZ plane: X -> -X
        atan2, sqrt = math.atan2, math.sqrt
        # DE, EF, FG, GN, GQ
        ax, ay, az = m * (e[0] - d[0]), e[1] - d[1], e[2] - d[2]
        bx, by, bz = m * (f[0] - e[0]), f[1] - e[1], f[2] - e[2]
        cx, cy, cz = m * (g[0] - f[0]), g[1] - f[1], g[2] - f[2]
        nx, ny, nz = m * (n[0] - g[0]), n[1] - g[1], n[2] - g[2]
        qx, qy, qz = m * (q[0] - g[0]), q[1] - g[1], q[2] - g[2]
        l_de = sqrt(ax * ax + ay * ay + az * az)
        l_ef = sqrt(bx * bx + by * by + bz * bz)
        l_fg = sqrt(cx * cx + cy * cy + cz * cz)
        out = self.angles
        if l_de > 0.0 and l_ef > 0.0:
            # ME = EF x DE (eq. 3); |DE x EF| = |ME|
            mx, my, mz = by * az - bz * ay, bz * ax - bx * az, bx * ay - by * ax
            l_me = sqrt(mx * mx + my * my + mz * mz)
            out[0] = atan2(l_me, ax * bx + ay * by + az * bz)
        else:
            mx = my = mz = l_me = 0.0
        # shoulder yaw: in the horizontal (XOZ) plane, from the shoulder line to O -> F, positive forward
        vx, vz = m * (f[0] - o[0]), f[2] - o[2]
        if ax * ax + az * az > 1e-8 and vx * vx + vz * vz > 1e-8:
            out[1] = -atan2(az * vx - ax * vz, ax * vx + az * vz)
        # LE = EF x FG (eq. 3)
        lx, ly, lz = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
        l_le = sqrt(lx * lx + ly * ly + lz * lz)
        if l_ef > 0.0 and l_fg > 0.0:
            out[3] = atan2(l_le, bx * cx + by * cy + bz * cz)
        l_gn = sqrt(nx * nx + ny * ny + nz * nz)
        if l_le >= self.sin_straight * l_ef * l_fg and l_le > 0.0:  # not a straight elbow: the rolls exist
            if l_me >= self.sin_straight * l_ef * l_de and l_me > 0.0:
                # from ME to LE about EF: atan2((ME x LE) . EF / |EF|, ME . LE)
                kx, ky, kz = my * lz - mz * ly, mz * lx - mx * lz, mx * ly - my * lx
                out[2] = atan2((kx * bx + ky * by + kz * bz) / l_ef, mx * lx + my * ly + mz * lz)
            if l_gn > 0.0:
                kx, ky, kz = ly * nz - lz * ny, lz * nx - lx * nz, lx * ny - ly * nx
                out[4] = atan2(sqrt(kx * kx + ky * ky + kz * kz), lx * nx + ly * ny + lz * nz)
        if l_gn > 0.0 and (qx or qy or qz):
            kx, ky, kz = ny * qz - nz * qy, nz * qx - nx * qz, nx * qy - ny * qx
            out[5] = atan2(sqrt(kx * kx + ky * ky + kz * kz), nx * qx + ny * qy + nz * qz)
        j = self.joints
        if l_ef > 0.0:
            xb, yb, zb = -bz, bx, by  # eq. 4 (on the mirrored EF for the right arm)
            horizontal = math.hypot(xb, yb)
            if horizontal >= self.sin_vertical * l_ef:
                j[0] = atan2(yb, xb)
            j[1] = atan2(-zb, horizontal)
        j[2] = -out[3]
        j[3] = out[2]
        j[4] = out[4] - math.pi / 2
        j[5] = out[5] - HAND_YAW_NEUTRAL


class SpaceVectorAngles:
    """Task: each new frame of the tracker → ``frame`` (the frame) and ``posture`` (:class:`Posture`).

    Ports: writes ``frame`` (every new :class:`SkeletonFrame`, for the hand-state switch) and ``posture``. A
    stale read (same ``seq``) writes nothing. ``offsets`` (2, 6) rad are added to the robot joints
    (``ROBOT_ARMS`` order). A tracker that raises is not caught here: the daemon reports it to its authority.
    """

    def __init__(
        self,
        tracker: SkeletonTracker | None = None,
        *,
        straight_rad: float = 0.15,
        vertical_rad: float = 0.1,
        offsets: Sequence[Sequence[float]] | None = None,
        name: str = "space_vector",
    ) -> None:
        if not 0.0 < straight_rad < math.pi / 2 or not 0.0 < vertical_rad < math.pi / 2:
            raise ValueError("straight_rad and vertical_rad must be in (0, π/2)")
        self.name = name
        self.tracker = tracker
        self.arms = (
            SpaceVectorArm("left", straight_rad=straight_rad, vertical_rad=vertical_rad),
            SpaceVectorArm("right", straight_rad=straight_rad, vertical_rad=vertical_rad),
        )
        self.offsets = np.zeros((2, 6)) if offsets is None else np.asarray(offsets, float).reshape(2, 6)
        self._offset = bool(self.offsets.any())
        self.frame: Port[SkeletonFrame] = Port("skeleton_frame")
        self.posture: Port[Posture] = Port("posture")
        self._seq = -1
        self.frames = 0

    def step(self, now_ns: int, period_s: float) -> None:
        assert self.tracker is not None, "SpaceVectorAngles.step needs a tracker (or call compute())"
        frame = self.tracker.read()
        if frame.seq == self._seq:
            return
        self._seq = frame.seq
        self.frame.write(frame, now_ns)
        self.posture.write(self.compute(frame), now_ns)

    def compute(self, frame: SkeletonFrame) -> Posture:
        """The posture of ``frame`` (updates the held angles). Plain lists until the two arrays of the result:
        about half the cost of doing the bookkeeping in numpy."""
        joints = frame.joints.tolist()
        tracking = frame.tracking.tolist()
        left, right = self.arms
        tracked_l = all([tracking[r] for r in _ROWS_L])  # NOT_TRACKED is 0
        if tracked_l:
            left.update([joints[r] for r in _ROWS_L])
        else:
            left.held += 1
        tracked_r = all([tracking[r] for r in _ROWS_R])
        if tracked_r:
            right.update([joints[r] for r in _ROWS_R])
        else:
            right.held += 1
        q = right.joints  # the robot's left arm: the mirror image of its right (base yaw and rolls change sign)
        robot = np.array([left.joints, [-q[0], q[1], q[2], -q[3], q[4], -q[5]]])
        if self._offset:
            robot += self.offsets
        return Posture(np.array([left.angles, right.angles]), robot, (tracked_l, tracked_r), frame.stamp_ns, frame.seq)
