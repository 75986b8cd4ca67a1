"""Clock offset from minimum-RTT exchanges, one-way and end-to-end figures, on synthetic timestamps."""

from __future__ import annotations

import random

import pytest

from teleimpedance.runtime.transport import latency, wire

US = 1000


def exchange(t0: int, theta: int, up: int, hold: int, down: int) -> tuple[int, int, int, int]:
    """Timestamps of one ping/pong: ``theta`` = responder clock − pinger clock, delays in ns."""
    t1 = t0 + up + theta
    t2 = t1 + hold
    t3 = t2 - theta + down
    return t0, t1, t2, t3


def test_symmetric_exchange_gives_exact_offset_and_rtt():
    sync = latency.ClockSync()
    rtt, off = sync.add(*exchange(1_000_000, theta=5_000_000, up=100 * US, hold=700 * US, down=100 * US))
    assert rtt == 200 * US and off == 5_000_000
    assert sync.offset_ns == 5_000_000 and sync.error_bound_ns() == 100 * US


def test_offset_comes_from_the_minimum_rtt_exchange():
    rng = random.Random(3)
    sync = latency.ClockSync(window=50)
    theta = -12_345_678
    for i in range(50):
        # asymmetric, jittery delays; one exchange (i == 17) is fast and nearly symmetric
        up, down = (60 * US, 62 * US) if i == 17 else (rng.randint(100, 3000) * US, rng.randint(100, 300) * US)
        sync.add(*exchange(i * 10_000_000, theta, up, rng.randint(0, 900) * US, down))
    assert sync.rtt_min_ns == 122 * US
    assert sync.offset_ns == theta + (60 * US - 62 * US) // 2
    assert abs(sync.offset_ns - theta) <= sync.error_bound_ns()


def test_window_forgets_old_exchanges():
    sync = latency.ClockSync(window=3)
    sync.add(*exchange(0, 1000, 10 * US, 0, 10 * US))  # best, then pushed out
    for i in range(3):
        sync.add(*exchange((i + 1) * 1_000_000, 2000, 50 * US, 0, 50 * US))
    assert sync.rtt_min_ns == 100 * US and sync.offset_ns == 2000


def test_pinger_ignores_other_pingers_and_estimates_one_way():
    p = latency.Pinger(source=11)
    theta = 3_000_000
    for i in range(10):
        t0, t1, t2, t3 = exchange(i * 5_000_000, theta, up=150 * US, hold=300 * US, down=250 * US)
        h = wire.Header(1, wire.MsgType.PONG, 99, i + 1, t2)
        p.sent(i + 1, t0)
        assert p.on_pong(h, wire.PongMsg(11, i + 1, t0, t1), t3) == 400 * US
        assert p.on_pong(h, wire.PongMsg(12, i + 1, t0, t1), t3) is None
    assert p.pongs == 10 and p.foreign == 10
    # offset error is (up − down)/2 = −50 µs, so forward = up − error = 200 µs, backward = 200 µs
    assert p.sync.offset_ns == theta - 50 * US
    assert p.forward.snapshot().p50 == pytest.approx(200 * US, rel=0.005)
    assert p.backward.snapshot().p50 == pytest.approx(200 * US, rel=0.005)
    assert p.rtt.snapshot().max == 400 * US


def test_respond_echoes_the_ping():
    pong = latency.respond(wire.Header(1, wire.MsgType.PING, 77, 5, 1234), recv_ns=999)
    assert (pong.ping_source, pong.ping_seq, pong.ping_send_ns, pong.ping_recv_ns) == (77, 5, 1234, 999)


def test_age_uses_the_sender_offset():
    # sender clock is 10 ms ahead; it sent at its 110 ms = our 100 ms; we received at our 100.3 ms
    assert latency.age_ns(100_300_000, 110_000_000, 10_000_000) == 300_000


def test_end_to_end_counts_each_command_once():
    e = latency.EndToEnd()
    offset = 2_000_000  # follower clock − master clock
    # glove read at master 1.000 s; applied at follower 1.0035 s = master 1.0015 s
    assert e.on_state(7, 1_000_000_000, 1_003_500_000, offset) == 1_500_000
    assert e.on_state(7, 1_000_000_000, 1_003_500_000, offset) is None  # same command echoed again
    assert e.on_state(0, 0, 0, offset) is None
    assert e.glove_to_applied.count == 1
    # contact at follower 2.010 s = master 2.008 s, vibration written at master 2.0095 s
    assert e.on_vibration(2_010_000_000, 2_009_500_000, offset) == 1_500_000


def test_summary_in_ms():
    e = latency.EndToEnd()
    assert latency.summary_ms(e.glove_to_applied)["p50"] is None
    for v in (1_000_000, 2_000_000, 3_000_000):
        e.glove_to_applied.record(v)
    s = latency.summary_ms(e.glove_to_applied)
    assert s["count"] == 3 and s["max"] == pytest.approx(3.0, rel=1e-15) and s["mean"] == pytest.approx(2.0, rel=1e-15)
    assert s["p50"] == pytest.approx(2.0, rel=0.005)


