"""The arm master daemon in process. On a virtual clock with no peer: the ``[master] emg_*`` keys drive the
lost-armband fallback all the way to the published arm command. On the real clock against a hand-made follower
peer on loopback: the follower's ``arm_state`` wrench becomes a stylus force (proportional, clipped), and a
follower that is not active or whose state is stale gives none."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
import pytest

from teleimpedance.hal_sim.memory import MemoryEmg, MemoryStylus
from teleimpedance.runtime.apps.config import ConfigError, parse_rig
from teleimpedance.runtime.apps.daemons.arm_master import FEEDBACK_MAX_AGE_NS, ArmMasterDaemon
from teleimpedance.runtime.clock import RealClock, VirtualClock
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import EndpointConfig
from teleimpedance.runtime.transport.session import Transport
from tests.conftest import free_port
from tests.runtime.apps.daemons.conftest import Periodic, wait_linked

MS = 1_000_000
K_LOW, K_HIGH = 150.0, 1500.0  # [master] arm_stiffness_n_per_m defaults
LEVEL = 60.0  # every channel ±60 counts: u = 480, ū = 480 / 1024 (uncalibrated), β = -1
A_TRACK = math.expm1(-480 / 1024) / math.expm1(-1.0)  # eq. 4 (ā = ρ with ρ_min 0, ρ_max 1): 0.5922
K_TRACK = K_LOW + (K_HIGH - K_LOW) * A_TRACK  # 949.5 N/m


def arm_rig(name: str, connect: list[str], **master):
    return parse_rig({"rig": {"name": name}, "master": {"device": "arm", "listen": [], "connect": connect, **master}})


def master_daemon(rig, clock=None):
    emg, stylus = MemoryEmg(), MemoryStylus(clock=clock or time.monotonic_ns)
    for dev in (emg, stylus):
        dev.configure()
        dev.activate()
    transport = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    kw = {} if clock is None else {"clock": clock}
    return ArmMasterDaemon(rig, emg, stylus, transport, **kw), emg, stylus, transport


# ------------------------------------------------------------------------------ lost armband, rig-file keys
def run_lost_armband(**keys):
    rig = arm_rig(f"lost{free_port()}", [], **keys)
    clock = VirtualClock()
    daemon, emg, _, transport = master_daemon(rig, clock.now_ns)
    sched = Scheduler(1000, clock, name="master")

    def operator(now, period_s):  # the armband delivers one sample per 5 ms except in [1.0, 1.8) s
        if now % (5 * MS) == 0 and not 1000 * MS <= now < 1800 * MS:
            emg.push([now], [[LEVEL, -LEVEL] * 4])

    sched.add_task(operator, name="operator")
    daemon.attach(sched)
    trace = []
    sched.add_hook(lambda now: trace.append((now, daemon.master.command.value.stiffness[0], daemon.luo.state)))
    try:
        sched.run(duration_s=2.5)
    finally:
        daemon.shutdown()
        transport.close()
    return trace, daemon


def test_rig_file_sets_hold_ramp_and_safe_stiffness_of_the_commanded_arm_stiffness():
    trace, daemon = run_lost_armband(emg_hold_s=0.2, emg_ramp_s=0.4, emg_safe_stiffness=0.1, emg_recover_s=0.5)
    safe_k = K_LOW + (K_HIGH - K_LOW) * 0.1  # 285 N/m
    k = {now: kc for now, kc, _ in trace if now % (5 * MS) == 0}  # the 200 Hz command ticks
    state = {now: st for now, _, st in trace}
    last = 995 * MS  # the last sample before the silence
    assert all(k[t] == pytest.approx(K_TRACK, abs=1e-6) for t in k if 500 * MS <= t <= last)
    assert all(state[t] == "tracking" for t in state if 500 * MS <= t <= last)
    hold = [t for t in k if last < t <= last + 200 * MS]
    assert len(hold) == 40 and all(k[t] == pytest.approx(K_TRACK, abs=1e-6) for t in hold)
    ramp = [t for t in k if last + 200 * MS < t < last + 600 * MS]
    for t in ramp:  # linear from the held value to the configured safe value over emg_ramp_s
        fraction = (t - last - 200 * MS) / (400 * MS)
        assert k[t] == pytest.approx(K_TRACK + (safe_k - K_TRACK) * fraction, abs=1e-6)
        assert state[t] == "ramping"
    safe = [t for t in k if last + 600 * MS <= t < 1800 * MS]
    assert safe and all(k[t] == pytest.approx(safe_k, abs=1e-9) for t in safe)
    assert daemon.luo.stats.losses == 1
    # the armband is back at 1.8 s: ā rises at most the full range per emg_recover_s (13.5 N/m per 5 ms)
    back = [k[t] for t in sorted(k) if t >= 1800 * MS - 5 * MS]
    assert max(np.diff(back)) <= (K_HIGH - K_LOW) / 0.5 * 0.005 + 1e-6
    assert back[-1] == pytest.approx(K_TRACK, abs=1e-6)


def test_emg_fallback_keys_are_validated():
    with pytest.raises(ConfigError, match="emg_safe_stiffness"):
        arm_rig("x", [], emg_safe_stiffness=1.5)
    with pytest.raises(ConfigError, match="emg_quiet_s"):  # refused by the rig file (issue #11), not at start
        arm_rig(f"q{free_port()}", [], emg_hold_s=0.1, emg_quiet_s=0.2)


# ------------------------------------------------------------------------------ force feedback
def test_status_says_since_when_the_stylus_force_came_from_a_fresh_active_follower_state():
    rig = arm_rig(f"since{free_port()}", [])
    clock = VirtualClock()
    daemon, emg, _, transport = master_daemon(rig, clock.now_ns)
    daemon.attach(Scheduler(1000, clock, name="master"))  # the tasks are stepped by hand below

    def receive(mode):  # the link task took a follower state now
        msg = wire.ArmStateMsg(
            position=np.array([0.45, 0.0, 0.1]),
            rotation=np.eye(3),
            velocity=np.zeros(6),
            wrench=np.r_[PUSH, 0.0, 0.0, 0.0],
            stiffness=np.full(6, 300.0),
            stamp_ns=clock.now_ns(),
            mode=mode,
        )
        daemon.follower_state = msg
        daemon.arm_state.write(msg if mode == ACTIVE else None, clock.now_ns())

    def step(dt_ms):
        clock.advance(dt_ms * MS)
        emg.push([clock.now_ns()], [[LEVEL, -LEVEL] * 4])
        daemon.luo.step(clock.now_ns(), 0.005)
        daemon.teleimpedance_step(clock.now_ns(), 0.005)
        return daemon.status().as_dict()["stylus_feedback_since_ns"], float(np.linalg.norm(daemon.master.stylus_force))

    try:
        assert step(5) == (None, 0.0)  # no follower state yet
        receive(ACTIVE)
        t1 = clock.now_ns()
        since, norm = step(0)
        assert since == t1 and norm > 0.5  # the 30 Hz filter's first 5 ms step towards 1 N
        for _ in range(19):
            since, norm = step(5)  # held state 5..95 ms old: still fresh
        assert since == t1 and norm == pytest.approx(1.0, abs=1e-6)
        assert step(6)[0] is None  # 101 ms old: stale, no force, no "since"
        receive(ACTIVE)
        t2 = clock.now_ns()
        assert step(0)[0] == t2  # fresh again: a new "since", not the old one
        receive(SAFE)
        assert step(5)[0] is None  # not active
        receive(ACTIVE)
        assert step(5)[0] == clock.now_ns()
    finally:
        daemon.shutdown()
        transport.close()


# ------------------------------------------------------------------------------ force feedback, fake follower
class FakeArmFollower:
    """Publishes ``arm_state`` at 200 Hz: per time window a mode and an external wrench (N, arm frame)."""

    name = "fake_arm_follower"

    def __init__(self, rig, port, script) -> None:
        self.t = Transport(
            rig.transport, rig.rig.name, "follower", EndpointConfig(listen=[f"tcp/127.0.0.1:{port}"])
        ).open()
        self.t.announce()
        self.out = self.t.outlet("arm_state")
        self.script = script  # [(until_s, mode or None = silent, force (3,))]
        self.t0 = None
        self.sends = Periodic(5 * MS)  # on every 200 Hz period the loop reaches, once after a stall

    def at(self, t: float):
        return next(((mode, f) for until, mode, f in self.script if t < until), (None, None))

    def step(self, now, period_s):
        if self.t0 is None:
            self.t0 = now
        mode, force = self.at((now - self.t0) / 1e9)
        if self.sends.due(now) and mode is not None:
            self.out.send(
                wire.ArmStateMsg(
                    position=np.array([0.45, 0.0, 0.1]),
                    rotation=np.eye(3),
                    velocity=np.zeros(6),
                    wrench=np.r_[force, 0.0, 0.0, 0.0],
                    stiffness=np.full(6, 300.0),
                    stamp_ns=now,
                    mode=mode,
                )
            )


ACTIVE, SAFE = wire.FollowerMode.ACTIVE, wire.FollowerMode.SAFE
PUSH = np.array([0.0, 10.0, 0.0])  # N on the arm, +y
SHOVE = np.array([0.0, 0.0, 100.0])  # N on the arm, +z: 10 N on the stylus before the 3 N limit
SCRIPT = [
    (0.5, ACTIVE, np.zeros(3)),
    (1.0, ACTIVE, PUSH),
    (1.5, ACTIVE, SHOVE),
    (2.0, SAFE, SHOVE),
    (2.5, ACTIVE, PUSH),
    (3.2, None, None),
]


def test_follower_wrench_becomes_stylus_force_only_while_fresh_and_active():
    port = free_port()
    rig = arm_rig(f"ff{port}", [f"tcp/127.0.0.1:{port}"])
    fake = FakeArmFollower(rig, port, SCRIPT)
    daemon, _, stylus, transport = master_daemon(rig)
    sched = Scheduler(1000, RealClock(), gc_policy="normal", name="master")
    daemon.attach(sched)
    wait_linked(fake.t, transport)
    sched.add_task(fake)
    log = []

    def record(now):
        fs = daemon.follower_state
        held = (None, None) if fs is None else (int(fs.mode), np.array(fs.wrench[:3]))
        log.append((now, daemon.master.stylus_force.copy(), daemon.arm_state.stamp_ns, held))

    sched.add_hook(record)
    try:
        sched.run(duration_s=3.2)
    finally:
        daemon.shutdown()
        transport.close()
        fake.t.close()
    ticks = [Tick((now - fake.t0) / 1e9, float(np.linalg.norm(f)), now - recv, f, *held) for now, f, recv, held in log]
    settled = {w: settled_ticks(ticks, w) for w in windows()}
    # every window has settled ticks to judge (a loaded machine may lose some to late deliveries, not all)
    assert all(len(v) >= 50 for v in settled.values()), {w: len(v) for w, v in settled.items()}
    assert all(x.norm < 1e-9 for x in settled[(0.0, 0.5)])  # no external force: nothing to feel
    push = settled[(0.5, 1.0)]
    assert all(x.norm == pytest.approx(1.0, abs=0.01) for x in push)  # 0.1 × 10 N
    expected = 0.1 * daemon.workspace.to_stylus(PUSH)
    assert np.allclose(push[-1].force, expected, atol=0.01)  # along the stylus axis that maps to arm +y
    assert all(x.norm == pytest.approx(3.0, abs=0.01) for x in settled[(1.0, 1.5)])  # clipped at 3 N
    assert all(x.norm < 1e-3 for x in settled[(1.5, 2.0)])  # the follower is safe: no feedback
    assert all(x.norm == pytest.approx(1.0, abs=0.01) for x in settled[(2.0, 2.5)])  # active again
    # silent from 2.5 s: zero once the newest state is older than FEEDBACK_MAX_AGE_NS (+ the filter's tail)
    silent = [x for x in ticks if x.t >= 2.5]
    stale = [x for x in silent if x.age > FEEDBACK_MAX_AGE_NS + 50 * MS]
    fresh = [x for x in settled_ticks(ticks, (2.0, 3.2), script_window=(2.0, 2.5)) if x.t >= 2.5]
    assert stale and all(x.norm < 1e-3 for x in stale)
    assert fresh and all(x.norm == pytest.approx(1.0, abs=0.01) for x in fresh)
    assert np.linalg.norm(stylus.sent[-1]) == 0.0  # shutdown: zero force


class Tick(NamedTuple):
    t: float  # s since the fake follower's first tick
    norm: float  # |stylus force|, N
    age: int  # ns since the held follower state arrived
    force: np.ndarray
    mode: int | None  # of the follower state the daemon held
    wrench: np.ndarray | None


SETTLE_S = 0.1  # the 30 Hz feedback filter is within 1e-8 of its input after 0.1 s (19 time constants)


def settled_ticks(ticks: list[Tick], window, script_window=None) -> list[Tick]:
    """Ticks in ``window`` whose previous ``SETTLE_S`` the daemon held a fresh follower state of the script's
    mode and wrench for ``script_window`` (default: the same window). A state that arrives late on a loaded
    machine removes the ticks it affects from judgment instead of failing the test; the logic under test (force
    from a fresh, active state; none otherwise) is judged on every tick that remains."""
    start, until = window
    s_start, s_until = script_window or window
    mode, force = next((m, f) for u, m, f in SCRIPT if s_start < u <= s_until)
    ok = [
        x.mode == int(mode) and x.age <= FEEDBACK_MAX_AGE_NS - 10 * MS and np.array_equal(x.wrench, force)
        for x in ticks
    ]
    out, good_since = [], None
    for x, good in zip(ticks, ok, strict=True):
        good_since = (x.t if good_since is None else good_since) if good else None
        if start + SETTLE_S < x.t < until and good_since is not None and x.t - good_since >= SETTLE_S:
            out.append(x)
    return out


def windows():
    start = 0.0
    for until, mode, _ in SCRIPT:
        if mode is not None:
            yield (start, until)
        start = until
