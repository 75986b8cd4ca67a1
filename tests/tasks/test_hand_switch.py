"""Hand-state switching: debounce, the on and off sequences, the timeout, grippers; scripted streams with flicker."""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.hal_sim.skeleton import SimSkeleton, gripper_use_script
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.hal import N_JOINTS, HandShape, SkeletonFrame
from teleimpedance.runtime.ports import Port
from teleimpedance.tasks.hand_switch import Debounce, HandSwitch

L, O, C, U, N = HandShape.LASSO, HandShape.OPEN, HandShape.CLOSED, HandShape.UNKNOWN, HandShape.NOT_TRACKED  # noqa: E741
FRAME_NS = 33_333_333


def _feed(switch: HandSwitch, left: list, right: list | None = None, start: int = 0) -> list[tuple[int, str]]:
    events = []
    right = right or [O] * len(left)
    for k, (a, b) in enumerate(zip(left, right, strict=True), start=start):
        frame = SkeletonFrame(np.zeros((N_JOINTS, 3)), np.zeros(N_JOINTS, np.int8), (a, b), k * FRAME_NS, k + 1)
        e = switch.update(frame, k)
        if e:
            events.append((k, e))
    return events


def test_debounce_confirms_after_five_frames_and_skips_unknown_and_not_tracked():
    d = Debounce(5)
    got = [d.update(s, k) for k, s in enumerate([O, O, U, O, N, O, O])]
    assert [g.state if g else None for g in got] == [None, None, None, None, None, None, O]
    assert d.update(C, 10) is None  # a flicker to another state confirms nothing
    assert d.update(O, 11) is None and d.confirmed.state == O and d.confirmed.last_ns == 6  # run restarts at 11
    for k in range(12, 16):
        d.update(O, k)
    assert d.confirmed.state == O and d.confirmed.last_ns == 15  # still the same confirmation, extended


def test_on_and_off_sequences_switch_once_each():
    s = HandSwitch(Port("frame"))
    seq = lambda *states: [x for st in states for x in [st] * 10]  # noqa: E731
    events = _feed(s, seq(O, L, O, C, C, L, C, O))
    assert [e for _, e in events] == ["on", "off"]
    assert events[0][0] == 10 * 3 + 4 and events[1][0] == 10 * 7 + 4  # the fifth frame of the last state
    assert s.switches == {"on": 1, "off": 1} and not s.engaged


def test_a_sequence_slower_than_the_timeout_does_not_switch():
    s = HandSwitch(Port("frame"), timeout_s=2.0)
    slow = [L] * 10 + [O] * 55 + [C] * 10  # Closed confirmed 59 frames (1.97 s) after the lasso's end: on
    assert [e for _, e in _feed(s, slow)] == ["on"]
    s = HandSwitch(Port("frame"), timeout_s=2.0)
    slower = [L] * 10 + [O] * 57 + [C] * 10  # 61 frames: 2.03 s
    assert _feed(s, slower) == []


def test_holding_the_lasso_is_not_timed_and_unknown_frames_inside_a_sequence_are_ignored():
    s = HandSwitch(Port("frame"))
    events = _feed(s, [L] * 150 + [U, N] * 5 + [O] * 10 + [U] * 20 + [C] * 6)
    assert [e for _, e in events] == ["on"]


def test_grippers_follow_the_hands_mirrored_only_while_on():
    s = HandSwitch(Port("frame"))
    _feed(s, [C] * 10, [C] * 10)
    assert s.grippers == [0.0, 0.0]  # off: the grippers hold
    _feed(s, [L] * 10 + [O] * 10 + [C] * 10, [O] * 30, start=10)
    assert s.engaged and s.grippers == [1.0, 0.0]  # robot right gripper = human left hand (closed)
    _feed(s, [O] * 10, [C] * 10, start=40)
    assert s.grippers == [0.0, 1.0]
    _feed(s, [L] * 10, [O] * 10, start=50)  # a lasso keeps the gripper where it is
    assert s.grippers == [0.0, 0.0]


@pytest.mark.parametrize("seed", range(6))
def test_scripted_on_off_streams_with_5_percent_flicker_give_exactly_the_scripted_events(seed):
    clock = VirtualClock()
    sk = SimSkeleton(SimSkeleton.Settings(script="on-off", flicker=0.05, noise_m=0.0, seed=seed), clock=clock)
    sk.configure()
    s = HandSwitch(Port("frame"))
    got = []
    for k in range(int((sk.script.duration + 1) * 30)):
        e = s.update(sk.make_frame(k), k)
        if e:
            got.append((k / 30, e))
    expected = sk.script.events
    assert [e for _, e in got] == [e for _, e in expected]
    for (t, _), (t_expected, _) in zip(got, expected, strict=True):
        assert t_expected < t < t_expected + 0.5  # five frames after the last state began, plus flicker delays


def test_ten_minutes_of_gripper_use_without_a_lasso_switch_nothing():
    clock = VirtualClock()
    script = gripper_use_script(600.0, seed=2)
    sk = SimSkeleton(SimSkeleton.Settings(flicker=0.05, noise_m=0.0, seed=7), clock=clock, operator_script=script)
    sk.configure()
    s = HandSwitch(Port("frame"))
    s.engaged = True  # on all along: the grippers must follow, and no off-sequence may be seen
    closed = 0
    for k in range(600 * 30):
        assert s.update(sk.make_frame(k), k) is None
        closed += s.grippers[0] == 1.0
    assert s.switches == {"on": 0, "off": 0}
    assert 0.3 < closed / (600 * 30) < 0.7  # and the robot's right gripper did follow the left hand