def test_pongs_with_impossible_stamps_change_nothing():
    p = latency.Pinger(source=7)
    header = wire.Header(1, 7, 99, 1, 2_000_000)  # t2
    for seq, t0 in ((1, 1_000_000), (2, u64 := (1 << 64) - 1), (3, 0), (4, 1_000_000)):
        p.sent(seq, t0)
    assert p.on_pong(header, wire.PongMsg(7, 1, 1_000_000, 1_500_000), 2_600_000) == 1_100_000
    offset = p.sync.offset_ns
    for pong, t2 in [
        (wire.PongMsg(7, 2, u64, 0), 2_000_000),
        (wire.PongMsg(7, 3, 0, u64), 2_000_000),
        (wire.PongMsg(7, 4, 1_000_000, 1_000_000), u64),
    ]:
        assert p.on_pong(wire.Header(1, 7, 99, 2, t2), pong, 3_000_000) is None
    assert p.implausible == 3 and p.pongs == 1 and p.sync.offset_ns == offset and p.rtt.count == 1


def test_end_to_end_figures_from_impossible_stamps_are_not_recorded():
    e = latency.EndToEnd()
    u64 = (1 << 64) - 1
    assert e.on_state(1, 1_000, u64, 0) is None
    assert e.on_vibration(u64, 2_000, 0) is None
    assert e.implausible == 2 and e.glove_to_applied.count == 0 and e.contact_to_vibration.count == 0


def _pong(p, responder, seq, t0, theta, *, note=True):
    t0, t1, t2, t3 = exchange(t0, theta, up=100 * US, hold=50 * US, down=100 * US)
    if note:
        p.sent(seq, t0)
    return p.on_pong(wire.Header(1, wire.MsgType.PONG, responder, seq, t2), wire.PongMsg(7, seq, t0, t1), t3), t3


def test_only_pongs_answering_our_own_pings_count_and_each_only_once():
    p = latency.Pinger(source=7)
    assert _pong(p, 40, 1, 1_000_000, 5_000_000, note=False)[0] is None  # we never sent ping 1
    assert _pong(p, 40, 2, 2_000_000, 5_000_000)[0] == 200 * US
    t0, t1, t2, t3 = exchange(2_000_000, 5_000_000, up=100 * US, hold=50 * US, down=100 * US)
    assert p.on_pong(wire.Header(1, wire.MsgType.PONG, 40, 9, t2), wire.PongMsg(7, 2, t0, t1), t3) is None  # replay
    p.sent(3, 3_000_000)
    forged = wire.PongMsg(7, 3, 3_000_000 - 50_000_000, 0)  # our seq, but not that ping's send time
    assert p.on_pong(wire.Header(1, wire.MsgType.PONG, 40, 10, 10), forged, 3_100_000) is None
    # the replay is a second answer to ping 2 from responder 40: counted, and that exchange is discarded
    assert p.unsolicited == 2 and p.duplicate == 1 and p.pongs == 1 and p.offset_for(40, 3_100_000) is None


def test_offsets_are_kept_per_responder_and_the_peer_chooses_which_one_applies():
    p = latency.Pinger(source=7)
    _pong(p, 40, 1, 1_000_000, 5_000_000)  # master A: 5 ms ahead
    _pong(p, 41, 2, 2_000_000, -9_000_000)  # master B on another PC: 9 ms behind
    assert p.offset_for(40, 3_000_000) == 5_000_000 and p.offset_for(41, 3_000_000) == -9_000_000
    p.set_peer(40)
    assert p.sync.offset_ns == 5_000_000 and p.peer_offset(3_000_000) == 5_000_000  # B's pong did not move A's
    assert p.offset_for(99, 3_000_000) is None


def test_an_offset_expires_when_its_responder_stops_answering():
    p = latency.Pinger(source=7)
    _, t3 = _pong(p, 40, 1, 1_000_000, 5_000_000)
    p.set_peer(40)
    assert p.peer_offset(t3 + latency.OFFSET_MAX_AGE_NS) == 5_000_000
    assert p.peer_offset(t3 + latency.OFFSET_MAX_AGE_NS + 1) is None and p.expired == 1
    assert p.offset_for(40, t3 + latency.OFFSET_MAX_AGE_NS + 2) is None and p.expired == 1  # counted once


# --- one clock (clock_domain): two polling loops bias the symmetric estimate by the difference of their waits ----


def polled_exchange(t0: int, wait_f: int, wait_m: int, transport: int = 100 * US, hold: int = 20 * US):
    """One host (θ = 0): the ping waits ``wait_f`` in the responder's ring for its next tick, the pong
    ``wait_m`` in the pinger's (t1 and t3 are when the loops take them, not when they arrive)."""
    t1 = t0 + transport + wait_f
    t2 = t1 + hold
    t3 = t2 + transport + wait_m
    return t0, t1, t2, t3


