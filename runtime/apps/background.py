"""Processes that watch the rig (recorder, viewer) run below the control loops: a raised nice value, and off the
loops' CPUs when the machine has CPUs to spare.

What must hold: :func:`lower_priority` raises the calling thread's nice value to ``nice`` (never lowers it: an
unprivileged process cannot, and a process already nicer keeps its value) and returns one line saying what holds
now. Call it first, before the process starts any thread (zenoh's, Rerun's): Linux keeps a nice value per thread
and a new thread inherits its creator's. A value outside 0..19 is a
:class:`~teleimpedance.runtime.apps.usage.UsageError`.

Why: on the demo's loopback rig the daemons run as ordinary (SCHED_OTHER) processes on 2 cores next to the
recorder and the viewer. With nice 10 against the daemons' 0 the kernel gives each daemon thread about 9× the
CPU share of a recorder or viewer thread when they compete (CFS weights 1024 : 110). On a rig with ``[rt]``
the loops run SCHED_FIFO and no SCHED_OTHER process preempts them at any nice value; the nice value then keeps
the recorder and viewer behind the daemons' own non-RT threads (zenoh's) as well.

:func:`keep_off_loop_cpus`: with 3 CPUs or more the process moves to the CPUs the placement policy leaves to
everything but the loops (:func:`~teleimpedance.runtime.apps.rt_placement.shared_cpus`); with 2 it stays on
both and says why (a SCHED_FIFO loop preempts it there at any nice value). Like the nice value, call it before
any thread starts: a thread inherits its creator's CPUs.
"""

from __future__ import annotations

import os

from teleimpedance.runtime.apps.rt_placement import available_cpus, shared_cpus
from teleimpedance.runtime.apps.usage import UsageError

BACKGROUND_NICE = 10


def lower_priority(nice: int) -> str:
    if isinstance(nice, bool) or not isinstance(nice, int) or not 0 <= nice <= 19:
        raise UsageError(f"nice must be an integer 0..19, got {nice!r}")
    current = os.getpriority(os.PRIO_PROCESS, 0)
    if nice > current:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
        return f"nice {current} → {nice}"
    return f"nice {current} (asked for {nice})"


def keep_off_loop_cpus(cpus: list[int] | None = None) -> str:
    """Move the calling thread to the CPUs the placement policy leaves free of loops; one line saying what holds.
    ``cpus``: the CPUs to apply the policy to (default: those the thread may run on now)."""
    cpus = sorted(cpus) if cpus is not None else available_cpus()
    rest = shared_cpus(cpus)
    if rest == cpus:
        return f"CPUs {cpus} (too few to keep any for the loops alone; a SCHED_FIFO loop preempts this process)"
    try:
        os.sched_setaffinity(0, rest)
    except OSError as exc:
        return f"CPUs {cpus} (moving to {rest}, off the loops' CPUs, was refused: {exc.strerror or exc})"
    return f"CPUs {rest} (the loops' CPUs {sorted(set(cpus) - set(rest))} left to them)"
