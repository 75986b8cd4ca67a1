"""SkeletonTracker contract: 25 Kinect joints in metres, tracking and hand states in their enums, new frames
numbered, repaired or refused readings counted."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.runtime.hal import (
    JOINT,
    N_JOINTS,
    DeviceFault,
    HandShape,
    SkeletonFrame,
    SkeletonTracker,
    TrackingState,
    flags,
)

from .lifecycle_checks import check_lifecycle


def _ready(subject):
    subject.device.configure()
    subject.advance(0.1)
    return subject.device


def test_identity_and_lifecycle(skeleton_subject):
    sk = skeleton_subject.device
    assert isinstance(sk, SkeletonTracker) and sk.kind == "skeleton" and sk.rate_hz > 0
    check_lifecycle(sk)


def test_a_frame_has_the_25_joints_in_metres_and_valid_states(skeleton_subject):
    sk = _ready(skeleton_subject)
    f = sk.read()
    assert f.joints.shape == (N_JOINTS, 3) and f.joints.dtype == np.float64
    assert f.tracking.shape == (N_JOINTS,)
    assert set(f.tracking.tolist()) <= {int(s) for s in TrackingState}
    assert all(int(h) in {int(s) for s in HandShape} for h in f.hand_states) and len(f.hand_states) == 2
    tracked = f.tracking != TrackingState.NOT_TRACKED
    assert tracked.any()
    # a person, in metres: shoulders 0.2-0.6 m apart, the head above the spine base
    width = np.linalg.norm(f.joints[JOINT["ShoulderLeft"]] - f.joints[JOINT["ShoulderRight"]])
    assert 0.2 < width < 0.6
    assert f.joints[JOINT["Head"], 1] > f.joints[JOINT["SpineBase"], 1]


def test_new_frames_are_numbered_and_a_repeat_is_flagged_stale(skeleton_subject):
    sk = _ready(skeleton_subject)
    a = sk.read()
    b = sk.read()
    assert b.seq == a.seq and b.flags & flags.STALE
    skeleton_subject.advance(0.2)
    c = sk.read()
    assert c.seq > a.seq and not c.flags & flags.STALE
    assert sk.frames_delivered == 2


def test_the_frame_is_the_readers_copy(skeleton_subject):
    sk = _ready(skeleton_subject)
    f = sk.read()
    keep = f.joints.copy()
    f.joints[:] = np.nan
    skeleton_subject.advance(0.0)
    g = sk.read()
    assert np.isfinite(g.joints).all()
    np.testing.assert_array_equal(g.joints, keep)


class _Scripted(SkeletonTracker):
    """A tracker whose next raw frame a test sets: the base class's repairs and refusals, driver-independent."""

    class Settings:  # not registered: the registry's convention checks do not apply
        pass

    def __init__(self) -> None:
        super().__init__(rate_hz=30.0)
        self.raw: object = None

    def _read_raw(self):
        return self.raw


def _frame(seq: int, joints=None, tracking=None, hands=(HandShape.OPEN, HandShape.CLOSED)) -> SkeletonFrame:
    j = np.arange(N_JOINTS * 3, dtype=float).reshape(N_JOINTS, 3) / 100 if joints is None else joints
    t = np.full(N_JOINTS, 2, np.int8) if tracking is None else tracking
    return SkeletonFrame(j, t, hands, 1000 * seq, seq)


def test_nonfinite_joints_become_not_tracked_at_their_last_position():
    sk = _Scripted()
    sk.configure()
    sk.raw = _frame(1)
    first = sk.read()
    bad = first.joints.copy()
    bad[JOINT["ElbowLeft"]] = [np.nan, 0.0, 0.0]
    sk.raw = _frame(2, joints=bad)
    f = sk.read()
    assert f.flags & flags.NONFINITE and sk.faults["reading_nonfinite"] == 1
    assert f.tracking[JOINT["ElbowLeft"]] == TrackingState.NOT_TRACKED
    np.testing.assert_array_equal(f.joints[JOINT["ElbowLeft"]], first.joints[JOINT["ElbowLeft"]])
    assert (f.tracking[np.arange(N_JOINTS) != JOINT["ElbowLeft"]] == TrackingState.TRACKED).all()


def test_states_outside_their_enums_are_repaired_and_counted():
    sk = _Scripted()
    sk.configure()
    tracking = np.full(N_JOINTS, 2, np.int8)
    tracking[3] = 7
    sk.raw = _frame(1, tracking=tracking, hands=(9, HandShape.LASSO))
    f = sk.read()
    assert f.tracking[3] == TrackingState.NOT_TRACKED and f.hand_states == (HandShape.UNKNOWN, HandShape.LASSO)
    assert sk.faults["reading_invalid_state"] == 1


@pytest.mark.parametrize(
    "raw",
    [
        None,
        _frame(1, joints=np.zeros((24, 3))),
        _frame(1, joints="joints"),
        _frame(1, tracking=np.zeros(3, np.int8)),
        SkeletonFrame(np.zeros((N_JOINTS, 3)), np.zeros(N_JOINTS, np.int8), (2,), 0, 1),
    ],
    ids=["none", "24 joints", "string", "short tracking", "one hand"],
)
def test_malformed_frames_are_counted_and_raise_device_fault(raw):
    sk = _Scripted()
    sk.configure()
    sk.raw = raw
    with pytest.raises(DeviceFault, match="malformed"):
        sk.read()
    assert sk.faults["reading_malformed"] == 1
