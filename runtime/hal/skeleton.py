"""The ``SkeletonTracker`` contract: an operator's body as 25 Kinect V2 joints in the camera frame, with hand states.

What must hold:
- ``rate_hz`` (the tracker's nominal frame rate) is known before ``configure()``.
- ``read()`` returns a :class:`SkeletonFrame`: ``joints`` (m, ``(25, 3)``, float64, the device's own copy) in
  :data:`JOINT_NAMES` order (Kinect V2 ``JointType`` order), in the **camera frame** of the Kinect: +X to the
  sensor's left, +Y up, +Z out of the sensor towards the operator (a right-handed frame; a driver whose sensor
  has no depth origin, a monocular camera, documents where its origin is: the axes are what angles need);
  ``tracking`` (``(25,)`` int8 :class:`TrackingState`); ``hand_states`` ``(left, right)`` as
  :class:`HandShape` values (the Kinect SDK's ``HandState``; the operator's left and right, not the image's);
  ``stamp_ns`` (CLOCK_MONOTONIC of the camera frame the joints come from, or the injected clock's time for a
  simulated tracker); ``seq`` (camera frames so far: a frame read twice has the same ``seq`` and the
  :data:`~flags.STALE` flag).
- No body in view is a frame whose joints are all ``NOT_TRACKED`` (positions zero) and whose hand states are
  ``NOT_TRACKED``; it is not an error.
- A joint with a non-finite coordinate is marked ``NOT_TRACKED``, its position replaced by its last finite one
  (zeros before any), the frame flagged :data:`~flags.NONFINITE` and counted (``reading_nonfinite``); a tracking
  or hand state outside its enum becomes ``NOT_TRACKED`` / ``UNKNOWN`` (counted, ``reading_invalid_state``).
  A reading of the wrong shape cannot be repaired: counted (``reading_malformed``), :class:`DeviceFault`.
- A tracker takes no commands: ``write()`` is not part of the contract; its safe action does nothing.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

import numpy as np

from . import arrays
from . import flags as F
from .lifecycle import Device

#: Kinect V2 ``JointType`` order (the index is the Kinect SDK's enum value).
JOINT_NAMES: tuple[str, ...] = (
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
    "SpineShoulder",
    "HandTipLeft",
    "ThumbLeft",
    "HandTipRight",
    "ThumbRight",
)
N_JOINTS = len(JOINT_NAMES)
#: ``JOINT[name]`` is the row of that joint in ``SkeletonFrame.joints``.
JOINT: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Index of the operator's left and right hand in ``SkeletonFrame.hand_states``.
LEFT_HAND, RIGHT_HAND = 0, 1

#: The space-vector angles of one human arm (Kinect paper eqs. 1-4; docs/skeleton.md): what
#: ``tasks/space_vector.py`` computes from a frame and what ``hal_sim/skeleton.py`` drives its body with.
ARM_ANGLE_NAMES: tuple[str, ...] = (
    "shoulder_pitch",
    "shoulder_yaw",
    "shoulder_roll",
    "elbow_pitch",
    "elbow_roll",
    "hand_yaw",
)


class TrackingState(IntEnum):
    """Per joint, as the Kinect SDK's ``TrackingState``."""

    NOT_TRACKED = 0
    INFERRED = 1  # estimated from the others (occluded, or a monocular guess)
    TRACKED = 2


class HandShape(IntEnum):
    """Per hand, the Kinect SDK's ``HandState`` (renamed: ``HandState`` is the dexterous hand's reading here)."""

    UNKNOWN = 0  # seen, but no state could be decided
    NOT_TRACKED = 1  # no hand seen
    OPEN = 2
    CLOSED = 3
    LASSO = 4  # closed with the index and middle fingers extended


_TRACKING_VALUES = frozenset(int(s) for s in TrackingState)
_HAND_VALUES = frozenset(int(s) for s in HandShape)


