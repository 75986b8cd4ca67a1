"""MediaPipe landmarks → Kinect joints (axes, mirror, sources, tracking states) and the hand-state rules, on
landmarks built here (the real models run in test_mediapipe_host.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleimpedance.drivers.mediapipe import landmarks as lm
from teleimpedance.runtime.hal import JOINT, JOINT_NAMES, HandShape, TrackingState


def test_the_joint_and_state_numbers_are_the_hals():
    assert [lm.SPINE_BASE, lm.SHOULDER_L, lm.WRIST_R, lm.SPINE_SHOULDER, lm.THUMB_R] == [
        JOINT[n] for n in ("SpineBase", "ShoulderLeft", "WristRight", "SpineShoulder", "ThumbRight")
    ]
    assert lm.N_JOINTS == len(JOINT_NAMES)
    assert (lm.NOT_TRACKED, lm.INFERRED, lm.TRACKED) == tuple(int(s) for s in TrackingState)
    assert (lm.UNKNOWN, lm.HAND_NOT_TRACKED, lm.OPEN, lm.CLOSED, lm.LASSO) == tuple(int(s) for s in HandShape)


def _pose() -> tuple[np.ndarray, np.ndarray]:
    """A person facing the camera in MediaPipe world coordinates (x image right, y down, z away); their left
    is the image's right (+x)."""
    p = np.zeros((33, 3))
    for left, right, (x, y, z) in (
        (11, 12, (0.18, -0.45, 0.0)),  # shoulders
        (13, 14, (0.20, -0.18, -0.05)),  # elbows
        (15, 16, (0.22, 0.05, -0.20)),  # wrists
        (17, 18, (0.24, 0.10, -0.24)),
        (19, 20, (0.22, 0.12, -0.26)),
        (21, 22, (0.20, 0.08, -0.24)),
        (23, 24, (0.10, 0.0, 0.0)),  # hips
        (25, 26, (0.10, 0.45, 0.0)),
        (27, 28, (0.10, 0.85, 0.0)),
        (31, 32, (0.10, 0.90, -0.1)),
        (7, 8, (0.07, -0.65, 0.0)),  # ears
    ):
        p[left] = (x, y, z)
        p[right] = (-x, y, z)
    vis = np.full(33, 0.9)
    return p, vis


def test_axes_the_persons_left_is_the_sensors_right_up_is_y_towards_the_camera_is_minus_z():
    p, vis = _pose()
    joints, tracking, hands = lm.kinect_frame(p, vis)
    assert joints[lm.SHOULDER_L, 0] == pytest.approx(-0.18) and joints[lm.SHOULDER_R, 0] == pytest.approx(0.18)
    assert joints[lm.HEAD, 1] == pytest.approx(0.65) and joints[lm.SPINE_BASE].tolist() == [0.0, 0.0, 0.0]
    assert joints[lm.WRIST_L, 2] == pytest.approx(-0.20)  # nearer the camera than the hips
    np.testing.assert_allclose(joints[lm.HAND_L], [-0.23, -0.11, -0.25])  # mid(pinky, index knuckles)
    np.testing.assert_allclose(joints[lm.SPINE_MID], 0.5 * (joints[lm.SPINE_BASE] + joints[lm.SPINE_SHOULDER]))
    assert (tracking[[lm.SHOULDER_L, lm.WRIST_R, lm.HEAD]] == lm.TRACKED).all()
    assert tracking[lm.SPINE_MID] == tracking[lm.NECK] == lm.INFERRED
    assert tracking[lm.HANDTIP_L] == lm.INFERRED  # no hand: the pose's knuckle stands in
    assert hands == (lm.HAND_NOT_TRACKED, lm.HAND_NOT_TRACKED)
    # the Kinect frame is a rotation of MediaPipe's: distances are kept
    assert np.linalg.norm(joints[lm.ELBOW_L] - joints[lm.WRIST_L]) == pytest.approx(np.linalg.norm(p[13] - p[15]))


def test_a_mirrored_image_gives_the_same_joints():
    p, vis = _pose()
    p[15] = (0.30, -0.40, -0.1)  # left wrist raised: an asymmetric pose
    mirrored = p[lm._SWAP] * [-1, 1, 1]  # what the model reports on a mirror image
    a = lm.kinect_frame(p, vis)[0]
    b = lm.kinect_frame(mirrored, vis, mirrored=True)[0]
    np.testing.assert_allclose(a, b, atol=1e-12)


