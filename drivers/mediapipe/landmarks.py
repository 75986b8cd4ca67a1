"""MediaPipe landmarks → the 25 Kinect V2 joints in the Kinect's camera axes, and hand states from hand landmarks.

Pure numpy (loaded in the tracker environment by the host and in the project's environment by the tests).

**Axes.** MediaPipe's pose *world* landmarks are metric, with x to the image's right, y down and z away from the
camera, origin at the midpoint of the hips. Kinect camera space has +X to the sensor's left, +Y up, +Z away
from the sensor towards the operator. For an image that is not mirrored (image right = the camera's right):
``X = -x, Y = -y, Z = z`` (a rotation, det +1). The origin stays at the hips (SpineBase = 0): a single camera
measures no distance, and the space-vector angles need none. ``mirrored`` (a camera that delivers a mirror
image, as some webcams do) flips x back and swaps MediaPipe's left and right, which then name the person's
other side.

**Joints** (``SOURCES``): a Kinect joint is a pose landmark, a midpoint of two, or a hand landmark when that hand
was found (placed by moving the hand's world landmarks so that its wrist sits on the pose's wrist):

===================  =========================================  ==================================================
Kinect               MediaPipe pose (hand)                       note
===================  =========================================  ==================================================
SpineBase            mid(23 left_hip, 24 right_hip)              the origin
SpineShoulder        mid(11, 12 shoulders)
SpineMid             mid(SpineBase, SpineShoulder)               inferred at best
Neck                 SpineShoulder + ½ (mid(7, 8 ears) − it)      inferred at best
Head                 mid(7, 8 ears)
Shoulder/Elbow/Wrist 11/13/15 (left), 12/14/16 (right)
Hand                 mid(17 pinky, 19 index knuckles)            the hand's centre
HandTip              (hand 12, middle tip) else 19               inferred without the hand
Thumb                (hand 4, thumb tip) else 21 / 22            inferred without the hand
Hip/Knee/Ankle/Foot  23/25/27/31 (left), 24/26/28/32 (right)     Foot = foot_index
===================  =========================================  ==================================================

Tracking state: ``TRACKED`` when every source's visibility is at least ``visible`` (0.5), ``NOT_TRACKED`` when one
is below ``hidden`` (0.1), ``INFERRED`` otherwise (and for the derived joints at best); hand landmarks count as
visible. No person: every joint ``NOT_TRACKED``.

**Hand states** (``hand_state``; the paper's Kinect states from MediaPipe's 21 hand landmarks): for each of the
index, middle, ring and little fingers, its bend is the sum of the three angles between its successive segments
wrist→MCP→PIP→DIP→tip (0 for a straight finger in line with the palm, about 250° for a fist); a finger is
*extended* below ``EXTENDED_RAD`` (60°) and *curled* above ``CURLED_RAD`` (120°). OPEN: all four extended;
CLOSED: all four curled; LASSO: index and middle extended, ring and little curled (the Kinect's lasso, §2.1);
anything else UNKNOWN. The thumb is not used (it is what varies most between people's open and closed hands).
A side without a hand found is NOT_TRACKED. Hands are matched to the body's wrists in the image: each detected
hand goes to the pose wrist nearest its own wrist landmark, if within ``MATCH_DISTANCE`` (0.1 of the image).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

N_JOINTS = 25
# Kinect V2 JointType order (runtime/hal/skeleton.py JOINT_NAMES; repeated here: the host cannot import the HAL)
(
    SPINE_BASE,
    SPINE_MID,
    NECK,
    HEAD,
    SHOULDER_L,
    ELBOW_L,
    WRIST_L,
    HAND_L,
    SHOULDER_R,
    ELBOW_R,
    WRIST_R,
    HAND_R,
    HIP_L,
    KNEE_L,
    ANKLE_L,
    FOOT_L,
    HIP_R,
    KNEE_R,
    ANKLE_R,
    FOOT_R,
    SPINE_SHOULDER,
    HANDTIP_L,
    THUMB_L,
    HANDTIP_R,
    THUMB_R,
) = range(N_JOINTS)

NOT_TRACKED, INFERRED, TRACKED = 0, 1, 2
UNKNOWN, HAND_NOT_TRACKED, OPEN, CLOSED, LASSO = 0, 1, 2, 3, 4

#: Kinect joint → the pose landmarks it is the mean of (one or two).
SOURCES: dict[int, tuple[int, ...]] = {
    SPINE_BASE: (23, 24),
    SPINE_SHOULDER: (11, 12),
    HEAD: (7, 8),
    SHOULDER_L: (11,),
    ELBOW_L: (13,),
    WRIST_L: (15,),
    HAND_L: (17, 19),
    HANDTIP_L: (19,),
    THUMB_L: (21,),
    SHOULDER_R: (12,),
    ELBOW_R: (14,),
    WRIST_R: (16,),
    HAND_R: (18, 20),
    HANDTIP_R: (20,),
    THUMB_R: (22,),
    HIP_L: (23,),
    KNEE_L: (25,),
    ANKLE_L: (27,),
    FOOT_L: (31,),
    HIP_R: (24,),
    KNEE_R: (26,),
    ANKLE_R: (28,),
    FOOT_R: (32,),
}
#: Pose landmarks of the person's left side and their right-side partners (swapped for a mirrored image).
_LR_PAIRS = [(1, 4), (2, 5), (3, 6), (7, 8), (9, 10)] + [(i, i + 1) for i in range(11, 33, 2)]
_SWAP = np.arange(33)
for _a, _b in _LR_PAIRS:
    _SWAP[_a], _SWAP[_b] = _b, _a

EXTENDED_RAD = math.radians(60)
CURLED_RAD = math.radians(120)
MATCH_DISTANCE = 0.1
FINGERS = {"index": (5, 6, 7, 8), "middle": (9, 10, 11, 12), "ring": (13, 14, 15, 16), "little": (17, 18, 19, 20)}
HAND_TIP, HAND_THUMB = 12, 4


def finger_bend(hand: np.ndarray, finger: tuple[int, int, int, int]) -> float:
    """Sum of the angles between successive segments wrist→MCP→PIP→DIP→tip, rad (hand: (21, 3) landmarks)."""
    points = hand[[0, *finger]]
    seg = np.diff(points, axis=0)
    total = 0.0
    for a, b in itertools.pairwise(seg):
        total += math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b)))
    return total


def hand_state(hand: np.ndarray | None) -> int:
    """The Kinect hand state of one hand's (21, 3) landmarks (any metric frame), by the rules above."""
    if hand is None:
        return HAND_NOT_TRACKED
    bends = {name: finger_bend(hand, f) for name, f in FINGERS.items()}
    extended = {n for n, b in bends.items() if b < EXTENDED_RAD}
    curled = {n for n, b in bends.items() if b > CURLED_RAD}
    if len(extended) == 4:
        return OPEN
    if len(curled) == 4:
        return CLOSED
    if extended == {"index", "middle"} and curled == {"ring", "little"}:
        return LASSO
    return UNKNOWN


