"""The skeleton master daemon in process, on a virtual clock with no peer: one joint command per camera frame,
``engaged`` only after the hand-state sequence, the events reported; a tracker that fails stops the commands."""

from __future__ import annotations

import numpy as np

from teleimpedance.hal_sim.skeleton import SimSkeleton
from teleimpedance.runtime.apps.config import parse_rig
from teleimpedance.runtime.apps.daemons.skeleton_master import SkeletonMasterDaemon
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.hal import DeviceUnavailable
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport.session import Transport
from tests.conftest import free_port


class Sent:
    """Wraps the daemon's joint_command outlet: every message it sends, with the loop time."""

    def __init__(self, outlet, clock) -> None:
        self.outlet, self.clock, self.messages = outlet, clock, []

    def send(self, msg) -> None:
        self.messages.append((self.clock(), msg))
        self.outlet.send(msg)

    def __getattr__(self, name):
        return getattr(self.outlet, name)


def _run(seconds: float, fail_at_s: float | None = None):
    rig = parse_rig(
        {"rig": {"name": f"skm{free_port()}"}, "master": {"device": "skeleton", "listen": [], "connect": []}}
    )
    clock = VirtualClock()
    tracker = SimSkeleton(SimSkeleton.Settings(script="teleop", noise_m=0.005, flicker=0.05), clock=clock)
    tracker.configure()
    tracker.activate()
    transport = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    daemon = SkeletonMasterDaemon(rig, tracker, transport, clock=clock.now_ns)
    sent = daemon.cmd_out = Sent(daemon.cmd_out, clock.now_ns)
    sched = Scheduler(1000, clock, name="master")
    daemon.attach(sched)
    if fail_at_s is not None:

        def breaker(now, period_s):
            if now >= fail_at_s * 1e9:

                def gone():
                    raise DeviceUnavailable("skeleton/sim: camera unplugged")

                tracker._read_raw = gone

        sched.add_task(breaker, name="breaker")
    try:
        sched.run(duration_s=seconds)
    finally:
        daemon.shutdown()
        transport.close()
    return daemon, sent.messages


def test_one_command_per_camera_frame_engaged_after_the_on_sequence():
    daemon, messages = _run(4.0)
    seqs = [m.frame_seq for _, m in messages]
    assert seqs == list(range(1, len(seqs) + 1)) and 115 <= len(seqs) <= 121  # 30 frames/s for 4 s, each once
    engaged = np.array([m.engaged for _, m in messages])
    first_on = seqs[int(np.argmax(engaged))] / 30
    assert not engaged[: int(np.argmax(engaged))].any() and engaged[int(np.argmax(engaged)) :].all()
    assert 2.0 < first_on < 2.5  # the script's Lasso → Open → Closed ends at 2.0 s
    for t, m in messages:  # the source stamp is the camera frame's, at or before the send
        assert m.source_ns <= t and m.tracked == 3
    status = daemon.status()
    assert status.switch["on"] == 1 and status.switch["engaged"] and status.mode == "running"
    assert status.tracker["frames"] == len(seqs)


def test_a_failed_tracker_stops_the_commands_and_the_master_reports_error():
    daemon, messages = _run(2.0, fail_at_s=1.0)
    assert messages and max(t for t, _ in messages) < 1.0e9 + 20_000_000  # nothing after the failure's tick
    status = daemon.status()
    assert status.mode == "error" and "unplugged" in status.error