@dataclass(slots=True)
class SkeletonFrame:
    joints: np.ndarray  # m, (25, 3), camera frame
    tracking: np.ndarray  # (25,) int8 TrackingState
    hand_states: tuple[int, int]  # (left, right) HandShape
    stamp_ns: int
    seq: int = 0  # camera frames so far (0: none yet)
    flags: int = 0

    def tracked(self, *names: str) -> bool:
        """Whether every joint named is at least ``INFERRED``."""
        t = self.tracking
        return all(t[JOINT[n]] != TrackingState.NOT_TRACKED for n in names)


def empty_frame(stamp_ns: int = 0, seq: int = 0) -> SkeletonFrame:
    """The frame of a tracker that sees nobody."""
    return SkeletonFrame(
        np.zeros((N_JOINTS, 3)),
        np.zeros(N_JOINTS, np.int8),
        (HandShape.NOT_TRACKED, HandShape.NOT_TRACKED),
        stamp_ns,
        seq,
    )


class SkeletonTracker(Device):
    """Abstract body tracker. Subclasses implement :meth:`_read_raw` (the newest frame, unchecked)."""

    kind: ClassVar[str] = "skeleton"

    def __init__(self, *, rate_hz: float, strict: bool = False) -> None:
        super().__init__(strict=strict)
        if not rate_hz > 0:
            raise ValueError("skeleton tracker rate_hz must be > 0")
        self.rate_hz = float(rate_hz)
        self._last_joints = np.zeros((N_JOINTS, 3))
        self._last_seq = -1
        self.frames_delivered = 0  # distinct frames (by seq) read so far

    def read(self) -> SkeletonFrame:
        self._require_readable()
        raw = self._read_raw()
        try:
            frame = self._checked(raw)
        except arrays.BadValue as exc:
            self._malformed_reading(exc)
        if frame.seq == self._last_seq:
            frame.flags |= F.STALE
        else:
            self._last_seq = frame.seq
            self.frames_delivered += 1
        return frame

    def _checked(self, raw: SkeletonFrame) -> SkeletonFrame:
        arrays.require(raw, SkeletonFrame, "skeleton frame")
        joints = arrays.owned(raw.joints, "joints")
        if joints.shape != (N_JOINTS, 3):
            raise arrays.BadValue(f"joints must have shape ({N_JOINTS}, 3), got {joints.shape}")
        try:
            tracking = np.array(raw.tracking, dtype=np.int8)
            hands = tuple(int(h) for h in raw.hand_states)
        except (TypeError, ValueError, OverflowError) as exc:
            raise arrays.BadValue(f"tracking and hand states must be integers ({exc})") from None
        if tracking.shape != (N_JOINTS,) or len(hands) != 2:
            raise arrays.BadValue(
                f"tracking must have shape ({N_JOINTS},) and hand_states 2 entries, got {tracking.shape}, {len(hands)}"
            )
        flags = int(raw.flags)
        if not set(tracking.tolist()) <= _TRACKING_VALUES or not set(hands) <= _HAND_VALUES:
            bad_t = ~np.isin(tracking, list(_TRACKING_VALUES))
            tracking[bad_t] = TrackingState.NOT_TRACKED
            hands = tuple(h if h in _HAND_VALUES else int(HandShape.UNKNOWN) for h in hands)
            self.count_fault("reading_invalid_state", f"{self._name()}: tracking or hand state outside its enum")
        values = joints.ravel().tolist()
        if all(map(math.isfinite, values)):
            self._last_joints = joints.copy()  # own copy: a caller scribbling on its frame changes nothing here
        else:
            bad = ~np.isfinite(joints).all(axis=1)
            joints[bad] = self._last_joints[bad]
            tracking[bad] = TrackingState.NOT_TRACKED
            flags |= F.NONFINITE
            self._last_joints = joints.copy()
            self.count_fault("reading_nonfinite", f"{self._name()}: {int(bad.sum())} joints not finite")
        return SkeletonFrame(joints, tracking, (hands[0], hands[1]), int(raw.stamp_ns), int(raw.seq), flags)

    @abstractmethod
    def _read_raw(self) -> SkeletonFrame:
        """The newest frame (possibly the same one as last time: same ``seq``)."""
