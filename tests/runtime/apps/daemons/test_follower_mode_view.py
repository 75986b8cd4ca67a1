"""The master never shows a dead follower's last mode as its current one (issue #11, item 7).

Before: after the follower was SIGKILLed the master's status read "follower down active". What must hold: the
mode is the newest state's while the follower is there; its liveliness token going, or 1 s without a state,
makes it unknown ("-", ``null``, with a ``follower_mode`` event saying why); a follower that comes back
reports its mode afresh. Unit tests on a virtual clock, then the master daemon in process against a fake
follower that disappears.
"""

from __future__ import annotations

import numpy as np

from teleimpedance.hal_sim.memory import MemoryGlove
from teleimpedance.runtime.apps.config import parse_rig
from teleimpedance.runtime.apps.daemons.master import MasterDaemon
from teleimpedance.runtime.apps.daemons.peer_mode import STATE_SILENCE_NS, FollowerModeView
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import EndpointConfig
from teleimpedance.runtime.transport.presence import PresenceEvent
from teleimpedance.runtime.transport.session import Transport

from ....faults.harness import free_port, record

ACTIVE, SAFE = int(wire.FollowerMode.ACTIVE), int(wire.FollowerMode.SAFE)


def view():
    events = []
    return FollowerModeView(lambda kind, text, **f: events.append(f)), events


def test_the_mode_is_the_newest_states_and_unknown_once_the_follower_is_gone():
    v, events = view()
    v.on_state(ACTIVE, 0, 10)
    v.on_state(ACTIVE, 0, 20)  # no change: no event
    assert v.mode_name == "active" and [e["mode"] for e in events] == ["active"]
    v.on_presence([PresenceEvent("recorder", False, "k"), PresenceEvent("follower", False, "k")], 30)
    assert v.mode_name is None and events[-1] == {"mode": None, "reason": "gone", "t_ns": 30}
    v.on_presence([PresenceEvent("follower", False, "k")], 40)  # said once
    assert len(events) == 2
    v.on_state(SAFE, int(wire.SafeReason.NO_COMMAND_YET), 50)  # a restarted follower reports afresh
    assert v.mode_name == "safe" and events[-1]["reason"] == "no_command_yet"


def test_a_silent_follower_has_no_known_mode_after_one_second():
    v, events = view()
    v.on_state(ACTIVE, 0, 0)
    v.check(STATE_SILENCE_NS)
    assert v.mode_name == "active"
    v.check(STATE_SILENCE_NS + 1)
    assert v.mode_name is None and events[-1]["reason"] == "silent"


def test_the_masters_status_says_the_follower_is_down_without_a_mode_after_it_died():
    port = free_port()
    rig = parse_rig(
        {
            "rig": {"name": f"mv{port}"},
            "follower": {"listen": [f"tcp/127.0.0.1:{port}"]},
            "master": {"listen": [], "connect": [f"tcp/127.0.0.1:{port}"]},
        }
    )
    glove = MemoryGlove()
    glove.configure()
    glove.activate()
    mt = Transport(rig.transport, rig.rig.name, "master", rig.master).open()
    ft = Transport(rig.transport, rig.rig.name, "follower", EndpointConfig(listen=[f"tcp/127.0.0.1:{port}"])).open()
    ft.announce()
    states = ft.outlet("state")
    daemon = MasterDaemon(rig, glove, (rig.master.hand_lower_rad, rig.master.hand_upper_rad), mt)
    sched = Scheduler(1000, RealClock(), gc_policy="normal", name="master")
    daemon.attach(sched)

    class FakeFollower:
        """States at 200 Hz for 2 s, then gone: its session closes (what a killed process's does)."""

        name = "fake_follower"
        t0 = None
        up = None

        def step(self, now, period_s):
            self.t0 = self.t0 or now
            if self.up is None and now - self.t0 >= 2_000_000_000:
                self.up = daemon.status()
                ft.close()
            elif self.up is None and now % 5_000_000 < 1_000_000:
                states.send(wire.HandStateMsg(np.zeros(6), np.zeros(6), np.zeros(6), mode=ACTIVE))

    fake = FakeFollower()
    sched.add_task(fake)
    try:
        sched.run(duration_s=3.5)
        up, down = fake.up, daemon.status()
    finally:
        daemon.shutdown()
        mt.close()
        ft.close()
    assert up.follower_present and up.follower_mode == "active"
    assert not down.follower_present and down.follower_mode is None
    assert "follower down - |" in down.line()
    record(
        "master status after its follower's session closed",
        "the follower is shown down with no mode, never its last one",
        f"'{down.line().split(' | ')[1]}' (was '{up.line().split(' | ')[1]}')",
    )
