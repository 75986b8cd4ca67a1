"""The simulated operator and tracker: the kinematic body, frames in lockstep, noise, dropouts, flicker, scripts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleimpedance.hal_sim.skeleton import (
    PUSHED,
    RAISED,
    REST,
    SimSkeleton,
    arm_points,
    body_points,
    on_off_script,
    push_down_script,
)
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.hal import JOINT, HandShape, TrackingState


def _sim(**settings) -> tuple[SimSkeleton, VirtualClock]:
    clock = VirtualClock()
    sk = SimSkeleton(SimSkeleton.Settings(**settings), clock=clock)
    sk.configure()
    return sk, clock


def test_segment_lengths_are_the_reference_bodys():
    p = body_points(RAISED, PUSHED)

    def seg(a: str, b: str) -> float:
        return float(np.linalg.norm(p[JOINT[a]] - p[JOINT[b]]))

    for side in ("Left", "Right"):
        assert seg("Shoulder" + side, "Elbow" + side) == pytest.approx(0.30)
        assert seg("Elbow" + side, "Wrist" + side) == pytest.approx(0.27)
        assert seg("Wrist" + side, "Hand" + side) == pytest.approx(0.09)
        assert np.linalg.norm(p[JOINT["Shoulder" + side]] - p[JOINT["SpineShoulder"]]) == pytest.approx(0.18)


def test_the_camera_frame_axes_left_is_minus_x_up_is_y_forward_is_minus_z():
    p = body_points(REST, REST, distance_m=2.0)
    assert p[JOINT["ShoulderLeft"], 0] < 0 < p[JOINT["ShoulderRight"], 0]  # the operator's left: the sensor's right
    assert p[JOINT["Head"], 1] > p[JOINT["SpineShoulder"], 1] > p[JOINT["SpineBase"], 1]
    assert p[JOINT["SpineBase"], 2] == pytest.approx(2.0)
    raised = body_points(RAISED, REST)
    assert raised[JOINT["ElbowLeft"], 2] < 2.0 - 0.2  # an arm raised forward reaches towards the camera


def test_the_right_arm_is_the_mirror_image_of_the_left():
    p = body_points(RAISED, RAISED)
    for a, b in (("ElbowLeft", "ElbowRight"), ("WristLeft", "WristRight"), ("ThumbLeft", "ThumbRight")):
        np.testing.assert_allclose(p[JOINT[a]] * [-1, 1, 1], p[JOINT[b]], atol=1e-12)


def test_an_unreachable_yaw_is_refused():
    with pytest.raises(ValueError, match="out of reach"):
        arm_points((math.radians(90), math.radians(70), 0, 0.5, 1.5, 0.5))


def test_frames_follow_the_clock_in_lockstep():
    sk, clock = _sim(noise_m=0.0, flicker=0.0, script="push-down")
    f0 = sk.read()
    assert f0.seq == 1
    clock.advance(int(0.5e9))
    f = sk.read()
    assert f.seq == 16 and f.stamp_ns == sk.t0_ns + round(15 * 1e9 / 30)
    left, right, _ = sk.truth(15 / 30)
    np.testing.assert_array_equal(f.joints, body_points(left, right))


def test_noise_dropouts_and_flicker_depend_only_on_the_seed_and_the_frame():
    a, _ = _sim(noise_m=0.005, dropout=0.05, flicker=0.2, seed=3)
    b, _ = _sim(noise_m=0.005, dropout=0.05, flicker=0.2, seed=3)
    for k in (0, 7, 300):
        fa, fb = a.make_frame(k), b.make_frame(k)
        np.testing.assert_array_equal(fa.joints, fb.joints)
        assert fa.hand_states == fb.hand_states and (fa.tracking == fb.tracking).all()
    c, _ = _sim(noise_m=0.005, seed=4)
    assert not np.array_equal(a.make_frame(7).joints, c.make_frame(7).joints)


def test_noise_level_dropout_rate_and_flicker_rate():
    sk, _ = _sim(noise_m=0.005, dropout=0.02, flicker=0.05, seed=1, script="push-down")
    clean, _ = _sim(noise_m=0.0, flicker=0.0, script="push-down")
    errors, dropped, flickered, n = [], 0, 0, 3000
    for k in range(n):
        f, g = sk.make_frame(k), clean.make_frame(k)
        tracked = f.tracking == TrackingState.TRACKED
        errors.append((f.joints - g.joints)[tracked])
        dropped += int((~tracked).sum())
        assert (f.joints[~tracked] == 0).all()
        flickered += sum(h != t for h, t in zip(f.hand_states, g.hand_states, strict=True))
    assert np.std(np.concatenate(errors)) == pytest.approx(0.005, rel=0.03)
    assert dropped / (n * 12) == pytest.approx(0.02, rel=0.15)  # 12 arm joints can drop
    assert flickered / (2 * n) == pytest.approx(0.05, rel=0.15)


def test_time_scale_stretches_the_trial():
    slow, _ = _sim(time_scale=1.5, script="push-down", noise_m=0.0)
    base = push_down_script()
    assert slow.script.duration == pytest.approx(1.5 * base.duration)
    for t in (0.3, 2.0, 4.1):
        np.testing.assert_allclose(slow.truth(1.5 * t)[0], base.sample(t)[0], atol=1e-12)


def test_the_on_off_script_lists_its_events_and_ends_holding():
    script = on_off_script()
    assert [e for _, e in script.events] == ["on", "off", "on", "off", "on"]
    assert script.sample(script.duration + 10)[2] == script.phases[-1].hands
    t_on = script.events[0][0]
    assert script.sample(t_on + 0.01)[2][0] == HandShape.CLOSED
    assert script.sample(t_on - 0.01)[2][0] == HandShape.OPEN
