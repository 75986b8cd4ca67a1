"""The daemons spread their slow groups over the ticks (rate_groups.assign_phases): on a virtual clock, against a
real zenoh session with no peer, the ticks each slow group works on, and that the tick order is unchanged."""

from __future__ import annotations

import os
from collections import defaultdict

import pytest

from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.rate_groups import collisions, unavoidable
from teleimpedance.runtime.scheduler import Scheduler
from tests.runtime.apps.daemons.conftest import piped_daemon

TICKS = 1000


def run_and_record(role):
    """Run a daemon 1000 ticks; per slow group, the ticks it did work on."""
    daemon, transport, r, w = piped_daemon(role, json_status=True)
    sched = Scheduler(1000, VirtualClock(), gc_policy="normal", name=role)
    daemon.attach(sched)
    busy: dict[str, list[int]] = defaultdict(list)
    for e in sched._entries:
        if e.divisor > 1:
            step = e.task.step
            e.task.step = lambda now, p, step=step, name=e.task.name: (
                busy[name].append(sched.tick_index) or step(now, p)
            )
    reporter = daemon.reporter
    pieces = reporter._pieces

    def spied_pieces():
        it = pieces()
        while True:
            busy["status"].append(sched.tick_index)
            try:
                next(it)
            except StopIteration:
                return
            yield

    reporter._pieces = spied_pieces
    if role == "follower":
        snapshot = daemon.contact_feedback._snapshot
        daemon.contact_feedback._snapshot = lambda: busy["feedback"].append(sched.tick_index) or snapshot()
    order = []
    tasks = list(sched._entries)
    for e in tasks:  # the order the tasks ran in on each tick
        step = e.task.step
        e.task.step = lambda now, p, step=step, name=e.task.name: order.append((sched.tick_index, name)) or step(now, p)
    try:
        sched.run(cycles=TICKS)
    finally:
        daemon.shutdown()
        transport.close()
        os.close(r), os.close(w)
    return daemon, sched, busy, order


@pytest.mark.parametrize("role", ["follower", "master"])
def test_slow_groups_work_on_their_own_ticks_and_meet_only_where_unavoidable(role):
    daemon, _sched, busy, _order = run_and_record(role)
    names = {g.name for g in daemon.rate_groups}
    assert names == ({"state", "feedback", "ping", "status"} if role == "follower" else {"glove", "ping", "status"})
    phases = daemon.phases
    # each single-tick group works exactly on its phase's ticks
    for g in daemon.rate_groups:
        if g.span == 1:
            assert busy[g.name] == list(range(phases[g.name], TICKS, g.divisor)), g.name
    # the status job: span consecutive ticks from its phase, once every 200 ticks (5 Hz)
    status = next(g for g in daemon.rate_groups if g.name == "status")
    assert status.span == len(daemon.windows.windows) + 3
    starts = range(phases["status"], TICKS - status.span, status.divisor)
    assert busy["status"][: len(starts) * status.span] == [s + k for s in starts for k in range(status.span)]
    # ticks where two slow groups work: only the status job on one 200 Hz tick per job, the least possible
    by_tick = defaultdict(set)
    for name, ticks in busy.items():
        for k in ticks:
            by_tick[k].add(name)
    shared = {k: v for k, v in by_tick.items() if len(v) > 1}
    fast = "state" if role == "follower" else "glove"
    assert all(v == {fast, "status"} for v in shared.values()), shared
    assert len(shared) == len(starts)
    assert collisions(daemon.rate_groups, phases) == unavoidable(daemon.rate_groups) == {(fast, "status"): 1}
    # without phases the same rates would share ticks: every feedback or ping tick carries a 200 Hz group
    unphased = {g.name: 0 for g in daemon.rate_groups}
    assert sum(collisions(daemon.rate_groups, unphased).values()) > 1


@pytest.mark.parametrize("role", ["follower", "master"])
def test_phases_keep_the_order_of_the_tasks_within_each_tick(role):
    _daemon, sched, _busy, order = run_and_record(role)
    added = [t.name for t in sched.tasks]
    ticks = defaultdict(list)
    for k, name in order:
        ticks[k].append(name)
    for k, names in ticks.items():
        assert names == [n for n in added if n in names], k  # a subsequence of the order added
    if role == "follower":
        # state reads the hand's ports after hand ran this tick; feedback takes what contact_feedback wrote
        assert added[:5] == ["link", "hand", "contact_feedback", "state", "feedback"]
    else:
        assert added[:3] == ["link", "haptics", "glove"]
    assert added[-2:] == ["ping", "status"]
