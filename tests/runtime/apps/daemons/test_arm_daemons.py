"""EMG tele-impedance over the transport: master (sim EMG + sim stylus) and follower (sim arm) on loopback.

As two processes: the follower applies exactly the stiffness the master maps from the operator's ā, and goes
safe (the arm holds its pose at safe stiffness) when the master dies. With the master as a process and the
follower daemon in this process (so the test can push its arm): the same push deflects the arm less at high
co-contraction than at low, by the stiffness the master commanded, and the push is felt on the master's stylus
until the follower goes safe."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.config import load_rig
from teleimpedance.runtime.apps.daemons.arm_follower import ArmFollowerDaemon
from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.hal import create
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.session import Transport
from tests.conftest import free_port
from tests.runtime.apps.daemons.conftest import is_mode

MS = 1_000_000
K_LOW, K_HIGH = 150.0, 1500.0  # [master] arm_stiffness_n_per_m defaults
SAFE_K = 300.0  # SimArm's safe translational stiffness


def write_rig(tmp_path, profile: str = "co-contraction-steps", stylus: str = "loop = true") -> str:
    assert (
        main(
            [
                "calibrate",
                "emg",
                "--driver",
                "sim",
                "--rest-s",
                "2",
                "--mvc-s",
                "2",
                "--out",
                str(tmp_path / "cal.json"),
            ]
        )
        == 0
    )
    fport, mport = free_port(), free_port()
    path = tmp_path / "rig.toml"
    path.write_text(
        textwrap.dedent(f"""
        [rig]
        name = "arm{fport}"
        [scheduler]
        status_hz = 10.0
        [follower]
        device = "arm"
        listen = ["tcp/127.0.0.1:{fport}"]
        [master]
        device = "arm"
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = ["tcp/127.0.0.1:{fport}"]
        emg_calibration = "cal.json"
        [devices.arm]
        kind = "arm"
        driver = "sim"
        [devices.emg]
        kind = "emg"
        driver = "sim"
        [devices.emg.settings]
        profile = "{profile}"
        [devices.stylus]
        kind = "stylus"
        driver = "sim"
        [devices.stylus.settings]
        {stylus}
    """)
    )
    return str(path)


def test_master_emg_and_stylus_drive_the_follower_arm_and_its_loss_makes_it_safe(tmp_path):
    rig = write_rig(tmp_path)  # profile: 0, 0.2, 0.5, ... of MVC, 2 s each; the stylus sweeps
    with DaemonProcess("follower", rig) as follower:
        started = follower.wait_for(lambda e: e.get("event") == "started", timeout=30)
        assert started["device"] == "arm"
        master = DaemonProcess("master", rig).start()
        try:
            follower.wait_for(is_mode("active"), timeout=30)
            n0 = len(follower.events)
            # 5 s of control: the operator's co-contraction steps from rest to 0.2 and 0.5 of MVC meanwhile
            master.wait_for(
                lambda e: e.get("event") == "status" and e["emg"]["samples"] > 1000 and e["arm_states_received"] > 500,
                timeout=30,
            )
            follower.wait_for(
                lambda e: e.get("event") == "status" and e["commands"]["received"] > 1000, timeout=30, start=n0
            )
            m_status = master.latest_status()
            n = len(follower.events)
            master.kill()
            safe = follower.wait_for(is_mode("safe"), timeout=10, start=n)
            after = follower.wait_for(
                lambda e: e.get("event") == "status" and e["mode"] == "safe" and e["t_ns"] > safe["t_ns"] + 100 * MS,
                timeout=10,
                start=n,
            )
        finally:
            master.kill()
    active = [e for e in follower.events[n0:n] if e.get("event") == "status" and e["mode"] == "active"]
    assert len(active) >= 5
    for e in active:  # the arm runs at the stiffness the master mapped from ā (eq. 5 carried to the arm)
        a, k = e["arm"]["activation"], e["arm"]["stiffness"][0]
        assert abs(k - (K_LOW + (K_HIGH - K_LOW) * a)) < 0.5, e["arm"]
        assert e["arm"]["stiffness"][1] == k and e["arm"]["stiffness"][2] == k
    ks = [e["arm"]["stiffness"][0] for e in active]
    assert max(ks) - min(ks) > 200  # it followed the operator's co-contraction steps
    assert m_status["follower_mode"] == "active" and m_status["follower_stiffness"] is not None
    assert m_status["emg"]["state"] == "tracking"
    # master gone: safe within the watchdog timeout (+ slack for a loaded machine), pose held at safe stiffness
    assert safe["reason"] in ("stale", "master_gone")
    timeout, last = safe["timeout_ns"], safe["last_command_ns"]
    if safe["reason"] == "stale":  # on the first of the follower's ticks past the timeout (however late it woke)
        assert safe["previous_tick_ns"] - last <= timeout < safe["t_ns"] - last, safe
    else:  # the master's liveliness token went first
        assert safe["t_ns"] - last <= timeout, safe
    assert after["arm"]["stiffness"][:3] == [SAFE_K] * 3
    held = after["arm"]["position_m"]
    last_active = active[-1]["arm"]["position_m"]
    assert all(abs(h - p) < 0.05 for h, p in zip(held, last_active, strict=True))  # no drop under gravity, no jump
    assert after["arm"]["errors"] == 0 and after["commands"]["bad"] == 0


# ------------------------------------------------------------------------------------------ push, end to end
PUSH_N = 10.0  # along the arm's +y
#: In EMG profile time ("low-high": 0.15 of MVC on [0, 5) s, 0.7 on [5, 10) s, 0.5 s ramps): unloaded, pushed
#: and measured windows of each phase.
PHASES = {"low": (1.5, 2.0, 4.0), "high": (6.5, 7.0, 9.0)}  # baseline from, push from, push until
MEASURE_S = 1.0  # the end of each push, averaged (the stiffness follows the EMG noise at a few Hz)
#: The master's 30 Hz stylus-force filter (α = 0.61 per 5 ms step, more after a longer one) is within 1e-4 of its
#: input 50 ms after a step change.
SETTLE_NS = 50 * MS


class Operator:
    """Follower-side script: the environment pushes the arm in each phase of the master's EMG profile.

    Profile time comes from the master's own status (``emg.samples`` / 200 Hz at its ``t_ns``): the sim EMG
    starts when the master configures it, before it reports anything.
    """

    name = "push"

    def __init__(self, master, arm, daemon) -> None:
        self.master, self.arm, self.daemon = master, arm, daemon
        self.zero_ns: int | None = None  # CLOCK_MONOTONIC of EMG profile time 0
        self.pushing = False
        self.log = []  # (profile s, position (3,), applied K, follower mode, ā received)

    def profile_s(self, now: int) -> float | None:
        if self.zero_ns is None:
            st = self.master.latest_status()
            if st is None or not st["emg"]["samples"]:
                return None
            self.zero_ns = st["t_ns"] - round(st["emg"]["samples"] / 200 * 1e9)
        return (now - self.zero_ns) / 1e9

    def step(self, now, period_s) -> None:
        t = self.profile_s(now)
        if t is None:
            return
        want = any(push <= t < until for _, push, until in PHASES.values())
        if want != self.pushing:
            self.arm.set_push([0.0, PUSH_N if want else 0.0, 0.0])
            self.pushing = want
        st, cmd = self.daemon.follower.state.value, self.daemon.intake.command
        if st is not None:
            self.log.append(
                (
                    t,
                    st.position.copy(),
                    float(self.daemon._stiffness()[0]),
                    int(self.daemon.mode),
                    cmd.activation if cmd is not None else float("nan"),
                )
            )

    def done(self) -> bool:
        return self.log and self.log[-1][0] >= PHASES["high"][2]


def test_the_same_push_deflects_the_arm_less_at_higher_co_contraction_end_to_end(tmp_path):
    """Master as a process (sim EMG "low-high", stylus held still); the follower daemon in this process, so the
    test can push its sim arm: operator EMG → master → zenoh → follower arm; arm wrench → zenoh → stylus."""
    rig_path = write_rig(tmp_path, profile="low-high", stylus='path = "hold"')
    rig = load_rig(rig_path)
    arm = create("arm", "sim")
    arm.configure()
    arm.activate()
    transport = Transport(rig.transport, rig.rig.name, "follower", rig.follower).open()
    daemon = ArmFollowerDaemon(rig, arm, transport)
    sched = Scheduler(1000, RealClock(), gc_policy="normal", name="follower")
    daemon.attach(sched)
    master = DaemonProcess("master", rig_path).start()
    try:
        master.wait_for(lambda e: e.get("event") == "started", timeout=30)
        op = Operator(master, arm, daemon)
        sched.add_task(op)
        sched.add_hook(lambda now: op.done() and sched.request_stop())
        sched.run(duration_s=20.0)
        assert op.done(), f"the run ended at profile time {op.log[-1][0] if op.log else None}"
        n_running = len(master.events)
        daemon.shutdown()  # a last state with mode "safe", then silence
        transport.close()
        # safe, or already gone (its token went with its session: its last mode is no longer shown, issue #11)
        first_safe = master.wait_for(
            lambda e: e.get("event") == "status" and e["follower_mode"] in ("safe", None), timeout=10, start=n_running
        )
        # the next status: the one that saw the change may hold a stylus force from before it (the stylus
        # task runs after the link task that took the safe state, at its own rate)
        after = master.wait_for(
            lambda e: e.get("event") == "status" and e["follower_mode"] in ("safe", None),
            timeout=10,
            start=master.events.index(first_safe) + 1,
        )
    finally:
        master.kill()
        arm.finalize()
    t = np.array([x[0] for x in op.log])
    pos = np.array([x[1] for x in op.log])
    k = np.array([x[2] for x in op.log])
    modes = np.array([x[3] for x in op.log])
    a = np.array([x[4] for x in op.log])
    result = {}
    active = modes == wire.FollowerMode.ACTIVE
    for name, (base_from, push_from, until) in PHASES.items():
        base = (t >= base_from) & (t < push_from)
        load = (t >= until - MEASURE_S) & (t < until)
        # a loaded machine can delay commands past the watchdog for a few ticks (safe, then resumed): measure
        # on the active ticks, as long as they are most of the window
        assert active[base].mean() > 0.8 and active[load].mean() > 0.8, f"{name}: follower mostly not active"
        base, load = base & active, load & active
        deflection = float(pos[load, 1].mean() - pos[base, 1].mean())
        result[name] = {"deflection": deflection, "k": float(k[load].mean()), "a": float(np.nanmean(a[load]))}
    low, high = result["low"], result["high"]
    assert high["a"] > low["a"] + 0.3, result  # the operator's co-contraction reached the follower as ā
    assert high["k"] > 2 * low["k"], result
    assert 0 < high["deflection"] < 0.6 * low["deflection"], result  # stiffer arm, smaller deflection
    for r in result.values():  # the arm's measured stiffness is the one the master commanded (within 25 %)
        assert PUSH_N / r["deflection"] == pytest.approx(r["k"], rel=0.25), result
    # force feedback of the push on the master's stylus: 0.1 × 10 N, nothing while unloaded, nothing once the
    # follower is safe
    statuses = [e for e in master.events[:n_running] if e.get("event") == "status"]

    def stylus_n(lo, hi, settled=False):
        """|stylus force| of the statuses in profile time [lo, hi); ``settled``: only those whose force had come
        from a fresh state of an active follower for the filter's settle time (a stall that held the states
        back, or a watchdog trip, zeroes the force for a while: that is the feedback rule working, judged in
        tests/runtime/apps/daemons/test_arm_master_inprocess.py, not the push)."""
        sel = [e for e in statuses if lo <= (e["t_ns"] - op.zero_ns) / 1e9 < hi]
        assert sel, (lo, hi)
        if settled:
            sel = [
                e
                for e in sel
                if e["stylus_feedback_since_ns"] is not None and e["t_ns"] - e["stylus_feedback_since_ns"] >= SETTLE_NS
            ]
        return [float(np.linalg.norm(e["stylus_force_n"])) for e in sel]

    for base_from, push_from, until in PHASES.values():
        assert max(stylus_n(base_from, push_from)) < 0.05
        pushed = stylus_n(until - MEASURE_S, until, settled=True)
        assert len(pushed) >= 3, pushed  # of the ~10 statuses in the window (status_hz = 10)
        assert all(f == pytest.approx(0.1 * PUSH_N, abs=0.2) for f in pushed), pushed
    assert np.linalg.norm(after["stylus_force_n"]) < 1e-3
