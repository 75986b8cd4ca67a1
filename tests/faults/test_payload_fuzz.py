"""The payload fuzzer (issue #11, item 5): 10 000 fuzzed payloads on every key the follower, the master and the
recorder subscribe to, each one accounted for, every drop by a typed reason.

Before, 28 of 10 205 fuzzed payloads were counted nowhere (the pongs answering another node's ping had a counter
no status showed, and a full ring dropped payloads unseen). Here an attacker's session connects to a follower
and a master that run alone (no peer: every payload on their keys is the attacker's) and a recorder connects to
it; it publishes :func:`~.payloads.fuzzed` payloads on each key. What must hold, exactly, for each daemon and
key: the payloads it decoded are those the wire decoder decodes, its drops by reason are the decoder's
(``age`` never: without pongs from a peer no clock offset is known), nothing was lost in a ring, and each
decoded payload ended in one of its consumer's counters (a command: accepted, reordered, a jump or foreign; a
pong: one of the ``pongs_*``; a ping: answered or unanswered). The recorder's per-key messages and invalid
are the same split. The rings are made 8 192 deep here so that a stall of this loaded machine cannot lose
payloads (the default ring against a flood is ``test_junk_flood.py``'s subject).
"""

from __future__ import annotations

import time
from collections import Counter

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.apps.launch import ChildProcess
from teleimpedance.runtime.apps.recorder import run_recorder
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import TransportConfig
from teleimpedance.runtime.transport.session import Transport

from .harness import free_port, lossless_publisher, record, rng, settled, status, write_rig
from .payloads import fuzzed, verdicts

N = 10_000
RATE_HZ = 3000.0  # per key


def test_every_fuzzed_payload_on_every_subscribed_key_is_counted_by_a_typed_reason(tmp_path):
    random, seed = rng("payload-fuzz")
    rig = write_rig(tmp_path, transport="ring_capacity = 8192", linked=False)
    keys = {  # key -> message type; who subscribes: f follower, m master, r the recorder (every key)
        rig.key("master", "command"): wire.MsgType.HAND_COMMAND,  # f
        rig.key("master", "pong"): wire.MsgType.PONG,  # f
        rig.key("probe", "ping"): wire.MsgType.PING,  # f, m (teleimpedance/<rig>/*/ping)
        rig.key("follower", "state"): wire.MsgType.HAND_STATE,  # m
        rig.key("follower", "feedback"): wire.MsgType.FEEDBACK,  # m
        rig.key("follower", "pong"): wire.MsgType.PONG,  # m
    }
    now = time.monotonic_ns()
    payloads = {k: fuzzed(t, N, random, now) for k, t in keys.items()}
    expected = {k: verdicts(keys[k], p) for k, p in payloads.items()}
    port = free_port()
    follower = DaemonProcess("follower", rig.path).start()
    master = DaemonProcess("master", rig.path).start()
    a = Transport(TransportConfig(), rig.name, "probe", listen=[f"tcp/127.0.0.1:{port}"], connect=rig.endpoints)
    recorder = ChildProcess(
        run_recorder,
        {"connect": [f"tcp/127.0.0.1:{port}"], "out": str(tmp_path / "fuzz.mcap"), "json_summary": True},
        name="recorder",
    )
    try:
        follower.wait_for(status, timeout=30)
        master.wait_for(status, timeout=30)
        a.open()
        recorder.start()
        pubs = {k: lossless_publisher(a, k, timeout_s=30) for k in keys}
        end = time.monotonic() + 30
        while len(a.peers()) < 3 and time.monotonic() < end:  # the recorder's link too
            time.sleep(0.05)
        time.sleep(0.5)  # its subscription crosses the link
        start = time.monotonic()
        for i in range(N):
            for k, pub in pubs.items():
                pub.put(payloads[k][i])
            delay = start + (i + 1) / RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        for proc in (follower, master):
            settled(proc, lambda e: sorted(e["bad_payloads"].items()), start=len(proc.events), quiet_s=1.5)
        time.sleep(0.5)
    finally:
        rc_r = recorder.stop()
        a.close()
        rc_f, rc_m = follower.stop(), master.stop()
    fs, ms = follower.summary, master.summary
    rs = recorder.last_event(lambda e: "channels" in e)
    assert rc_f == 0 and rc_m == 0 and rc_r == 0 and fs and ms and rs, (seed, rc_f, rc_m, rc_r)
    ping_key = f"teleimpedance/{rig.name}/*/ping"
    subscribed = {
        "follower": (fs, {rig.key("master", "command"), rig.key("master", "pong"), rig.key("probe", "ping")}),
        "master": (
            ms,
            {
                rig.key("follower", "state"),
                rig.key("follower", "feedback"),
                rig.key("follower", "pong"),
                rig.key("probe", "ping"),
            },
        ),
    }
    taken = 0
    for who, (summary, sent_keys) in subscribed.items():
        for k in sent_keys:
            inlet = summary["inlets"][ping_key if k.endswith("/ping") else k]
            decoded, drops = expected[k]
            assert inlet["ring_full"] == 0, (seed, who, k)
            assert Counter(inlet["dropped"]) == drops, (seed, who, k, inlet["dropped"], drops)
            assert set(inlet["dropped"]) <= set(wire.DROP_REASONS)
            if k.endswith("/ping"):  # its own pings too: the rest of the decoded ones are the fuzzer's
                own = inlet["decoded"] - decoded
                assert 0 <= own <= summary["published"]["ping"], (seed, who, inlet, decoded)
                assert summary["published"]["pong"] + summary["pings_unanswered"] == decoded, (seed, who)
            else:
                assert inlet["decoded"] == decoded, (seed, who, k, inlet, decoded)
            if k.endswith("/pong"):
                lat = summary["latency"]
                accounted = sum(
                    lat[f]
                    for f in (
                        "pongs",
                        "pongs_foreign",
                        "pongs_implausible",
                        "pongs_unsolicited",
                        "pongs_duplicate",
                        "pongs_inconsistent",
                    )
                )
                assert accounted == decoded, (seed, who, lat, decoded)
            taken += N
    c = fs["commands"]
    assert (
        c["accepted"] + c["reordered"] + c["jumps"] + c["foreign"]
        == c["received"]
        == expected[rig.key("master", "command")][0]
    ), (seed, c)
    assert c["bad_by_reason"].get("age", 0) == 0
    for k, (decoded, drops) in expected.items():
        channel = rs["channels"][k]
        assert channel["messages"] == decoded and channel["invalid"] == sum(drops.values()), (seed, k, channel)
    total = sum(len(p) for p in payloads.values())
    drops = sum(sum(d.values()) for _, d in expected.values())
    reasons = set().union(*[d for _, d in expected.values()])
    record(
        "payload fuzzer: 10 000 per subscribed key of the follower, the master and the recorder",
        "every payload decoded or dropped by a typed reason; each decoded one in a counter; none lost",
        f"{taken} deliveries to the daemons + {total} to the recorder: every one accounted for exactly "
        f"({drops} drops by {len(reasons)} reasons, 0 ring overflows)",
        seed=seed,
    )
