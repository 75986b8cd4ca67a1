"""Teleoperation by posture over the transport: the master (a simulated Kinect operator) as a process, the arm-pair
follower daemon in this process, so the test can log its arms every tick.

The operator's "teleop" script (hal_sim/skeleton.py): rest, the left hand's Lasso → Open → Closed at 1.0-2.5 s
(control on at 2.0 s), two push-downs with the left arm while gripping, Lasso → Closed → Open at 14.5-16.0 s
(off at 15.5 s), rest. 5 mm joint noise and 5 % hand-state flicker, as a Kinect."""

from __future__ import annotations

import textwrap

import numpy as np

from teleimpedance.hal_sim.skeleton import SimSkeleton
from teleimpedance.runtime.apps.config import load_rig
from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.apps.daemons.skeleton_follower import SkeletonFollowerDaemon
from teleimpedance.runtime.clock import RealClock, VirtualClock
from teleimpedance.runtime.hal import create
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.session import Transport
from teleimpedance.tasks.space_vector import SpaceVectorAngles
from tests.conftest import free_port

RATE_HZ = 500
FRAME_HZ = 30.0


def write_rig(tmp_path) -> str:
    fport, mport = free_port(), free_port()
    path = tmp_path / "rig.toml"
    path.write_text(
        textwrap.dedent(f"""
        [rig]
        name = "posture{fport}"
        [scheduler]
        rate_hz = {RATE_HZ}
        status_hz = 5.0
        [transport]
        command_rate_hz = 100.0
        state_rate_hz = 100.0
        [follower]
        device = "skeleton"
        listen = ["tcp/127.0.0.1:{fport}"]
        command_timeout_ms = 250.0
        [master]
        device = "skeleton"
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = ["tcp/127.0.0.1:{fport}"]
        [devices.skeleton]
        kind = "skeleton"
        driver = "sim"
        [devices.skeleton.settings]
        script = "teleop"
        noise_m = 0.005
        flicker = 0.05
        seed = 3
        [devices.right_arm]
        kind = "arm"
        driver = "sim"
        [devices.right_arm.settings]
        table = false
        [devices.left_arm]
        kind = "arm"
        driver = "sim"
        [devices.left_arm.settings]
        table = false
    """)
    )
    return str(path)


def ground_truth(frames: int) -> np.ndarray:
    """Robot joint targets (frames, 2, 6) of the operator's noise-free body, frame by frame (frame k = seq k + 1)."""
    sk = SimSkeleton(SimSkeleton.Settings(script="teleop", noise_m=0.0, flicker=0.0), clock=VirtualClock())
    sk.configure()
    sv = SpaceVectorAngles()
    return np.array([sv.compute(sk.make_frame(k)).joints for k in range(frames)])


class Log:
    name = "log"

    def __init__(self, daemon: SkeletonFollowerDaemon, end_seq: int) -> None:
        self.daemon, self.end_seq = daemon, end_seq
        self.rows: list[tuple[int, int, bool, int, np.ndarray]] = []  # t, frame seq, engaged, mode, joints (2, 6)

    def step(self, now: int, period_s: float) -> None:
        st, cmd = self.daemon.follower.state.value, self.daemon.intake.command
        if st is None or cmd is None:
            return
        joints = np.array([st[0].joints, st[1].joints])
        self.rows.append((now, cmd.frame_seq, bool(cmd.engaged), int(self.daemon.mode), joints))

    def done(self) -> bool:
        return bool(self.rows) and self.rows[-1][1] >= self.end_seq


def test_the_arm_pair_tracks_the_operator_and_switches_only_on_the_hand_sequences(tmp_path):
    rig_path = write_rig(tmp_path)
    rig = load_rig(rig_path)
    clock = RealClock()
    arms = [create("arm", "sim", {"table": False}, clock=clock) for _ in range(2)]
    for arm in arms:
        arm.configure()
        arm.activate()
    transport = Transport(rig.transport, rig.rig.name, "follower", rig.follower).open()
    daemon = SkeletonFollowerDaemon(rig, arms[0], arms[1], transport)
    sched = Scheduler(RATE_HZ, clock, gc_policy="normal", name="follower")
    daemon.attach(sched)
    end_seq = int(17.5 * FRAME_HZ)
    log = Log(daemon, end_seq)
    sched.add_task(log)
    sched.add_hook(lambda now: log.done() and sched.request_stop())
    master = DaemonProcess("master", rig_path).start()
    try:
        master.wait_for(lambda e: e.get("event") == "started", timeout=30)
        sched.run(duration_s=60.0)
        m_status = master.latest_status()
        daemon.shutdown()
        transport.close()
    finally:
        master.kill()
        for arm in arms:
            arm.finalize()
    assert log.done(), f"the run ended at frame {log.rows[-1][1] if log.rows else None} of {end_seq}"
    t = np.array([r[0] for r in log.rows]) / 1e9
    seq = np.array([r[1] for r in log.rows])
    engaged = np.array([r[2] for r in log.rows])
    modes = np.array([r[3] for r in log.rows])
    joints = np.array([r[4] for r in log.rows])
    # control switched on once and off once, at the frames where the script's sequences end
    changes = np.flatnonzero(np.diff(engaged.astype(int)))
    assert len(changes) == 2, [(seq[i + 1] / FRAME_HZ, engaged[i + 1]) for i in changes]
    on_s, off_s = seq[changes[0] + 1] / FRAME_HZ, seq[changes[1] + 1] / FRAME_HZ
    assert engaged[changes[0] + 1] and not engaged[changes[1] + 1]
    assert 2.0 < on_s < 2.6 and 15.5 < off_s < 16.1, (on_s, off_s)
    # tracking while on (from 1 s after the switch): the arms follow the operator's noise-free posture
    truth = ground_truth(end_seq + 2)
    active = modes == wire.FollowerMode.ACTIVE
    assert active[engaged].mean() > 0.95  # a loaded machine may delay a command past the watchdog, rarely
    window = engaged & active & (seq / FRAME_HZ > on_s + 1.0)
    error = joints[window] - truth[seq[window] - 1]
    rms = np.degrees(np.sqrt((error**2).mean(axis=0)))  # (2 arms, 6 joints)
    print("tracking RMS, deg (robot right arm; left arm):", rms.round(2).tolist())
    # stated error (docs/skeleton.md): every joint within 10° RMS of the operator's posture, the time the arms
    # lag the camera (~80 ms: frame, transport, joint impedance) included; most within 4°
    assert rms.max() < 10.0 and np.median(rms) < 4.0, rms.round(2)
    moving = np.ptp(truth[int(on_s * FRAME_HZ) : int(off_s * FRAME_HZ), 0, 1])
    assert np.degrees(moving) > 15  # ... and the posture did move (the push-downs)
    # after the switch off the arms hold where they were, whatever the operator does
    off = (seq / FRAME_HZ > off_s + 0.5) & active
    assert np.degrees(np.abs(joints[off] - joints[off][0]).max()) < 2.0
    assert t[-1] - t[0] > 10
    lat = m_status["latency"]
    assert lat["camera_to_arm_p50_ms"] is not None and 0 < lat["camera_to_arm_p50_ms"] < 100, lat
    assert m_status["switch"]["on"] == 1 and m_status["switch"]["off"] == 1
