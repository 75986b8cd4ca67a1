"""The recorder and viewer keep off the loops' CPUs when the machine has CPUs to spare, and say why not when not."""

from __future__ import annotations

import json
import os
import subprocess
import sys

CHILD = r"""
import json, os, sys
from teleimpedance.runtime.apps.background import keep_off_loop_cpus
cpus = json.loads(sys.argv[1])
line = keep_off_loop_cpus(cpus)
print(json.dumps({"line": line, "now": sorted(os.sched_getaffinity(0)), "policy": os.sched_getscheduler(0)}))
"""


def run(cpus) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(cpus)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_with_three_cpus_or_more_it_moves_off_the_two_loop_cpus():
    first = min(os.sched_getaffinity(0))
    # the policy on a 3-CPU machine (two of them stand-ins: the policy keeps only the first, which exists here)
    r = run([first, first + 100, first + 101])
    assert r["now"] == [first] and "left to them" in r["line"]
    assert r["policy"] == os.SCHED_OTHER


def test_with_two_cpus_it_stays_and_says_the_fifo_loops_preempt_it():
    cpus = sorted(os.sched_getaffinity(0))[:2]
    r = run(cpus)
    assert r["now"] == sorted(os.sched_getaffinity(0)) and "SCHED_FIFO loop preempts" in r["line"]
