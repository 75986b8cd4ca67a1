"""Where each daemon's loop runs: the placement policy behind ``[rt] cpu_affinity = "auto"`` (docs/rt.md).

Policy, with A the CPUs this process may run on at start (sorted):

- 1 CPU: nothing to separate; the loop is not pinned (the report says so).
- 2 CPUs: the follower's loop on A[1], the master's on A[0] (measured in issue #15: follower FIFO 80 on CPU 1,
  master FIFO 70 on CPU 0, zenoh's threads FIFO 50 on both, no overruns). Everything else (zenoh's threads,
  recorder, viewer, the OS) may run on both; a SCHED_FIFO loop preempts any SCHED_OTHER process.
- 3 or more CPUs: the follower's loop on A[-1], the master's on A[-2]; the rest, A[:-2], for everything else:
  zenoh's threads are pinned there, and so are the recorder and the viewer (:mod:`..background`).

The roles get distinct CPUs whether or not they share the machine (a two-PC rig uses the same rule: on a
4-CPU follower PC the follower's loop runs on CPU 3). What must hold: :func:`loop_cpus` returns a subset of
``available`` (one CPU, or none for a single CPU), distinct for the two roles whenever there are 2 CPUs or more,
and never one of :func:`shared_cpus` when there are 3 or more.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

LOOP_ROLES = ("follower", "master")


def available_cpus() -> list[int]:
    """The CPUs the calling thread may run on, sorted."""
    return sorted(os.sched_getaffinity(0))


def loop_cpus(role: str, available: Iterable[int]) -> list[int]:
    """The CPUs for the ``role`` daemon's loop thread under the policy."""
    if role not in LOOP_ROLES:
        raise ValueError(f"role must be one of {', '.join(LOOP_ROLES)}, got {role!r}")
    cpus = sorted(available)
    if len(cpus) < 2:
        return []
    if len(cpus) == 2:
        return [cpus[1] if role == "follower" else cpus[0]]
    return [cpus[-1] if role == "follower" else cpus[-2]]


def shared_cpus(available: Iterable[int]) -> list[int]:
    """The CPUs for everything that is not a loop (zenoh's threads, recorder, viewer): all of them with fewer
    than 3, else all but the two loop CPUs."""
    cpus = sorted(available)
    return cpus if len(cpus) < 3 else cpus[:-2]


def describe(role: str, available: Iterable[int]) -> str:
    """One line for reports: where the policy puts this role on this machine and why."""
    cpus = sorted(available)
    mine = loop_cpus(role, cpus)
    if not mine:
        return f"auto placement: {len(cpus)} CPU, the loop is not pinned"
    rest = shared_cpus(cpus)
    return f"auto placement on {len(cpus)} CPUs: the {role}'s loop on CPU {mine[0]}, the rest on CPUs {rest}"
