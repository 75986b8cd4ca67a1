"""The daemons in-process against a hand-made peer on loopback: contact onset → vibration event with its onset
time, force feedback levels, a hand that fails, and the master turning feedback into glove commands."""

from __future__ import annotations

import time

import numpy as np
import pytest

from teleimpedance.hal_sim.memory import MemoryGlove, MemoryHand
from teleimpedance.runtime.apps.daemons.follower import FollowerDaemon
from teleimpedance.runtime.apps.daemons.master import MasterDaemon
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import EndpointConfig
from teleimpedance.runtime.transport.session import Transport
from tests.conftest import free_port
from tests.runtime.apps.daemons.conftest import Periodic, rig_for, wait_linked

MS = 1_000_000


class FakeMaster:
    """Commands at 200 Hz from t0; at ``touch_at`` s the index fingertip (DOF 3) gets 1 N."""

    name = "fake_master"

    def __init__(self, rig, port, hand, touch_at=0.3, fail_at=None, stop_at=None) -> None:
        self.t = Transport(
            rig.transport, rig.rig.name, "master", EndpointConfig(connect=[f"tcp/127.0.0.1:{port}"])
        ).open()
        self.cmd = self.t.outlet("command")
        self.states = self.t.inlet("state", "follower", capacity=512)
        self.feedback = self.t.inlet("feedback", "follower", capacity=512)
        self.hand = hand
        self.touch_at, self.fail_at, self.stop_at = touch_at, fail_at, stop_at
        self.last_cmd_ns = None
        self.t0 = None
        self.sends = Periodic(5 * MS)
        self.touched_ns = None
        self.got_states, self.got_feedback = [], []

    def step(self, now, period_s):
        if self.t0 is None:
            self.t0 = now
        t = (now - self.t0) / 1e9
        if self.sends.due(now) and (self.stop_at is None or t < self.stop_at):
            self.cmd.send(wire.HandCommandMsg(np.full(6, 0.3), source_ns=now))
            self.last_cmd_ns = now
        if self.touched_ns is None and t >= self.touch_at:
            self.hand.inject(forces=[0, 0, 0, 1.0, 0, 0])
            self.touched_ns = now
        if self.fail_at is not None and t >= self.fail_at:
            self.hand.fail_reads = True
        self.got_states += [r.msg for r in self.states.poll(limit=512)]
        self.got_feedback += [r.msg for r in self.feedback.poll(limit=512)]


def run_follower(duration_s, safe_mode="hold", **fake_kw):
    port = free_port()
    rig = rig_for(port)
    rig.follower.safe_mode = safe_mode
    hand = MemoryHand()
    hand.configure()
    hand.activate()
    ft = Transport(rig.transport, rig.rig.name, "follower", rig.follower).open()
    daemon = FollowerDaemon(rig, hand, ft)
    sched = Scheduler(1000, RealClock(), gc_policy="normal", name="follower")
    daemon.attach(sched)
    fake = FakeMaster(rig, port, hand, **fake_kw)
    wait_linked(ft, fake.t)
    sched.add_task(fake)
    sent_log = []  # per tick that ran: (time, mode, the command written, hand writes so far)
    stamps = []  # per tick that ran: (time, stamp of the hand reading it took)
    sched.add_hook(lambda now: sent_log.append((now, daemon.mode, daemon.hand_task.sent.value, len(hand.sent))))
    sched.add_hook(
        lambda now: stamps.append(
            (now, daemon.hand_task.state.value.stamp_ns if daemon.hand_task.state.value is not None else None)
        )
    )
    try:
        sched.run(duration_s=duration_s)
    finally:
        daemon.shutdown()
        fake.t.close()
        ft.close()
    daemon.sent_log, daemon.stamps = sent_log, stamps
    return daemon, fake, hand


