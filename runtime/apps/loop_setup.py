"""Build a scheduler from a rig file's ``[scheduler]`` and ``[rt]`` tables, applying and reporting RT setup.

What must hold: the RT setup is the ``role`` daemon's own (``[rt.<role>]`` over ``[rt]``: :meth:`RtSection.for_role
<teleimpedance.runtime.apps.config.rig.RtSection.for_role>`); ``cpu_affinity = "auto"`` resolves by the placement
policy (:mod:`.rt_placement`); zenoh's threads are set last, so call this after the zenoh session has opened. The
returned :class:`~teleimpedance.runtime.rt.RtSetup` reports every step (each one not applied, with the reason, on
a virtual clock or with ``apply_rt_setup`` false) and holds the CPU latency request until it is closed.
"""

from __future__ import annotations

from dataclasses import replace

from teleimpedance.runtime.apps.config import RigConfig
from teleimpedance.runtime.apps.config.rig import RtConfig
from teleimpedance.runtime.apps.rt_placement import LOOP_ROLES, available_cpus, describe, loop_cpus, shared_cpus
from teleimpedance.runtime.clock import RealClock, VirtualClock
from teleimpedance.runtime.rt import CpuLatencyRequest, RtSetup, RtStep, ThreadPriorities, apply_rt, skipped_rt
from teleimpedance.runtime.scheduler import Scheduler

#: zenoh-python's runtime threads: zenoh names each thread of its tokio runtimes ``<runtime>-<n>`` after the
#: runtime (app, acc, net, rx, tx: zenoh-runtime's ``ZRuntime``); seen in /proc/self/task/*/comm.
ZENOH_THREADS = r"(app|acc|net|rx|tx)-\d+"


def build_scheduler(
    rig: RigConfig,
    *,
    name: str = "loop",
    role: str | None = None,
    apply_rt_setup: bool = True,
    skip_reason: str = "RT setup skipped (--no-rt)",
) -> tuple[Scheduler, RtSetup]:
    """A scheduler per the rig file, and the ``role`` daemon's RT setup of the calling thread and its process's
    zenoh threads (``role`` None: the shared ``[rt]`` table; ``"auto"`` CPUs then pin nothing). Without
    ``apply_rt_setup`` every step is reported not applied, with ``skip_reason``."""
    sc = rig.scheduler
    rt = rig.rt.for_role(role) if role in LOOP_ROLES else rig.rt.shared()
    table = f"rt.{role}" if role in LOOP_ROLES else "rt"
    requested = rt.model_dump()
    clock: RealClock | VirtualClock
    if sc.clock == "virtual":
        clock = VirtualClock(real_exec_time=True)
        setup = RtSetup(skipped_rt("virtual clock: simulated time, no real-time setup", table=table, **requested))
    elif not apply_rt_setup:
        clock = RealClock(spin_ns=sc.spin_us * 1000)
        setup = RtSetup(skipped_rt(skip_reason, table=table, **requested))
    else:
        clock = RealClock(spin_ns=sc.spin_us * 1000)
        setup = _apply(rt, role, table)
    return Scheduler(sc.rate_hz, clock, gc_policy=rt.gc, name=name), setup


def _apply(rt: RtConfig, role: str | None, table: str) -> RtSetup:
    start = available_cpus()
    auto = rt.cpu_affinity == "auto"
    cpus = (loop_cpus(role, start) if role in LOOP_ROLES else []) if auto else list(rt.cpu_affinity)
    steps = apply_rt(
        sched_fifo_priority=rt.sched_fifo_priority,
        cpu_affinity=cpus,
        mlockall=rt.mlockall,
        timer_slack_ns=rt.timer_slack_ns,
        gc=rt.gc,
        table=table,
    )
    if auto:
        policy = describe(role, start) if role in LOOP_ROLES else "auto placement needs a daemon role"
        steps[0] = replace(steps[0], detail=f"{steps[0].detail}; {policy}")
    latency = CpuLatencyRequest(rt.cpu_latency_us, table=table)
    # zenoh's threads off the loop's CPU: those the loop thread starts later would otherwise inherit its pin
    threads = ThreadPriorities(
        ZENOH_THREADS,
        rt.zenoh_fifo_priority,
        cpus=set(shared_cpus(start) if auto else start),
        table=table,
        what="zenoh threads",
    )
    extra: list[RtStep] = [latency.open(), threads.apply()]
    return RtSetup([*steps, *extra], latency=latency, threads=threads)
