"""Space-vector angles (eqs. 1-4) against the simulated body's ground truth; noise, singular poses, holds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from teleimpedance.hal_sim.skeleton import PUSHED, RAISED, REST, SimSkeleton, body_points
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.hal import JOINT, N_JOINTS, SkeletonFrame, TrackingState
from teleimpedance.tasks.space_vector import SpaceVectorAngles


def _frame(left, right, seq=1, **kw) -> SkeletonFrame:
    return SkeletonFrame(body_points(left, right, **kw), np.full(N_JOINTS, 2, np.int8), (2, 2), 0, seq)


def _random_postures(n: int, seed: int = 0):
    """Random buildable postures away from the singular ones (elbow bent ≥ 0.25 rad, arm off the shoulder line)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        left = np.array(REST) + rng.uniform(-0.35, 0.35, 6) * [1, 1, 2, 1, 1, 1]
        right = np.array(PUSHED) + rng.uniform(-0.35, 0.35, 6) * [1, 1, 2, 1, 1, 1]
        if min(left[3], right[3]) < 0.25:
            continue
        try:
            body_points(left, right)
        except ValueError:
            continue
        out.append((left, right))
    return out


@pytest.mark.parametrize("facing", [0.0, 0.4, -0.7])
def test_noise_free_frames_give_the_ground_truth_within_1e_9_rad(facing):
    sv = SpaceVectorAngles()
    worst = 0.0
    for i, (left, right) in enumerate(_random_postures(300, seed=abs(int(facing * 10)) + 5)):
        posture = sv.compute(_frame(left, right, seq=i, facing_rad=facing, distance_m=1.5 + i % 3))
        worst = max(worst, float(np.abs(posture.angles - np.array([left, right])).max()))
        assert posture.tracked == (True, True)
    assert worst < 1e-9


def test_noise_free_scripted_trials_give_the_ground_truth():
    clock = VirtualClock()
    sk = SimSkeleton(SimSkeleton.Settings(script="teleop", noise_m=0.0, flicker=0.0), clock=clock)
    sk.configure()
    sv = SpaceVectorAngles()
    for k in range(0, int(sk.script.duration * 30), 3):
        left, right, _ = sk.truth(sk.frame_time(k))
        posture = sv.compute(sk.make_frame(k))
        np.testing.assert_allclose(posture.angles, [left, right], atol=1e-9, rtol=0)


def test_5_mm_joint_noise_gives_at_most_3_degrees_rms_on_pitch_and_yaw():
    """Reference C1's figure on the paper's push-down motion (three repeats, 30 Hz, both arms)."""
    rms = {}
    for seed in (0, 1):
        clock = VirtualClock()
        sk = SimSkeleton(SimSkeleton.Settings(script="push-down", noise_m=0.005, flicker=0.0, seed=seed), clock=clock)
        sk.configure()
        sv = SpaceVectorAngles()
        errors = []
        for k in range(int(sk.script.duration * 30)):
            left, right, _ = sk.truth(sk.frame_time(k))
            errors.append(sv.compute(sk.make_frame(k)).angles - np.array([left, right]))
        e = np.degrees(np.array(errors))
        rms[seed] = np.sqrt((e**2).mean(axis=0))  # (2 arms, 6 angles)
    for r in rms.values():
        for name, i in (("shoulder pitch", 0), ("shoulder yaw", 1), ("elbow pitch", 3)):
            assert r[:, i].max() <= 3.0, (name, r[:, i])


def test_a_straight_elbow_holds_the_last_roll():
    sv = SpaceVectorAngles()
    bent = (math.radians(90), math.radians(30), 0.7, 0.6, 1.2, 0.5)
    before = sv.compute(_frame(bent, RAISED)).angles[0].copy()
    assert before[2] == pytest.approx(0.7) and before[4] == pytest.approx(1.2)
    for eps in (0.05, 1e-4, 0.0):  # below straight_rad = 0.15, and exactly straight (LE = 0)
        straight = (math.radians(92), math.radians(25), -1.5, eps, 0.2, 0.5)
        a = sv.compute(_frame(straight, RAISED)).angles[0]
        assert a[2] == before[2] and a[4] == before[4]  # held, bit for bit
        assert a[3] == pytest.approx(eps, abs=1e-9)  # the pitches are still measured
        assert a[0] == pytest.approx(math.radians(92))
    again = sv.compute(_frame((math.radians(90), math.radians(30), -0.9, 0.6, 1.0, 0.5), RAISED)).angles[0]
    assert again[2] == pytest.approx(-0.9) and again[4] == pytest.approx(1.0)


def test_an_arm_with_an_untracked_point_keeps_its_angles_and_the_other_arm_goes_on():
    sv = SpaceVectorAngles()
    first = sv.compute(_frame(RAISED, REST))
    frame = _frame(PUSHED, PUSHED, seq=2)
    frame.tracking[JOINT["WristLeft"]] = TrackingState.NOT_TRACKED
    frame.joints[JOINT["WristLeft"]] = 0.0
    second = sv.compute(frame)
    assert second.tracked == (False, True) and sv.arms[0].held == 1
    np.testing.assert_array_equal(second.angles[0], first.angles[0])
    np.testing.assert_allclose(second.angles[1], PUSHED, atol=1e-9)


def test_the_human_left_arm_drives_the_robot_right_arm_mirror_symmetric_postures_mirror():
    sv = SpaceVectorAngles()
    p = sv.compute(_frame(RAISED, RAISED))
    right, left = p.joints  # ROBOT_ARMS = ("right", "left")
    np.testing.assert_allclose(left, right * [-1, 1, 1, -1, 1, -1], atol=1e-12)
    lateral = sv.compute(_frame((0.3, 0.0, 0.0, 0.5, 1.5, 0.5), REST))  # left upper arm out to the side, down 17°
    assert lateral.joints[0][0] < -1.2  # the robot's right arm swings to its right (−y)
    down = sv.compute(_frame(REST, REST)).joints[0]
    assert abs(down[0]) < 1e-9 and math.radians(60) < down[1] < math.radians(85)  # forward, pitched down


def test_a_task_step_writes_only_new_frames():
    clock = VirtualClock()
    sk = SimSkeleton(SimSkeleton.Settings(script="push-down"), clock=clock)
    sk.configure()
    sv = SpaceVectorAngles(sk)
    for _ in range(10):  # 100 Hz loop, 30 Hz camera
        sv.step(clock.now_ns(), 0.01)
        clock.advance(10_000_000)
    assert sv.posture.count == sv.frame.count == 3  # camera frames at 0, 33 and 67 ms in steps 0..90 ms
    assert sv.posture.value.seq == sv.frame.value.seq == 3