@pytest.mark.parametrize("safe_mode", ["hold", "open", "zero_torque"])
def test_stale_commands_latch_the_configured_safe_command_every_tick(safe_mode):
    daemon, fake, hand = run_follower(1.0, safe_mode=safe_mode, touch_at=10.0, stop_at=0.4)
    log = daemon.sent_log
    trip = next(
        i
        for i, (_, m, _, _) in enumerate(log)
        if i > 0 and m == wire.FollowerMode.SAFE and log[i - 1][1] == wire.FollowerMode.ACTIVE
    )
    # command_timeout_ms = 200: the trip is on the first tick after the newest command is 200 ms old, counted
    # from its send time on our clock (the tick before it was not yet; how late the ticks woke up does not matter)
    last = daemon.wd.last_command_ns
    assert last <= daemon.wd.last_recv_ns
    assert log[trip - 1][0] - last <= 200 * MS < log[trip][0] - last
    # the last command was taken promptly (a generous bound: zenoh's own thread can be held on a loaded machine)
    assert daemon.wd.last_recv_ns - fake.last_cmd_ns <= 150 * MS
    # every tick that ran after the trip wrote the latched safe command, one hand write per tick (the periods a
    # stalled machine skipped are not ticks); the latch held for the rest of the run, ≥ 0.2 s of it
    after = [c for _, _, c, _ in log[trip + 1 :]]
    writes = [n for *_, n in log[trip:]]
    assert np.diff(writes).tolist() == [1] * len(after)
    assert log[-1][0] - log[trip][0] >= 200 * MS and len(after) >= 20
    expected = {"hold": np.full(6, 0.3), "open": hand.limits.lower, "zero_torque": np.full(6, 0.3)}[safe_mode]
    for c in after:
        assert np.allclose(c.positions, expected, atol=1e-6)
        assert (c.torques is not None and not c.torques.any()) if safe_mode == "zero_torque" else c.torques is None
    assert all(c is not None for _, _, c, _ in log[trip:]) and daemon.wd.reason == wire.SafeReason.STOPPING


def test_contact_onset_becomes_one_vibration_event_with_its_onset_time():
    daemon, fake, _hand = run_follower(1.0)
    assert daemon.wd.counters.resumes == 1 and daemon.mode == wire.FollowerMode.SAFE  # safe after shutdown
    assert fake.got_feedback, "no feedback received"
    last = fake.got_feedback[-1]
    index_tip = 1  # VIBRATION_LOCATIONS[1]
    assert last.vib_count[index_tip] == 1 and sum(last.vib_count) == 1
    assert last.vib_amplitude[index_tip] == pytest.approx(1.0) and last.vib_duration[index_tip] == pytest.approx(0.1)
    onset = last.vib_onset_ns[index_tip]
    # F_n is a 3-sample mean: 1 N crosses 0.15 N on the first sample after the touch, the hand reading of the
    # next tick that ran (the touch comes after the hand task in its own tick), however late that tick was
    first_after = next(stamp for now, stamp in daemon.stamps if now > fake.touched_ns)
    assert onset == first_after > fake.touched_ns
    # force feedback for the index: (1 − 0.15) / (4 − 0.15); glove order thumb, index, ...
    assert last.force_feedback[1] == pytest.approx((1.0 - 0.15) / 3.85, abs=1e-6)
    assert [last.force_feedback[i] for i in (0, 2, 3, 4)] == [0.0, 0.0, 0.0, 0.0]
    assert last.contact == 0b00010
    assert daemon.status().as_dict()["hand"]["contact_onsets"] == 1  # the index's one onset
    st = [s for s in fake.got_states if s.mode == wire.FollowerMode.ACTIVE][-1]
    assert st.contact == 1 << 3 and st.forces[3] == pytest.approx(1.0)
    assert np.allclose(st.positions, 0.3, atol=1e-6)  # position mode: the memory hand went there
    before = [f for f in fake.got_feedback if f.vib_count[index_tip] == 0]
    assert before and all(f.force_feedback[1] == 0.0 for f in before)


def test_a_failing_hand_puts_the_follower_in_error_and_it_keeps_publishing():
    daemon, fake, hand = run_follower(1.0, touch_at=10.0, fail_at=0.4)
    assert daemon.mode == wire.FollowerMode.ERROR and daemon.hand_task.errors == 1
    assert hand.faults["device_error"] == 1 and hand.error_reason == daemon.error and "fail_reads" in daemon.error
    modes = [s.mode for s in fake.got_states]
    assert wire.FollowerMode.ACTIVE in modes
    first_error = modes.index(wire.FollowerMode.ERROR)
    assert all(m == wire.FollowerMode.ERROR for m in modes[first_error:])
    assert len(modes) - first_error >= 50  # ~0.6 s at 200 Hz: the loop went on publishing
    assert fake.got_states[-1].safe_reason == wire.SafeReason.DEVICE_ERROR
    # the hand's safe action ([follower] safe_mode = "hold") ran when it failed: hold the pose at the force floor
    assert np.allclose(hand.sent[-1].positions, 0.3, atol=1e-6)
    assert hand.sent[-1].max_forces.tolist() == [1.0] * 6 and hand.sent[-1].torques is None


