"""One forged command cannot capture the follower's sequence tracking (issue #11, item 3), on a virtual clock.

A command with the master's source id and ``seq = 2^64 − 1`` used to be accepted as a gap: the tracker's newest
seq became 2^64 − 1, every real command after it counted as reordered, the follower went safe and never
recovered, and ``gaps`` read 18446744073709551411. What must hold now: a jump beyond ``max_jump`` is not
applied and moves nothing (counted in ``jumps``); a run of :data:`RESYNC_RUN` consecutive seqs that the newest
cannot explain (behind it, or implausibly far ahead) re-bases the stream (counted in ``resyncs``), so a jump
inside the bound costs at most that many real commands and a genuine long outage is followed again.
"""

from __future__ import annotations

from teleimpedance.runtime.transport.sequence import MAX_JUMP, RESYNC_RUN, Order, SequenceTracker
from teleimpedance.runtime.transport.watchdog import CommandWatchdog
from teleimpedance.runtime.transport.wire import FollowerMode

MS = 1_000_000
TIMEOUT = 20 * MS
U64_MAX = (1 << 64) - 1
MASTER = 40


def test_one_seq_at_the_end_of_u64_is_not_taken_and_moves_nothing():
    s = SequenceTracker()
    for seq in range(1, 101):
        assert s.classify(MASTER, seq) == Order.IN_ORDER
    assert s.classify(MASTER, U64_MAX) == Order.JUMP
    assert s.newest == 100 and s.gaps == 0 and s.jumps == 1
    assert [s.classify(MASTER, seq) for seq in range(101, 111)] == [Order.IN_ORDER] * 10
    assert s.gaps == 0 and s.old == 0 and s.resyncs == 0


def test_the_largest_accepted_jump_is_max_jump_and_counts_its_gap():
    s = SequenceTracker()
    s.classify(MASTER, 1)
    assert s.classify(MASTER, 1 + MAX_JUMP) == Order.GAP and s.gaps == MAX_JUMP - 1
    assert s.classify(MASTER, 2 + 2 * MAX_JUMP) == Order.JUMP and s.gaps == MAX_JUMP - 1


def test_a_jump_inside_the_bound_costs_at_most_a_resync_run_of_real_commands():
    s = SequenceTracker()
    for seq in range(1, 51):
        s.classify(MASTER, seq)
    assert s.classify(MASTER, 50 + MAX_JUMP) == Order.GAP  # forged, plausible: taken
    real = [s.classify(MASTER, seq) for seq in range(51, 61)]
    assert real[: RESYNC_RUN - 1] == [Order.OLD] * (RESYNC_RUN - 1)
    assert real[RESYNC_RUN - 1] == Order.RESYNC and s.resyncs == 1
    assert real[RESYNC_RUN:] == [Order.IN_ORDER] * (10 - RESYNC_RUN)
    assert s.newest == 60


def test_a_genuine_outage_longer_than_the_bound_is_followed_after_a_resync_run():
    s = SequenceTracker()
    s.classify(MASTER, 1)
    start = 2 + 10 * MAX_JUMP
    got = [s.classify(MASTER, seq) for seq in range(start, start + 5)]
    assert got == [Order.JUMP] * (RESYNC_RUN - 1) + [Order.RESYNC] + [Order.IN_ORDER] * (5 - RESYNC_RUN)
    assert s.newest == start + 4 and s.gaps == 0


def test_duplicates_and_scattered_old_seqs_never_resync():
    s = SequenceTracker()
    for seq in range(1, 21):
        s.classify(MASTER, seq)
    for seq in (20, 20, 20, 5, 17, 3, 12, 12, 12):
        assert s.classify(MASTER, seq) == Order.OLD
    assert s.resyncs == 0 and s.newest == 20


def test_an_accepted_command_breaks_a_run_of_unexplained_ones():
    s = SequenceTracker()
    s.classify(MASTER, 1)
    far = 10 * MAX_JUMP
    assert s.classify(MASTER, far) == Order.JUMP
    assert s.classify(MASTER, 2) == Order.IN_ORDER
    assert s.classify(MASTER, far + 1) == Order.JUMP  # the forged run was broken by a real command
    assert s.classify(MASTER, 3) == Order.IN_ORDER
    assert s.resyncs == 0 and s.newest == 3


def offer_stream(wd: CommandWatchdog, seqs, start_ms: int, forged_at: int | None = None) -> list[bool]:
    """Commands every 5 ms (age 0) with ``seqs``; at ``forged_at`` ms a forged seq 2^64 − 1 first."""
    applied = []
    for i, seq in enumerate(seqs):
        t = (start_ms + 5 * i) * MS
        if forged_at is not None and t == forged_at * MS:
            assert wd.offer(MASTER, U64_MAX, t, 0) is False
        applied.append(wd.offer(MASTER, seq, t, 0))
        for tick in range(5):
            wd.update(t + tick * MS)
    return applied


def test_a_forged_u64_max_command_is_not_applied_and_the_follower_stays_active():
    wd = CommandWatchdog(TIMEOUT, resume_commands=3)
    applied = offer_stream(wd, range(1, 601), start_ms=0, forged_at=1000)  # 3 s of commands, forged at 1 s
    assert wd.mode == FollowerMode.ACTIVE and wd.counters.trips == 0
    assert applied[2:] == [True] * 598  # active from the third command on; every real one applied
    assert wd.seq.gaps == 0 and wd.seq.old == 0 and wd.seq.jumps == 1 and wd.seq.newest == 600


def test_a_captured_tracker_resynchronises_and_the_follower_resumes():
    # the worst a forged command inside the bound can do: taken, then the real stream is behind it
    wd = CommandWatchdog(TIMEOUT, resume_commands=3)
    offer_stream(wd, range(1, 11), start_ms=0)
    assert wd.offer(MASTER, 10 + MAX_JUMP, 50 * MS, 0) is True
    applied = offer_stream(wd, range(11, 31), start_ms=50)
    assert applied[: RESYNC_RUN - 1] == [False] * (RESYNC_RUN - 1) and all(applied[RESYNC_RUN:])
    assert wd.mode == FollowerMode.ACTIVE and wd.counters.trips == 0 and wd.seq.resyncs == 1


def test_after_a_trip_a_captured_tracker_lets_the_real_stream_resume():
    wd = CommandWatchdog(TIMEOUT, resume_commands=3)
    offer_stream(wd, range(1, 11), start_ms=0)
    wd.offer(MASTER, 10 + MAX_JUMP, 50 * MS, 0)
    for t in range(50, 120):  # the link stalls: one trip
        wd.update(t * MS)
    assert wd.mode == FollowerMode.SAFE and wd.counters.trips == 1
    applied = offer_stream(wd, range(11, 31), start_ms=120)
    assert wd.mode == FollowerMode.ACTIVE and wd.counters.resumes == 2
    assert applied.index(True) == RESYNC_RUN - 1 + 2  # the resync command starts the resume streak
