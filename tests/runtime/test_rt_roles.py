"""Per-role ``[rt]``: bounds, which table a daemon gets, the placement policy behind ``cpu_affinity = "auto"``."""

from __future__ import annotations

import pytest

from teleimpedance.runtime.apps.config import ConfigError, load_rig, parse_rig
from teleimpedance.runtime.apps.rt_placement import describe, loop_cpus, shared_cpus
from tests.conftest import REPO_ROOT


def rig(rt: dict):
    return parse_rig({"rig": {"name": "r"}, "rt": rt})


def test_a_role_table_wins_over_the_shared_table_which_wins_over_the_default():
    r = rig({"sched_fifo_priority": 60, "cpu_affinity": [0], "follower": {"sched_fifo_priority": 80}})
    f, m = r.rt.for_role("follower"), r.rt.for_role("master")
    assert (f.sched_fifo_priority, f.cpu_affinity) == (80, [0])
    assert (m.sched_fifo_priority, m.cpu_affinity) == (60, [0])
    assert f.mlockall is False and m.cpu_latency_us == -1  # the defaults
    # a role table that repeats the default value still wins over the shared table
    r = rig({"mlockall": True, "master": {"mlockall": False}})
    assert r.rt.for_role("follower").mlockall and not r.rt.for_role("master").mlockall


def test_an_old_file_with_only_rt_gives_both_daemons_the_same_setup():
    r = load_rig(REPO_ROOT / "deploy" / "follower-pc.toml")
    assert r.rt.for_role("follower") == r.rt.for_role("master") == r.rt.shared()
    old = rig({"sched_fifo_priority": 80, "cpu_affinity": [3], "mlockall": True})
    assert old.rt.for_role("master").model_dump() == old.rt.for_role("follower").model_dump()


@pytest.mark.parametrize(
    "rt, key",
    [
        ({"sched_fifo_priority": 100}, "rt.sched_fifo_priority"),
        ({"follower": {"sched_fifo_priority": -1}}, "rt.follower.sched_fifo_priority"),
        ({"cpu_affinity": [4096]}, "rt.cpu_affinity.0"),
        ({"cpu_affinity": "all"}, "rt.cpu_affinity"),
        ({"master": {"cpu_latency_us": 1001}}, "rt.master.cpu_latency_us"),
        ({"cpu_latency_us": -2}, "rt.cpu_latency_us"),
        ({"zenoh_fifo_priority": 99}, "rt.zenoh_fifo_priority"),
        ({"timer_slack_ns": -1}, "rt.timer_slack_ns"),
        ({"follower": {"hand": "x"}}, "rt.follower.hand"),
        ({"follower": {"follower": {}}}, "rt.follower.follower"),
    ],
)
def test_every_value_is_bounded_and_the_error_names_the_key(rt, key):
    with pytest.raises(ConfigError) as err:
        rig(rt)
    assert err.value.key == key


def test_the_auto_affinity_error_says_what_is_accepted():
    with pytest.raises(ConfigError, match=r"expected a list or 'auto', got 'all'"):
        rig({"cpu_affinity": "all"})


@pytest.mark.parametrize(
    "rt, key",
    [
        # zenoh's threads at or above the loop would delay the tick that runs the watchdog
        ({"sched_fifo_priority": 50, "zenoh_fifo_priority": 50}, "rt.zenoh_fifo_priority"),
        ({"zenoh_fifo_priority": 10}, "rt.zenoh_fifo_priority"),  # the loop not FIFO at all
        ({"zenoh_fifo_priority": 50, "follower": {"sched_fifo_priority": 80}}, "rt.zenoh_fifo_priority"),  # master
        ({"sched_fifo_priority": 80, "master": {"zenoh_fifo_priority": 90}}, "rt.master.zenoh_fifo_priority"),
    ],
)
def test_zenoh_threads_never_above_their_loop(rt, key):
    with pytest.raises(ConfigError, match="would preempt") as err:
        rig(rt)
    assert err.value.key == key


def test_the_demo_and_two_pc_rigs_apply_the_measured_placement():
    demo = load_rig(REPO_ROOT / "deploy" / "demo.toml")
    f, m = demo.rt.for_role("follower"), demo.rt.for_role("master")
    assert (f.sched_fifo_priority, m.sched_fifo_priority, f.zenoh_fifo_priority, m.zenoh_fifo_priority) == (
        80,
        70,
        50,
        50,
    )
    assert f.cpu_affinity == m.cpu_affinity == "auto" and f.cpu_latency_us == m.cpu_latency_us == 0
    assert f.mlockall and m.mlockall and f.gc == m.gc == "slack"
    for name, role, prio in (("follower-pc.toml", "follower", 80), ("master-pc.toml", "master", 70)):
        rt = load_rig(REPO_ROOT / "deploy" / name).rt.for_role(role)
        assert (rt.sched_fifo_priority, rt.zenoh_fifo_priority, rt.cpu_affinity, rt.cpu_latency_us) == (
            prio,
            50,
            "auto",
            0,
        )


def test_placement_on_two_cpus_is_the_measured_one():
    assert loop_cpus("follower", [0, 1]) == [1] and loop_cpus("master", [0, 1]) == [0]
    assert shared_cpus([0, 1]) == [0, 1]
    assert "CPU 1" in describe("follower", [0, 1])


@pytest.mark.parametrize("cpus", [[0, 1, 2], [0, 1, 2, 3], list(range(16)), [2, 3, 5, 7]])
def test_placement_with_more_cpus_keeps_the_loops_to_themselves(cpus):
    f, m, rest = loop_cpus("follower", cpus), loop_cpus("master", cpus), shared_cpus(cpus)
    assert f == [cpus[-1]] and m == [cpus[-2]]
    assert rest == cpus[:-2] and not set(rest) & set(f + m)


def test_placement_on_one_cpu_pins_nothing_and_a_bad_role_is_refused():
    assert loop_cpus("follower", [0]) == loop_cpus("master", [0]) == []
    assert shared_cpus([0]) == [0] and "not pinned" in describe("master", [0])
    with pytest.raises(ValueError, match="role"):
        loop_cpus("recorder", [0, 1])


def test_the_zenoh_check_covers_the_daemons_the_file_starts():
    rt = {"zenoh_fifo_priority": 50, "follower": {"sched_fifo_priority": 80}}
    hand = {"hand": {"kind": "hand", "driver": "memory"}}
    follower_only = parse_rig({"rig": {"name": "f"}, "rt": rt, "devices": hand})
    assert follower_only.rt.for_role("follower").zenoh_fifo_priority == 50
    both = {**hand, "glove": {"kind": "glove", "driver": "memory"}}
    with pytest.raises(ConfigError, match="the master's zenoh threads") as err:
        parse_rig({"rig": {"name": "b"}, "rt": rt, "devices": both})  # this one starts a master, whose loop is not FIFO
    assert err.value.key == "rt.zenoh_fifo_priority"