def to_kinect(points: np.ndarray, mirrored: bool = False) -> np.ndarray:
    """MediaPipe world (x right, y down, z away) → Kinect camera axes (X the sensor's left, Y up, Z away)."""
    out = np.empty_like(points, dtype=np.float64)
    out[..., 0] = points[..., 0] if mirrored else -points[..., 0]
    out[..., 1] = -points[..., 1]
    out[..., 2] = points[..., 2]
    return out


def match_hands(
    pose_image: np.ndarray | None, hand_wrists_image: list[np.ndarray], mirrored: bool = False
) -> list[int | None]:
    """For each detected hand (its wrist in normalised image coordinates), the body side it belongs to (0 the
    person's left, 1 the right) or ``None``; at most one hand per side (the nearer one wins)."""
    if pose_image is None or not hand_wrists_image:
        return [None] * len(hand_wrists_image)
    wrists = pose_image[[15, 16]] if not mirrored else pose_image[[16, 15]]
    best: dict[int, tuple[float, int]] = {}
    out: list[int | None] = [None] * len(hand_wrists_image)
    for h, w in enumerate(hand_wrists_image):
        d = np.linalg.norm(wrists[:, :2] - np.asarray(w)[:2], axis=1)
        side = int(np.argmin(d))
        if d[side] <= MATCH_DISTANCE and (side not in best or d[side] < best[side][0]):
            if side in best:
                out[best[side][1]] = None
            best[side] = (float(d[side]), h)
            out[h] = side
    return out


def kinect_frame(
    pose_world: np.ndarray | None,
    visibility: np.ndarray | None,
    hands_world: tuple[np.ndarray | None, np.ndarray | None] = (None, None),
    *,
    mirrored: bool = False,
    visible: float = 0.5,
    hidden: float = 0.1,
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """``(joints (25, 3) m, tracking (25,) uint8, (left, right) hand states)`` from MediaPipe's pose world landmarks
    ``(33, 3)`` with their visibility ``(33,)`` and the person's (left, right) hand world landmarks ``(21, 3)``."""
    joints = np.zeros((N_JOINTS, 3))
    tracking = np.zeros(N_JOINTS, np.uint8)
    if pose_world is None or visibility is None:
        return joints, tracking, (HAND_NOT_TRACKED, HAND_NOT_TRACKED)
    pw = np.asarray(pose_world, dtype=np.float64)
    vis = np.asarray(visibility, dtype=np.float64)
    if mirrored:
        pw, vis = pw[_SWAP], vis[_SWAP]
    pk = to_kinect(pw, mirrored)

    def state(v: float) -> int:
        return TRACKED if v >= visible else (NOT_TRACKED if v < hidden else INFERRED)

    for joint, src in SOURCES.items():
        joints[joint] = pk[list(src)].mean(axis=0)
        tracking[joint] = state(float(vis[list(src)].min()))
    joints[SPINE_MID] = 0.5 * (joints[SPINE_BASE] + joints[SPINE_SHOULDER])
    tracking[SPINE_MID] = min(INFERRED, tracking[SPINE_BASE], tracking[SPINE_SHOULDER])
    joints[NECK] = joints[SPINE_SHOULDER] + 0.5 * (joints[HEAD] - joints[SPINE_SHOULDER])
    tracking[NECK] = min(INFERRED, tracking[HEAD], tracking[SPINE_SHOULDER])
    states = []
    for hand, wrist, tip, thumb in (
        (hands_world[0], WRIST_L, HANDTIP_L, THUMB_L),
        (hands_world[1], WRIST_R, HANDTIP_R, THUMB_R),
    ):
        if hand is None:
            states.append(HAND_NOT_TRACKED)
            for j in (tip, thumb):  # the pose's knuckle and thumb points: a guess at the tip
                tracking[j] = min(tracking[j], INFERRED)
            continue
        hk = to_kinect(np.asarray(hand, dtype=np.float64), mirrored)
        placed = hk - hk[0] + joints[wrist]
        joints[tip], joints[thumb] = placed[HAND_TIP], placed[HAND_THUMB]
        tracking[tip] = tracking[thumb] = max(tracking[wrist], INFERRED)
        states.append(hand_state(hk))
    return joints, tracking, (states[0], states[1])
