"""RT setup: every step reported, applied or not, and what is reported matches what the OS says afterwards.

Each case runs in a child process so SCHED_FIFO, affinity and locked memory never leak into the test run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from teleimpedance.runtime.apps.config import parse_rig
from teleimpedance.runtime.apps.loop_setup import build_scheduler
from teleimpedance.runtime.rt import apply_rt, skipped_rt

STEPS = ["CPU affinity", "mlockall", "timer slack", "SCHED_FIFO", "GC in loop"]
DAEMON_STEPS = [*STEPS, "CPU latency", "zenoh threads"]

CHILD = r"""
import ctypes, json, os, sys
from teleimpedance.runtime.rt import apply_rt, PR_GET_TIMERSLACK
kw = json.loads(sys.argv[1])
steps = apply_rt(**kw)
libc = ctypes.CDLL(None)
status = open("/proc/self/status").read()
locked = [l for l in status.splitlines() if l.startswith("VmLck")][0].split()[1]
print(json.dumps({"steps": {s.name: [s.applied, s.detail, s.knob] for s in steps},
                  "policy": os.sched_getscheduler(0), "priority": os.sched_getparam(0).sched_priority,
                  "affinity": sorted(os.sched_getaffinity(0)), "slack": libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0),
                  "locked_kb": int(locked)}))
"""


def run_child(**kw) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(kw)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_nothing_requested_reports_every_step_not_applied_with_its_knob():
    r = run_child(gc="normal")
    assert list(r["steps"]) == STEPS
    for _name, (applied, _detail, knob) in r["steps"].items():
        assert not applied and knob.startswith("[rt]")
    assert r["policy"] == os.SCHED_OTHER and r["locked_kb"] == 0


def test_requested_steps_are_applied_or_say_why_and_the_os_agrees():
    cpu = min(os.sched_getaffinity(0))
    r = run_child(sched_fifo_priority=10, cpu_affinity=[cpu], mlockall=True, timer_slack_ns=1, gc="slack")
    s = r["steps"]
    assert s["CPU affinity"][0] and r["affinity"] == [cpu]
    # PR_SET_TIMERSLACK needs no privilege; recent kernels report 0 slack once the thread is SCHED_FIFO
    assert s["timer slack"][0] and r["slack"] in ((0, 1) if s["SCHED_FIFO"][0] else (1,))
    if s["SCHED_FIFO"][0]:
        # SCHED_RESET_ON_FORK: a thread the loop thread starts later begins as SCHED_OTHER (zenoh's lazy runtimes)
        assert r["policy"] == os.SCHED_FIFO | os.SCHED_RESET_ON_FORK and r["priority"] == 10
    else:
        assert r["policy"] == os.SCHED_OTHER and "CAP_SYS_NICE" in s["SCHED_FIFO"][1]
    if s["mlockall"][0]:
        assert r["locked_kb"] > 0
    else:
        assert r["locked_kb"] == 0 and "RLIMIT_MEMLOCK" in s["mlockall"][1]
    assert s["GC in loop"][0] and "slack" in s["GC in loop"][1]


def test_refused_affinity_names_the_cpus():
    r = run_child(cpu_affinity=[4096])
    applied, detail, knob = r["steps"]["CPU affinity"]
    assert not applied and "4096" in detail and knob == '[rt] cpu_affinity = [N, ...] | "auto"'


def test_no_rt_and_the_virtual_clock_still_report_every_step():
    steps = skipped_rt("RT setup skipped (--no-rt)", gc="disabled")
    assert [s.name for s in steps] == DAEMON_STEPS
    assert all(not s.applied and "--no-rt" in s.detail for s in steps if s.name != "GC in loop")
    assert steps[4].applied and "never collected" in steps[4].detail
    rig = parse_rig({"rig": {"name": "v"}, "scheduler": {"clock": "virtual"}, "rt": {"sched_fifo_priority": 50}})
    _, setup = build_scheduler(rig, role="follower")
    assert [s.name for s in setup.steps] == DAEMON_STEPS
    assert all("virtual clock" in s.detail for s in setup.steps if s.name != "GC in loop")
    assert setup.steps[3].knob == "[rt.follower] sched_fifo_priority = 1..99"
    real = parse_rig({"rig": {"name": "r"}})
    _, setup = build_scheduler(real, apply_rt_setup=False)
    assert [s.name for s in setup.steps] == DAEMON_STEPS and "--no-rt" in setup.steps[3].detail
    assert apply_rt(gc="normal")[4].line().endswith('(enable: [rt] gc = "slack" | "disabled")')


def test_a_skipped_setup_reports_the_reason_it_was_given():
    real = parse_rig({"rig": {"name": "r"}, "rt": {"mlockall": True}})
    _, setup = build_scheduler(real, role="follower", apply_rt_setup=False, skip_reason="RT setup skipped: --viewer")
    mlock = next(s for s in setup.steps if s.name == "mlockall")
    assert not mlock.applied and mlock.detail == "RT setup skipped: --viewer"
    assert mlock.knob == "[rt.follower] mlockall = true"