def test_visibility_gives_the_tracking_state():
    p, vis = _pose()
    vis[13], vis[16] = 0.3, 0.05
    tracking = lm.kinect_frame(p, vis)[1]
    assert tracking[lm.ELBOW_L] == lm.INFERRED and tracking[lm.WRIST_R] == lm.NOT_TRACKED
    assert (lm.kinect_frame(None, None)[1] == lm.NOT_TRACKED).all()


def _hand(bends_deg: dict[str, float], thumb_deg: float = 30.0) -> np.ndarray:
    """21 hand landmarks (m): fingers in a plane, each bent by its total angle spread over its three joints."""
    h = np.zeros((21, 3))
    for k, (name, idx) in enumerate(lm.FINGERS.items()):
        base = np.array([(k - 1.5) * 0.02, -0.09, 0.0])  # MCP: 9 cm above the wrist
        h[idx[0]] = base
        direction, per = -math.pi / 2, math.radians(bends_deg.get(name, 0.0)) / 3
        pt = base
        for j, length in zip(idx[1:], (0.04, 0.025, 0.02), strict=True):
            direction += per
            pt = pt + length * np.array([0.0, math.sin(direction), math.cos(direction)])
            h[j] = pt
    h[[1, 2, 3, 4]] = [(0.03, -0.02 * i, 0.0) for i in range(1, 5)]
    return h


@pytest.mark.parametrize(
    "bends, state",
    [
        ({}, lm.OPEN),
        ({"index": 250, "middle": 260, "ring": 255, "little": 240}, lm.CLOSED),
        ({"ring": 250, "little": 240}, lm.LASSO),
        ({"index": 30, "middle": 40, "ring": 150, "little": 200}, lm.LASSO),
        ({"index": 90}, lm.UNKNOWN),  # half bent: neither extended nor curled
        ({"middle": 250, "ring": 250, "little": 250}, lm.UNKNOWN),  # pointing: no Kinect state
        ({"index": 250, "middle": 250}, lm.UNKNOWN),
    ],
)
def test_hand_states_from_finger_bends(bends, state):
    hand = _hand(bends)
    for name, b in bends.items():  # the built bend, plus the finger's splay from the wrist (under 20°)
        assert 0 <= lm.finger_bend(hand, lm.FINGERS[name]) - math.radians(min(b, 180)) < math.radians(20) or b > 180
    assert lm.hand_state(hand) == state
    rotated = hand @ np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]).T + 0.3  # any metric frame
    assert lm.hand_state(rotated) == state
    assert lm.hand_state(None) == lm.HAND_NOT_TRACKED


def test_a_hand_is_placed_at_its_wrist_and_gives_its_sides_state():
    p, vis = _pose()
    closed = _hand({"index": 250, "middle": 250, "ring": 250, "little": 250})
    joints, tracking, hands = lm.kinect_frame(p, vis, (None, closed))
    assert hands == (lm.HAND_NOT_TRACKED, lm.CLOSED)
    placed = lm.to_kinect(closed) - lm.to_kinect(closed)[0] + joints[lm.WRIST_R]
    np.testing.assert_allclose(joints[lm.HANDTIP_R], placed[lm.HAND_TIP])
    assert tracking[lm.HANDTIP_R] == lm.TRACKED


def test_hands_go_to_the_nearest_wrist_in_the_image_one_per_side():
    pose_image = np.zeros((33, 2))
    pose_image[15], pose_image[16] = (0.7, 0.6), (0.3, 0.6)  # person's left wrist on the image's right
    assert lm.match_hands(pose_image, [np.array([0.31, 0.62]), np.array([0.69, 0.58])]) == [1, 0]
    assert lm.match_hands(pose_image, [np.array([0.5, 0.1])]) == [None]  # nobody's hand
    assert lm.match_hands(pose_image, [np.array([0.35, 0.6]), np.array([0.31, 0.6])]) == [None, 1]  # nearer wins
    assert lm.match_hands(pose_image, [np.array([0.31, 0.6])], mirrored=True) == [0]
    assert lm.match_hands(None, [np.array([0.3, 0.6])]) == [None]