class FakeFollower:
    """Publishes feedback: force levels and, from ``pulse_at`` s, one new thumb-tip vibration event."""

    name = "fake_follower"

    def __init__(self, rig, port) -> None:
        self.t = Transport(
            rig.transport, rig.rig.name, "follower", EndpointConfig(listen=[f"tcp/127.0.0.1:{port}"])
        ).open()
        self.t.announce()
        self.fb = self.t.outlet("feedback")
        self.cmds = self.t.inlet("command", "master", capacity=512)
        self.status_in = self.t.inlet("status", "master", capacity=64)
        self.t0 = None
        self.sends = Periodic(10 * MS)
        self.onset_ns = None
        self.got = []
        self.statuses = []  # (send_ns, StatusMsg): send stamps, on this process's clock

    def step(self, now, period_s):
        if self.t0 is None:
            self.t0 = now
        t = (now - self.t0) / 1e9
        count = [5, 0, 0, 0, 0, 0, 0, 0]  # events that happened before the master listened
        onset = [1, 0, 0, 0, 0, 0, 0, 0]
        if t >= 0.5:
            if self.onset_ns is None:
                self.onset_ns = now
            count[0], onset[0] = 6, self.onset_ns
        if self.sends.due(now):
            self.fb.send(
                wire.FeedbackMsg(
                    np.array([0.7, 0.1, 0.0, 0.0, 0.2]),
                    vib_count=tuple(count),
                    vib_amplitude=np.full(8, 0.6),
                    vib_duration=np.full(8, 0.05),
                    vib_onset_ns=tuple(onset),
                )
            )
        self.got += [r for r in self.cmds.poll(limit=512)]
        self.statuses += [(r.header.send_ns, r.msg) for r in self.status_in.poll()]


def test_master_turns_feedback_into_glove_commands_and_glove_into_hand_commands():
    port = free_port()
    rig = rig_for(port)
    fake = FakeFollower(rig, port)
    glove = MemoryGlove()
    glove.flexion = np.full((5, 2), 0.7)  # each finger's joints sum to 1.4 rad: half of the 2.8 rad range
    glove.configure()
    glove.activate()
    mt = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    daemon = MasterDaemon(rig, glove, (rig.master.hand_lower_rad, rig.master.hand_upper_rad), mt)
    wait_linked(mt, fake.t)
    sched = Scheduler(1000, RealClock(), gc_policy="normal", name="master")
    sched.add_task(fake)
    daemon.attach(sched)
    try:
        sched.run(duration_s=1.0)
        end_ns = time.monotonic_ns()
        # the commands still in flight when the loop stopped (a stall can hold them in zenoh's threads)
        give_up = time.monotonic() + 1.0
        while (not fake.got or fake.got[-1].header.seq < daemon.cmd_out.sent) and time.monotonic() < give_up:
            fake.got += fake.cmds.poll(limit=512)
            time.sleep(0.001)
    finally:
        daemon.shutdown()
        mt.close()
        fake.t.close()
    pulses = [c for c in glove.sent if c.vibration]
    assert len(pulses) == 1 and daemon.haptics.pulses == 1  # the baseline count 5 gave none, 5 → 6 gave one
    assert set(pulses[0].vibration) == {"thumb_tip"}
    assert pulses[0].vibration["thumb_tip"].amplitude == pytest.approx(0.6)
    assert pulses[0].force_feedback.tolist() == pytest.approx([0.7, 0.1, 0.0, 0.0, 0.2])
    assert daemon.e2e.contact_to_vibration.count == 1
    # on one host the offset is 0: the figure is master time from the fake's onset to the glove write, which
    # lies inside the run (no tighter bound: a loaded machine may hold zenoh's threads for a long time)
    assert 0 < daemon.e2e.contact_to_vibration.max <= end_ns - fake.onset_ns
    assert glove.sent[-1].force_feedback.tolist() == [0.0] * 5  # safe command at shutdown
    # commands: one per run of the 200 Hz glove task, whose runs and skipped periods (a stalled machine) cover
    # its grid over the 1 s run; adaptive mode, positions from the glove mapping, stamped with the glove reading
    glove_task = next(t for t in sched.task_timings if t.name == "glove")
    assert daemon.cmd_out.sent == glove_task.runs and 199 <= glove_task.runs + glove_task.skipped <= 201
    assert glove_task.runs >= 100  # most of the grid ran (a stall skips a few periods, not half of them)
    cmd = fake.got[-1].msg
    assert cmd.mode == wire.ControlMode.ADAPTIVE_IMPEDANCE and cmd.source_ns > 0
    upper = np.array(rig.master.hand_upper_rad)
    assert np.allclose(cmd.positions[:4], 0.5 * upper[:4], atol=1e-5)  # 1.4 of 2.8 rad → half way
    seqs = [r.header.seq for r in fake.got]
    assert seqs == sorted(set(seqs))  # in order, no duplicates
    # DROP congestion control may lose a sample when the machine stalls the sender's zenoh thread; on loopback
    # that is rare: at least 95 % of what the master sent arrives
    assert len(seqs) >= 0.95 * daemon.cmd_out.sent


