"""Phases of slow rate groups: no two share a tick where the divisors allow it, the minimum where they do not."""

from __future__ import annotations

import itertools

import pytest

from teleimpedance.runtime.rate_groups import (
    RateGroup,
    assign_phases,
    collisions,
    describe,
    hyperperiod,
    occupied,
    unavoidable,
)


def test_occupied_ticks_of_a_group_with_a_span_wrap_around_the_horizon():
    assert occupied(RateGroup("s", 5, 2), 4, 10) == [0, 4, 5, 9]
    assert occupied(RateGroup("ping", 100), 7, 500) == [7, 107, 207, 307, 407]


def test_single_tick_groups_whose_divisors_allow_it_share_no_tick():
    groups = [RateGroup("state", 5), RateGroup("feedback", 10), RateGroup("ping", 100), RateGroup("status", 500)]
    phases = assign_phases(groups)
    assert phases == {"state": 0, "feedback": 2, "ping": 7, "status": 17}  # each as far from the others as it can
    assert collisions(groups, phases) == {}
    assert unavoidable(groups) == {}


def test_without_phases_the_default_rates_collide_on_a_fifth_of_the_state_ticks():
    groups = [RateGroup("state", 5), RateGroup("feedback", 10), RateGroup("ping", 100)]
    hit = collisions(groups, {"state": 0, "feedback": 0, "ping": 0})
    assert hit == {("state", "feedback"): 10, ("state", "ping"): 1, ("feedback", "ping"): 1}


def test_two_groups_of_one_divisor_fill_distinct_slots_until_none_is_left():
    groups = [RateGroup(f"g{i}", 3) for i in range(4)]
    phases = assign_phases(groups)
    assert sorted(phases.values()) == [0, 0, 1, 2]
    # four groups on three slots: one pair must share, once per cycle, and the greedy finds exactly that
    assert sum(collisions(groups, phases).values()) == 1


def test_a_status_job_spanning_seven_ticks_meets_the_200_hz_group_once_the_unavoidable_minimum():
    groups = [RateGroup("state", 5), RateGroup("feedback", 10), RateGroup("ping", 100), RateGroup("status", 500, 7)]
    phases = assign_phases(groups)
    assert collisions(groups, phases) == {("state", "status"): 1}
    assert unavoidable(groups) == {("state", "status"): 1}  # 7 consecutive ticks hold at least one multiple of 5
    assert "state+status 1" in describe(groups, phases)


def pairwise_minimum_is_the_true_minimum(groups):
    """Brute force over all phases (the first group's fixed: shifting every phase by one is a symmetry)."""
    best = min(
        sum(collisions(groups, dict(zip([g.name for g in groups], (0, *rest), strict=True))).values())
        for rest in itertools.product(*(range(g.divisor) for g in groups[1:]))
    )
    return best


@pytest.mark.parametrize(
    "divisors",
    [(2, 4, 8), (3, 6, 9), (2, 3, 5), (4, 4, 6), (5, 10, 20), (2, 2, 4, 4)],
)
def test_the_greedy_assignment_reaches_the_brute_force_minimum_on_small_cases(divisors):
    groups = [RateGroup(f"g{i}", d) for i, d in enumerate(divisors)]
    phases = assign_phases(groups)
    assert all(0 <= phases[g.name] < g.divisor for g in groups)
    assert sum(collisions(groups, phases).values()) == pairwise_minimum_is_the_true_minimum(groups)


# The slow groups of every daemon kind at the default rates of a 1 kHz rig (transport: commands and states at
# 200 Hz, feedback 100 Hz, pings 10 Hz; status 2 Hz, its job spanning one tick per window + 1, + 2 with output).
DEFAULT_GROUPS = {
    "hand follower": [("state", 5), ("feedback", 10), ("ping", 100)],
    "arm / dual-arm / skeleton follower": [("state", 5), ("ping", 100)],
    "hand / arm / myo / skeleton master": [("command", 5), ("ping", 100)],
}


@pytest.mark.parametrize("kind", list(DEFAULT_GROUPS))
@pytest.mark.parametrize("status_span", [1, 4, 7, 8, 10])
def test_the_daemons_default_groups_collide_only_where_unavoidable(kind, status_span):
    groups = [RateGroup(n, d) for n, d in DEFAULT_GROUPS[kind]] + [RateGroup("status", 500, status_span)]
    phases = assign_phases(groups)
    hit = collisions(groups, phases)
    assert hit == unavoidable(groups)  # the lower bound: no assignment does better
    # what remains is the multi-tick status job meeting the 200 Hz group (s // 5 ticks of s hold a multiple of 5
    # at least) and, once it spans 10 ticks, the 100 Hz one: once per job (2 Hz), nothing else
    fast = "state" if "state" in phases else "command"
    assert hit.pop((fast, "status"), 0) == status_span // 5
    assert hit == ({("feedback", "status"): 1} if status_span >= 10 and "feedback" in phases else {})


def test_names_must_be_unique_and_divisors_positive():
    with pytest.raises(ValueError, match="unique"):
        assign_phases([RateGroup("a", 2), RateGroup("a", 3)])
    with pytest.raises(ValueError, match="divisor"):
        RateGroup("a", 0)


def test_the_hyperperiod_is_the_least_common_multiple_capped():
    assert hyperperiod([RateGroup("a", 4), RateGroup("b", 6)]) == 12
    assert hyperperiod([RateGroup(str(p), p) for p in (997, 991, 983)]) == 200_000
