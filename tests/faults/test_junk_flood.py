"""A junk flood on the command key (issue #11, item 5), daemons as processes on plain TCP.

At 5 000 junk payloads/s for 5 s the follower used to lose real commands with the junk in its 8-sample ring
(16 watchdog trips, 347 real commands lost) and count only the junk that reached the decoder (19 035 of
25 000). What must hold: every junk payload is counted by a typed reason, the ring never overflows at that rate
(``ring_full`` stays 0, so no real command was pushed out by junk), the follower is active after the flood and
both daemons exit 0. The trips are not asserted here (a loaded machine's own stalls trip a 20 ms watchdog
without any junk); they are measured beside the 5 s before the flood, without junk, for the reliability
table.
"""

from __future__ import annotations

import time

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.transport import wire

from .harness import attacker, is_mode, lossless_publisher, paced, record, settled, status, write_rig

JUNK, RATE_HZ = 25_000, 5_000.0


def test_five_thousand_junk_payloads_a_second_are_all_counted_and_cost_no_real_command(tmp_path):
    rig = write_rig(tmp_path)
    cmd_key = rig.key("master", "command")
    with DaemonProcess("follower", rig.path) as follower, DaemonProcess("master", rig.path) as master:
        follower.wait_for(is_mode("active"), timeout=30)
        # a control: the same 5 s without junk, for the trips and gaps this machine's own stalls cause
        quiet = follower.wait_for(status, start=len(follower.events))
        time.sleep(5.0)
        before = follower.wait_for(status, start=len(follower.events))
        a = attacker(rig)
        try:
            pub = lossless_publisher(a, cmd_key)
            junk = (b"\x00junk" * 6 + i.to_bytes(4, "little") for i in range(JUNK))  # 34 bytes: not "TI"
            assert paced(pub, junk, RATE_HZ) == JUNK
        finally:
            a.close()
        n = len(follower.events)
        after = settled(follower, lambda e: (e["bad_payloads"][cmd_key], e["mode"]), start=n)
        master.wait_for(status)
    c0, c1 = before["commands"], after["commands"]
    assert c1["bad_by_reason"] == {"magic": JUNK} and after["bad_payloads"][cmd_key] == JUNK
    assert set(c1["bad_by_reason"]) <= set(wire.DROP_REASONS)
    assert c1["ring_full"] == 0
    assert c1["received"] > c0["received"] + 500  # real commands kept flowing through the flood (200 Hz, 5 s)
    trips = after["watchdog"]["trips"] - before["watchdog"]["trips"]
    control_trips = before["watchdog"]["trips"] - quiet["watchdog"]["trips"]
    control_gaps = c0["gaps"] - quiet["commands"]["gaps"]
    record(
        "junk flood on the command key, 5 000/s for 5 s",
        "every junk payload counted by reason; no real command lost to the ring; active after",
        f"{after['bad_payloads'][cmd_key]} of {JUNK} counted, ring full {c1['ring_full']} times, "
        f"{c1['gaps'] - c0['gaps']} real commands missing and {trips} trips (the 5 s before, without junk: "
        f"{control_gaps} and {control_trips}), {after['mode']} after",
        counted=after["bad_payloads"][cmd_key],
        gaps=c1["gaps"] - c0["gaps"],
        trips=trips,
    )
    assert follower.proc.returncode == 0 and master.proc.returncode == 0
