"""Forged packets on plain TCP (issue #11, items 3, 4 and the liveliness spoof), daemons as processes.

An attacker's zenoh session connects to both daemons (no TLS, no access control: what a rig without
``zenoh_config`` allows) and forges traffic under the master's source id, which it reads from the master's
own packets. What must hold:

- **Sequence hijack**: one command with ``seq = 2^64 − 1`` is not applied (counted as a jump); the real
  commands keep being applied, the follower stays active, ``gaps`` stays plausible. Before: all later real
  commands counted as reordered, the follower went safe for good, ``gaps`` read 18446744073709551411. A forged
  jump inside the bound costs at most a resync run, then the real stream is followed again.
- **Pong forging**: 40 forged pongs in 4 s, each answering one of the follower's pings faster than the master
  and putting the master's clock 10 s ahead, leave the follower's offset where it was (within the round trip)
  and are counted. Before: the offset went to 9.9996 s and 644 real commands were judged stale.
- **Liveliness spoofing**: a forged master token neither keeps a follower active once its master is SIGKILLed
  (the master's token going is still reported, and the watchdog would trip within the timeout anyway) nor,
  withdrawn, takes the real master away (zenoh reports a key's token once while another session holds it).

The daemons run with a 250 ms command timeout: these tests are about logic, and a loaded machine's own stalls
must not pass for an effect of the forged traffic (the trip bound itself is checked on the follower's tick
times in the kill matrix).
"""

from __future__ import annotations

import time

import numpy as np

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.sequence import MAX_JUMP, RESYNC_RUN

from .harness import MS, U64_MAX, attacker, is_mode, lossless_publisher, record, settled, status, write_rig

TIMEOUT = "command_timeout_ms = 250.0\nsafe_on_master_gone = false"


def linked(tmp_path, follower_extra=TIMEOUT):
    rig = write_rig(tmp_path, follower=follower_extra)
    follower = DaemonProcess("follower", rig.path).start()
    master = DaemonProcess("master", rig.path).start()
    follower.wait_for(is_mode("active"), timeout=30)
    master.wait_for(status, timeout=30)
    return rig, follower, master


def test_one_command_at_the_end_of_u64_cannot_lock_the_master_out(tmp_path):
    rig, follower, master = linked(tmp_path)
    try:
        master_source = master.events[0]["source"]
        before = follower.wait_for(status, start=len(follower.events))
        a = attacker(rig)
        try:
            pub = lossless_publisher(a, rig.key("master", "command"))
            forged = wire.HandCommandMsg(np.full(6, 2.0), source_ns=time.monotonic_ns())
            pub.put(wire.encode(forged, source=master_source, seq=U64_MAX, send_ns=time.monotonic_ns()))
            n = len(follower.events)
            time.sleep(3.0)
            # and a jump inside the bound: taken, then the real stream is behind it until a resync run
            newest = follower.wait_for(status, start=n)["commands"]["newest_seq"]
            pub.put(wire.encode(forged, source=master_source, seq=newest + MAX_JUMP, send_ns=time.monotonic_ns()))
            time.sleep(1.0)
        finally:
            a.close()
        after = follower.wait_for(lambda e: status(e) and e["mode"] == "active", start=len(follower.events), timeout=10)
        statuses = [e for e in follower.events[n:] if status(e)]
    finally:
        master.stop()
        follower.stop()
    c0, c1 = before["commands"], after["commands"]
    assert c1["jumps"] >= 1 and c1["resyncs"] >= 1
    assert c1["gaps"] - c0["gaps"] < 2 * MAX_JUMP  # the in-bound jump's gap at most, never 2^64
    assert c1["accepted"] - c0["accepted"] > 500  # 4 s of 200 Hz real commands kept being taken
    assert all(e["commands"]["newest_seq"] != U64_MAX for e in statuses)  # the forged one never applied
    assert c1["reordered"] - c0["reordered"] <= RESYNC_RUN  # the real commands behind the in-bound jump
    assert after["mode"] == "active"
    record(
        "sequence hijack: one command with the master's source, seq 2^64-1 (then one at newest + 1000)",
        "not applied; real commands keep being applied; no lock-out; gaps plausible",
        f"{c1['accepted'] - c0['accepted']} real commands accepted in ~4 s, {c1['jumps']} jump(s), "
        f"{c1['resyncs']} resync(s), {c1['reordered'] - c0['reordered']} reordered, gaps +{c1['gaps'] - c0['gaps']}, "
        f"active after",
    )
    assert follower.proc.returncode == 0 and master.proc.returncode == 0


