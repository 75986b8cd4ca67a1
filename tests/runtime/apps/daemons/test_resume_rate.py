"""A resume after a stall moves the hand at a bounded joint speed (issue #11, item 7), on a virtual clock.

Before: in position mode the first command after a stall took the hand towards the new target through the
20 Hz target low-pass only, a 0.63 rad step in one 5 ms state sample. What must hold now: from the tick the
follower becomes active again until the target has caught up, the commanded positions move by at most
``[follower] resume_rate_rad_s`` × the tick (2 rad/s by default); then they follow the master as before. The
loop is the follower's own chain: watchdog → :class:`FollowerSafety` → target port → :class:`HandControl`
(pipeline in position mode) → a memory hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from teleimpedance.hal_sim.memory import MemoryHand
from teleimpedance.runtime.apps.daemons.safety import FollowerSafety
from teleimpedance.runtime.apps.daemons.supervisor import DeviceSupervisor
from teleimpedance.runtime.ports import Mode, Port
from teleimpedance.runtime.transport.watchdog import CommandWatchdog
from teleimpedance.tasks.hand_control import HandControl, HandTarget
from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams

from ....faults.harness import record

MS = 1_000_000
NEAR, FAR = np.full(6, 0.05), np.array([1.4, 1.4, 1.4, 1.4, 1.0, 1.0])


def follower(rate_rad_s: float = 2.0):
    hand = MemoryHand()
    hand.configure()
    hand.activate()
    notes = []
    supervisor = DeviceSupervisor(lambda *a, **k: notes.append(a), clock=lambda: 0)
    wd = CommandWatchdog(20 * MS, resume_commands=3)
    safety = FollowerSafety(wd, supervisor, lambda *a, **k: notes.append(a), safe_on_master_gone=True)
    pipeline = HandPipeline(
        hand.limits.lower, hand.limits.upper, HandPipelineParams(mode="position", resume_rate_rad_s=rate_rad_s)
    )
    target: Port[HandTarget] = Port("target")
    task = HandControl(hand, pipeline, target=target, authority=safety, clock=lambda: 0)
    return hand, wd, safety, target, task


def run(hand, wd, safety, target, task, *, stall_ms=(300, 400), until_ms=1500):
    """Commands every 5 ms (NEAR before the stall, FAR after it); returns per tick (t_ms, mode, positions)."""
    seq, out = 0, []
    for t in range(until_ms):
        now = t * MS
        stalled = stall_ms[0] <= t < stall_ms[1]
        if t % 5 == 0 and not stalled:
            seq += 1
            goal = NEAR if t < stall_ms[0] else FAR
            if wd.offer(40, seq, now, 0):
                target.write(HandTarget(goal, "position"), now)
        safety.update(now)
        task.step(now, 1e-3)
        out.append((t, safety.mode, task.sent.value.positions.copy()))
    return out


def test_after_a_stall_the_hand_moves_to_the_far_target_at_the_resume_rate():
    rate = 2.0
    log = run(*follower(rate))
    resumed = next(t for t, mode, _ in log if t >= 400 and mode == Mode.ACTIVE)
    positions = np.array([p for _, _, p in log])
    steps = np.abs(np.diff(positions[resumed - 1 :], axis=0)).max(axis=1)
    assert steps.max() <= rate * 1e-3 * (1 + 1e-9)
    # every 5 ms state sample moves at most 10 mrad (it was 0.63 rad)
    per_sample = np.abs(positions[resumed + 5 :: 5] - positions[resumed:-5:5]).max()
    assert per_sample <= 5 * rate * 1e-3 * (1 + 1e-9)
    record(
        "resume after a 100 ms stall, position mode, target 1.35 rad away",
        "the hand moves at most resume_rate_rad_s (2 rad/s) per joint",
        f"largest move per 5 ms sample {per_sample * 1e3:.1f} mrad, per 1 ms tick {steps.max() * 1e3:.2f} mrad",
    )
    # it gets there: 1.35 rad at 2 rad/s is under 0.7 s, then the low-pass settles
    assert np.allclose(positions[-1], FAR, atol=1e-3)


def test_before_the_stall_and_after_catching_up_the_target_is_followed_as_before():
    log = run(*follower(2.0))
    first_active = next(t for t, mode, _ in log if mode == Mode.ACTIVE)
    # the first activation is a resume too (from the safe pose the hand held): NEAR is 0.05 rad away
    assert np.allclose(log[first_active + 200][2], NEAR, atol=1e-6)


@pytest.mark.parametrize("rate", [0.5, 10.0])
def test_the_rate_is_the_configured_one(rate):
    log = run(*follower(rate))
    resumed = next(t for t, mode, _ in log if t >= 400 and mode == Mode.ACTIVE)
    positions = np.array([p for _, _, p in log])
    steps = np.abs(np.diff(positions[resumed - 1 : resumed + 200], axis=0)).max(axis=1)
    assert steps.max() <= rate * 1e-3 * (1 + 1e-9) and steps.max() >= 0.5 * rate * 1e-3
