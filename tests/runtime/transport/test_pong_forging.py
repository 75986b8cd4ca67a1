"""Forged pongs cannot move the clock offset (issue #11, item 4), on synthetic timestamps.

The attack on plain TCP: an observer sees the follower's pings on ``*/ping`` and answers each one first,
under the master's source id, with stamps that put the master's clock 10 s ahead and a round trip shorter
than the real one; the master's real pong for the same ping follows. 40 such pongs in 4 s used to move the
follower's offset to 9.9996 s, so 644 real commands were judged stale. What must hold now: an offset that
disagrees with the responder's round-trip history (by more than the two exchanges' half round trips plus
200 ppm of drift) is held, not used; only a run of :data:`OFFSET_CONFIRM` mutually consistent ones replaces
the estimate; a second answer to one ping from the same responder (one of the two is forged) discards both and
is counted; forged pongs are counted.
"""

from __future__ import annotations

from teleimpedance.runtime.transport import latency, wire
from teleimpedance.runtime.transport.latency import OFFSET_CONFIRM, ClockSync, Pinger

US = 1000
MS = 1_000_000
FOLLOWER, MASTER = 7, 40
THETA = 3 * MS  # the master's clock is 3 ms ahead of the follower's


def stamps(t0: int, theta: int, up: int, hold: int, down: int) -> tuple[int, int, int, int]:
    t1 = t0 + up + theta
    t2 = t1 + hold
    return t0, t1, t2, t2 - theta + down


def answer(p: Pinger, seq: int, t: tuple[int, int, int, int], responder: int = MASTER) -> int | None:
    t0, t1, t2, t3 = t
    return p.on_pong(wire.Header(1, wire.MsgType.PONG, responder, seq, t2), wire.PongMsg(FOLLOWER, seq, t0, t1), t3)


def real(t0: int) -> tuple[int, int, int, int]:
    return stamps(t0, THETA, up=150 * US, hold=40 * US, down=150 * US)


def forged(t0: int, theta: int = THETA + 10_000 * MS) -> tuple[int, int, int, int]:
    return stamps(t0, theta, up=20 * US, hold=1 * US, down=20 * US)  # a faster round trip than the real one


def linked_pinger(pings: int = 20) -> tuple[Pinger, int]:
    """A follower's pinger after ``pings`` real exchanges at 10 Hz; returns it and the next ping's seq."""
    p = Pinger(FOLLOWER)
    p.set_peer(MASTER)
    for seq in range(1, pings + 1):
        t0 = seq * 100 * MS
        p.sent(seq, t0)
        assert answer(p, seq, real(t0)) is not None
    assert p.sync.offset_ns == THETA
    return p, pings + 1


def test_forty_forged_pongs_raced_against_the_real_ones_leave_the_offset_where_it_was():
    p, first = linked_pinger()
    for seq in range(first, first + 40):  # 4 s of pings, each answered first by the forger, then by the master
        t0 = seq * 100 * MS
        p.sent(seq, t0)
        assert answer(p, seq, forged(t0)) is None
        assert answer(p, seq, real(t0)) is None  # the second answer from "the master": both discarded
        assert abs(p.peer_offset(t0 + MS) - THETA) <= p.sync.error_bound_ns()
    assert p.inconsistent == 40 and p.duplicate == 40 and p.sync.steps == 0
    assert p.sync.offset_ns == THETA


def test_the_forger_answering_second_changes_nothing_either():
    p, first = linked_pinger()
    for seq in range(first, first + 40):
        t0 = seq * 100 * MS
        p.sent(seq, t0)
        assert answer(p, seq, real(t0)) is not None
        assert answer(p, seq, forged(t0)) is None
    assert p.duplicate == 40 and p.sync.offset_ns == THETA and p.sync.steps == 0


def test_an_offset_step_is_followed_only_after_a_run_of_confirming_exchanges():
    # a genuine step (the master's monotonic clock stopped while it was suspended): no competing answers
    p, first = linked_pinger()
    step = THETA + 2_000 * MS
    for k in range(OFFSET_CONFIRM):
        seq = first + k
        t0 = seq * 100 * MS
        p.sent(seq, t0)
        got = answer(p, seq, stamps(t0, step, up=150 * US, hold=40 * US, down=150 * US))
        if k < OFFSET_CONFIRM - 1:
            assert got is None and p.sync.offset_ns == THETA
    assert got is not None and p.sync.offset_ns == step and p.sync.steps == 1
    assert p.inconsistent == OFFSET_CONFIRM


def test_a_consistent_exchange_breaks_a_run_of_inconsistent_ones():
    p, seq = linked_pinger()
    for k in range(3 * OFFSET_CONFIRM):
        t0 = seq * 100 * MS
        p.sent(seq, t0)
        answer(p, seq, forged(t0) if k % (OFFSET_CONFIRM - 1) else real(t0))
        seq += 1
    assert p.sync.steps == 0 and p.sync.offset_ns == THETA


def test_forged_pongs_that_walk_the_offset_are_bounded_by_the_drift_allowance():
    # the real pongs are lost; the forger answers every ping with a zero round trip and the offset it wants,
    # 0.5 ms further each time: each must agree with the best exchange, so it walks only by the drift bound
    p, first = linked_pinger()
    wanted = THETA
    for seq in range(first, first + 40):
        t0 = seq * 100 * MS
        wanted += 500 * US
        p.sent(seq, t0)
        answer(p, seq, stamps(t0, wanted, up=0, hold=0, down=0))
    assert p.sync.offset_ns - THETA <= 40 * latency.OFFSET_SLACK_NS + 2 * latency.OFFSET_DRIFT * 4_000 * MS


def test_genuine_exchanges_with_jittery_delays_are_all_consistent():
    import random

    rng = random.Random(11)
    sync = ClockSync(window=64)
    for i in range(500):
        up, down = rng.randint(50, 8000) * US, rng.randint(50, 8000) * US
        sync.add(*stamps(i * 100 * MS, THETA, up, rng.randint(0, 900) * US, down))
    assert sync.inconsistent == 0 and sync.count == 500
    assert abs(sync.offset_ns - THETA) <= sync.error_bound_ns()


def test_pongs_answering_another_nodes_ping_are_counted_as_foreign():
    p, seq = linked_pinger()
    t0, t1, t2, t3 = real(seq * 100 * MS)
    header = wire.Header(1, wire.MsgType.PONG, MASTER, seq, t2)
    assert p.on_pong(header, wire.PongMsg(FOLLOWER + 1, seq, t0, t1), t3) is None
    assert p.foreign == 1 and p.sync.offset_ns == THETA
