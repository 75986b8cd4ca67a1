"""One device failure is counted once (issue #11, item 7), on a virtual clock.

Before: an Inspire hand whose link failed put itself in error (``fail()``, one ``device_error``) and raised; the
hand task reported it to the follower's authority, whose supervisor ran the device's safe action through
``fail()`` again: ``faults.device_error`` read 2 for one failure. What must hold: ``fail()`` on a device already in
error changes nothing (its safe action ran; the first reason is kept), so the count is 1, while the follower
goes to mode ``error`` in that tick.
"""

from __future__ import annotations

import numpy as np

from teleimpedance.drivers.inspire import InspireSerialHand
from teleimpedance.hal_sim.inspire_emulator import Faults, InspireFirmware, SerialEndpoint, VirtualSerialLine
from teleimpedance.runtime.apps.daemons.safety import FollowerSafety
from teleimpedance.runtime.apps.daemons.supervisor import DeviceSupervisor
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.ports import Mode, Port
from teleimpedance.runtime.transport.watchdog import CommandWatchdog
from teleimpedance.tasks.hand_control import HandControl, HandTarget
from teleimpedance.tasks.hand_pipeline import HandPipeline, HandPipelineParams

from ....faults.harness import record

MS = 1_000_000


def test_a_hand_that_fails_itself_and_is_failed_by_the_supervisor_counts_one_device_error():
    clock = VirtualClock()
    faults = Faults(seed=1)
    line = VirtualSerialLine(SerialEndpoint(InspireFirmware(None, hand_id=1), faults=faults), clock)
    hand = InspireSerialHand(InspireSerialHand.Settings(port="virtual"), clock=clock, transport=line)
    hand.configure()
    hand.activate()
    notes = []
    supervisor = DeviceSupervisor(lambda *a, **k: notes.append((a, k)), clock=clock.now_ns)
    supervisor.adopt(hand)
    wd = CommandWatchdog(20 * MS)
    safety = FollowerSafety(wd, supervisor, lambda *a, **k: notes.append((a, k)), safe_on_master_gone=True)
    pipeline = HandPipeline(hand.limits.lower, hand.limits.upper, HandPipelineParams(mode="position"))
    target = Port("target", HandTarget(np.full(6, 0.3), "position"))
    task = HandControl(hand, pipeline, target=target, authority=safety, clock=clock.now_ns)
    seq = 0
    for t in range(3000):
        clock.advance(MS)
        now = clock.now_ns()
        if t % 5 == 0:
            seq += 1
            wd.offer(40, seq, now, 0)
        if t == 500:
            faults.drop = 100_000  # the hand's replies are lost from here: the driver gives up and fails itself
        safety.update(now)
        task.step(now, 1e-3)
        if safety.mode == Mode.ERROR:
            break
    assert safety.mode == Mode.ERROR and task.errors == 1 and hand.state == "error"
    assert hand.faults["device_error"] == 1, dict(hand.faults)
    assert "consecutive failed attempts" in hand.error_reason and supervisor.error == hand.error_reason
    assert supervisor.problems == 0
    record(
        "one Inspire link failure (emulated hand, replies lost), through HandControl and FollowerSafety",
        "one failure counts one device_error",
        f"device_error {hand.faults['device_error']}, mode error in the tick it failed",
    )