def test_two_polling_loops_on_one_clock_bias_the_estimate_and_a_shared_domain_removes_it():
    # the follower takes a ping 0.2 ms after it arrives, the master its pong 0.6 ms after: 1 ms loops
    plain, shared = latency.ClockSync(), latency.ClockSync()
    for i in range(10):
        ex = polled_exchange(i * 100_000_000, wait_f=200 * US, wait_m=600 * US)
        plain.add(*ex)
        shared.add(*ex, shared=True)
    # the symmetric estimate splits the waits: θ = (0.2 − 0.6) / 2 ms, so forward reads (0.3 + 0.7) / 2 ms
    assert plain.offset_ns == -200 * US and not plain.shared
    t0, t1, _, _ = polled_exchange(0, wait_f=200 * US, wait_m=600 * US)
    assert t1 - t0 - plain.offset_ns == 500 * US
    # one clock: θ = 0 exactly, and forward is the true 0.1 ms transport + 0.2 ms wait
    assert shared.offset_ns == 0 and shared.shared
    assert t1 - t0 - shared.offset_ns == 300 * US
    assert abs(plain.offset_ns) <= plain.error_bound_ns()  # the genuine estimate's bound contains 0


def test_a_shared_claim_outside_the_estimates_bound_is_not_taken():
    # a remote peer 5 ms ahead whose (forged) pongs name our clock domain: 0 is not within δ/2 of the estimate
    sync = latency.ClockSync()
    for i in range(5):
        sync.add(*exchange(i * 1_000_000, theta=5_000_000, up=100 * US, hold=0, down=100 * US), shared=True)
    assert sync.offset_ns == 5_000_000 and not sync.shared


def test_the_pinger_takes_a_shared_clock_only_from_a_pong_naming_its_own_nonzero_domain():
    def run(own: int, named: int) -> latency.Pinger:
        p = latency.Pinger(source=11, clock_domain=own)
        for i in range(5):
            t0, t1, t2, t3 = polled_exchange(i * 100_000_000, wait_f=200 * US, wait_m=600 * US)
            p.sent(i + 1, t0)
            ping = wire.Header(1, wire.MsgType.PING, 11, i + 1, t0)
            pong = latency.respond(ping, recv_ns=t1, clock_domain=named)
            assert pong.clock_domain == named
            assert p.on_pong(wire.Header(1, wire.MsgType.PONG, 99, i + 1, t2), pong, t3) is not None
        return p

    assert run(own=0xABCD, named=0xABCD).sync.shared
    assert run(own=0xABCD, named=0xABCD).forward.snapshot().p50 == pytest.approx(300 * US, rel=0.02)
    assert not run(own=0xABCD, named=0x1234).sync.shared  # another host
    assert not run(own=0, named=0).sync.shared  # unknown on both sides never matches
    assert run(own=0xABCD, named=0x1234).forward.snapshot().p50 == pytest.approx(500 * US, rel=0.02)


def test_the_clock_domain_is_the_boot_and_the_time_namespace():
    from teleimpedance.runtime.transport.clock_domain import clock_domain, domain_of

    boot = "0b1e6a0c-1111-4b44-9a55-2d3a4e5f6a7b\n"
    ns = "monotonic           0         0\nboottime            0         0\n"
    assert domain_of(boot, ns) == domain_of(boot.strip(), " ".join(ns.split())) != 0
    assert domain_of(boot, ns) != domain_of(boot.replace("1111", "2222"), ns)  # another boot
    assert domain_of(boot, ns) != domain_of(boot, ns.replace("monotonic           0", "monotonic  3600"))
    assert domain_of(None, ns) == 0 and domain_of("  \n", None) == 0  # unknown
    assert clock_domain() == clock_domain() and 0 <= clock_domain() < 2**32


def test_a_state_source_that_never_answered_a_ping_does_not_become_the_peer():
    # the master follows the source of the follower's states; a forger's state must not switch its offset away
    p = latency.Pinger(source=11)
    t0, t1, t2, t3 = exchange(1_000_000, theta=2_000_000, up=100 * US, hold=0, down=100 * US)
    p.sent(1, t0)
    assert p.on_pong(wire.Header(1, wire.MsgType.PONG, 99, 1, t2), wire.PongMsg(11, 1, t0, t1), t3) is not None
    assert p.adopt_peer(99, t3) and p.peer == 99 and p.peer_offset(t3) == 2_000_000
    assert not p.adopt_peer(54321, t3)  # never answered a ping: refused
    assert p.peer == 99 and p.peer_offset(t3) == 2_000_000  # the offset the age checks use is still known
    p.set_peer(54321)  # what the master did before: the offset became unknown, suspending every age check
    assert p.peer_offset(t3) is None