def test_a_failing_glove_stops_the_commands():
    from teleimpedance.runtime.hal.errors import DeviceUnavailable

    port = free_port()
    rig = rig_for(port)
    rig.scheduler.status_hz = 50.0  # status messages every 20 ms: some before the failure, some after
    fake = FakeFollower(rig, port)
    glove = MemoryGlove()
    glove.configure()
    glove.activate()
    real_read = glove._read_raw
    t_fail = {"at": None}

    def read():
        if t_fail["at"] is not None:
            raise DeviceUnavailable("memory glove: unplugged")
        return real_read()

    glove._read_raw = read
    mt = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    daemon = MasterDaemon(rig, glove, (rig.master.hand_lower_rad, rig.master.hand_upper_rad), mt)
    wait_linked(mt, fake.t)
    sched = Scheduler(1000, RealClock(), gc_policy="normal", name="master")
    sched.add_task(fake)
    daemon.attach(sched)

    class Unplug:
        name = "unplug"

        def step(self, now, period_s):
            if t_fail["at"] is None and len(fake.got) >= 40:
                # the clock now, not the tick's start: the glove task may have sent a command earlier in this
                # same tick, stamped after the tick began (a loaded machine lines the two up)
                t_fail["at"], t_fail["sent"] = time.monotonic_ns(), daemon.cmd_out.sent

    sched.add_task(Unplug())
    try:
        sched.run(duration_s=0.8)
    finally:
        daemon.shutdown()
        mt.close()
        fake.t.close()
    assert daemon.mode == "error" and "unplugged" in daemon.error and daemon.authority.errors(daemon.glove) == 1
    assert glove.faults["device_error"] == 1
    # no command left after the failure (the follower's watchdog takes over); judged on the send stamps and the
    # outlet's count, not on arrival times, which a loaded machine stretches
    assert daemon.cmd_out.sent == t_fail["sent"]
    assert [r for r in fake.got if r.header.send_ns > t_fail["at"]] == []
    assert 40 <= len(fake.got) <= t_fail["sent"]
    # the status message's mode (protocol.md, status): 0 running before the failure, 1 error after it
    before = [m.mode for t, m in fake.statuses if t < t_fail["at"]]
    after = [m.mode for t, m in fake.statuses if t > t_fail["at"] + 30 * MS]
    assert before and set(before) == {wire.MasterMode.RUNNING} == {0}
    assert after and set(after) == {wire.MasterMode.ERROR} == {1}
    assert all(m.role == wire.Role.MASTER for _, m in fake.statuses)


class SlowGlove(MemoryGlove):
    """A 62.5 Hz glove read by the 200 Hz glove task: each sample (a new stamp) is read about 3 times."""

    def __init__(self) -> None:
        super().__init__()
        self.now = 0

    def _read_raw(self):
        from teleimpedance.runtime.hal.glove import GloveState

        k = self.now // 16_000_000  # sample k arrives at 16k ms, flexion 0.1·k rad per joint
        return GloveState(np.full((5, 2), 0.1 * k), np.zeros(5), 1 + k * 16_000_000)


class Sent:
    def __init__(self) -> None:
        self.msgs = []

    def send(self, msg) -> int:
        self.msgs.append(msg)
        return len(self.msgs)


def test_the_glove_window_averages_distinct_samples_not_repeated_reads():
    rig = rig_for(free_port())
    glove = SlowGlove()
    glove.configure()
    glove.activate()
    mt = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    try:
        daemon = MasterDaemon(rig, glove, (rig.master.hand_lower_rad, rig.master.hand_upper_rad), mt)
        daemon.cmd_out = sent = Sent()
        for tick in range(40):  # 200 Hz for 200 ms: samples 0..12
            glove.now = tick * 5_000_000
            daemon.glove_step(glove.now, 0.005)
    finally:
        mt.close()
    assert len(sent.msgs) == 40  # a command every period, repeated samples included
    last = sent.msgs[-1]
    assert last.source_ns == 1 + 12 * 16_000_000
    # the window (5) holds samples 8..12 (flexion 0.8..1.2 rad per joint, 1.6..2.4 per finger): mean 2.0 of the
    # 2.8 rad range; counting every read would have averaged the reads of samples 10, 11, 11, 11, 12 (2.2 rad)
    upper = np.array(rig.master.hand_upper_rad)
    assert np.allclose(last.positions[:4], 2.0 / 2.8 * upper[:4], atol=1e-6)