def test_forty_forged_pongs_cannot_move_the_followers_clock_offset(tmp_path):
    rig, follower, master = linked(tmp_path)
    try:
        master_source = master.events[0]["source"]
        follower_source = follower.events[0]["source"]
        before = follower.wait_for(status, start=len(follower.events))
        a = attacker(rig)
        answered = 0
        try:
            pings = a.inlet("ping", "follower", capacity=64)
            pub = lossless_publisher(a, rig.key("master", "pong"))
            end = time.monotonic() + 8.0
            while answered < 40 and time.monotonic() < end:
                for r in pings.poll():
                    if r.header.source != follower_source:
                        continue
                    ten_s_ahead = r.header.send_ns + 10_000_000_000 + 20_000  # 20 µs "up", the master 10 s ahead
                    pong = wire.PongMsg(follower_source, r.header.seq, r.header.send_ns, ten_s_ahead)
                    pub.put(wire.encode(pong, source=master_source, seq=10**6 + answered, send_ns=ten_s_ahead + 1000))
                    answered += 1
                time.sleep(0.0002)
        finally:
            a.close()
        after = settled(follower, lambda e: e["latency"]["pongs_duplicate"], start=len(follower.events))
    finally:
        master.stop()
        follower.stop()
    lat0, lat1 = before["latency"], after["latency"]
    forged_counted = (lat1["pongs_duplicate"] - lat0["pongs_duplicate"]) + (
        lat1["pongs_inconsistent"] - lat0["pongs_inconsistent"]
    )
    stale = after["commands"]["stale"] - before["commands"]["stale"]
    assert answered == 40
    assert abs(lat1["offset_ns"]) < 5 * MS  # one host: the true offset is 0; it stayed there, within the RTT
    assert lat1["offset_steps"] == 0
    assert forged_counted >= 40  # each forged pong counted (inconsistent, and its ping answered twice)
    assert stale <= 5 and after["mode"] == "active"
    record(
        "pong forging: 40 pongs from the master's source, 10 s ahead, racing the real ones",
        "the offset does not follow; forged pongs are counted",
        f"offset {lat1['offset_ns'] / 1e6:+.3f} ms after (was {lat0['offset_ns'] / 1e6:+.3f}); "
        f"{lat1['pongs_inconsistent'] - lat0['pongs_inconsistent']} inconsistent + "
        f"{lat1['pongs_duplicate'] - lat0['pongs_duplicate']} duplicate counted; {stale} commands stale",
    )


def test_a_forged_master_token_neither_keeps_the_follower_active_nor_takes_the_master_away(tmp_path):
    rig, follower, master = linked(tmp_path, follower_extra="command_timeout_ms = 250.0\nsafe_on_master_gone = true")
    a = attacker(rig)
    try:
        session = a.require_session()
        token = session.liveliness().declare_token(f"teleimpedance/{rig.name}/master/alive")
        time.sleep(0.5)
        token.undeclare()  # withdrawn while the real master's token stands: nothing happens
        n = len(follower.events)
        time.sleep(1.0)
        changes = [e for e in follower.events[n:] if e.get("event") == "presence" or e.get("reason") == "master_gone"]
        assert not changes, changes
        session.liveliness().declare_token(f"teleimpedance/{rig.name}/master/alive")  # and kept this time
        time.sleep(0.5)
        n = len(follower.events)
        master.kill()  # SIGKILL: its token goes, the forged one stays
        safe = follower.wait_for(is_mode("safe"), start=n, timeout=10)
        later = follower.wait_for(status, start=follower.events.index(safe) + 1, timeout=10)
    finally:
        a.close()
        master.kill()
        follower.stop()
    # the master's token going is reported even while the forged one stands (master_gone, at once), and had it
    # not been, the watchdog trips on time: either way safe, never later than the first tick past the timeout
    last = safe["last_command_ns"]
    assert safe["reason"] in ("master_gone", "stale")
    assert safe["previous_tick_ns"] - last <= safe["timeout_ns"]
    assert later["mode"] == "safe"
    record(
        "liveliness spoofing: a forged master token (withdrawn, then kept while the master is SIGKILLed)",
        "cannot take the master away; cannot keep the follower active",
        f"withdrawn: no presence or mode change; master killed: safe ({safe['reason']}) "
        f"{(safe['t_ns'] - safe['last_command_ns']) / 1e6:.1f} ms after the last command (timeout "
        f"{safe['timeout_ns'] / 1e6:g} ms)",
    )
