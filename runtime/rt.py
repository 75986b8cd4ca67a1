"""Real-time setup of the calling thread/process, every step reported as applied or not, with the reason.

Steps (each configured in the rig file's ``[rt]`` table; see docs/config.md):
- ``sched_fifo_priority`` (1..99; 0 = leave the policy alone): ``SCHED_FIFO`` for the calling thread.
- ``cpu_affinity`` (list of CPUs; empty = leave alone): pin the process.
- ``mlockall`` (bool): lock current and future pages (``MCL_CURRENT | MCL_FUTURE``) so no page fault stalls
  the loop.
- ``timer_slack_ns`` (>= 1; 0 = leave alone): ``prctl(PR_SET_TIMERSLACK)``; the default 50 µs slack otherwise
  adds up to 50 µs to every wake-up of a non-RT thread.
- GC policy (applied by the scheduler, reported here): ``gc.freeze()`` + GC disabled in the loop, collecting
  the generation that is due only in slack time (``slack``), never (``disabled``) or as usual (``normal``).
- ``cpu_latency_us`` (0..1000; -1 = no request): :class:`CpuLatencyRequest` writes the value as a binary s32 to
  ``/dev/cpu_dma_latency`` and keeps the descriptor open; the kernel's PM QoS keeps every CPU out of idle
  states slower to leave than that for as long as the descriptor stays open, and drops the request when it is
  closed (:meth:`RtSetup.close`, or the process exits).
- ``zenoh_fifo_priority`` (:class:`ThreadPriorities`): ``SCHED_FIFO`` at a lower priority for the threads of
  this process whose names match a pattern (zenoh's runtime threads), set again whenever the thread count changes
  (zenoh starts its rx/tx threads when the first peer connects).

The loop thread's policy is set with ``SCHED_RESET_ON_FORK``: a thread it starts later (zenoh creates runtimes
lazily, from whichever thread first needs one) begins as ``SCHED_OTHER``, never at the loop's priority.

What must hold: nothing is silently skipped. :func:`apply_rt` returns one :class:`RtStep` per step with
``applied``, a ``detail`` that says why not, and the ``knob`` (setting) that enables it; ``table`` names the
rig-file table the knobs live in (``rt.follower``, ``rt.master``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import re
import struct
import threading
from dataclasses import asdict, dataclass, field
from typing import Any

from .scheduler import GcPolicy

PR_SET_TIMERSLACK = 29
PR_GET_TIMERSLACK = 30
MCL_CURRENT = 1
MCL_FUTURE = 2


@dataclass(frozen=True)
class RtStep:
    name: str
    applied: bool
    detail: str
    knob: str

    def line(self) -> str:
        mark = "applied" if self.applied else "not applied"
        return f"{self.name}: {mark} — {self.detail}" + ("" if self.applied else f" (enable: {self.knob})")


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def _fifo(priority: int, table: str = "rt") -> RtStep:
    knob = f"[{table}] sched_fifo_priority = 1..99"
    if priority <= 0:
        return RtStep("SCHED_FIFO", False, "not requested", knob)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
    except PermissionError:
        return RtStep(
            "SCHED_FIFO",
            False,
            f"priority {priority} refused: needs CAP_SYS_NICE or an RLIMIT_RTPRIO >= {priority} "
            "(systemd LimitRTPRIO, /etc/security/limits.conf rtprio)",
            knob,
        )
    except (OSError, AttributeError) as exc:
        return RtStep("SCHED_FIFO", False, f"priority {priority} failed: {exc}", knob)
    return RtStep("SCHED_FIFO", True, f"priority {priority}; {rt_throttling()}", knob)


def rt_throttling(path: str = "/proc/sys/kernel/sched_rt_runtime_us") -> str:
    """The kernel's RT throttling, which keeps a runaway SCHED_FIFO loop from taking a CPU whole (we never
    change it; a machine with it off is named in the report)."""
    try:
        with open(path) as fh:
            runtime_us = int(fh.read())
    except (OSError, ValueError):
        return "RT throttling unknown"
    if runtime_us < 0:
        return "RT throttling OFF (kernel.sched_rt_runtime_us = -1): a runaway loop would keep its CPU"
    return f"RT throttling on ({runtime_us} µs of FIFO time per second)"


def _affinity(cpus: list[int], table: str = "rt") -> RtStep:
    knob = f'[{table}] cpu_affinity = [N, ...] | "auto"'
    if not cpus:
        return RtStep("CPU affinity", False, f"not requested (may run on CPUs {sorted(os.sched_getaffinity(0))})", knob)
    try:
        os.sched_setaffinity(0, cpus)
    except OSError as exc:
        return RtStep("CPU affinity", False, f"CPUs {cpus} refused: {exc}", knob)
    return RtStep("CPU affinity", True, f"CPUs {sorted(os.sched_getaffinity(0))}", knob)


def _mlockall(enabled: bool, table: str = "rt") -> RtStep:
    knob = f"[{table}] mlockall = true"
    if not enabled:
        return RtStep("mlockall", False, "not requested", knob)
    libc = _libc()
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        return RtStep(
            "mlockall",
            False,
            f"refused ({os.strerror(err)}): needs CAP_IPC_LOCK or RLIMIT_MEMLOCK = unlimited "
            "(systemd LimitMEMLOCK=infinity)",
            knob,
        )
    return RtStep("mlockall", True, "current and future pages locked", knob)


def _timer_slack(ns: int, table: str = "rt") -> RtStep:
    knob = f"[{table}] timer_slack_ns = 1"
    libc = _libc()
    if ns <= 0:
        current = libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
        return RtStep("timer slack", False, f"not requested (current {current} ns)", knob)
    if libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) != 0:
        return RtStep("timer slack", False, f"prctl refused: {os.strerror(ctypes.get_errno())}", knob)
    return RtStep("timer slack", True, f"{libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)} ns", knob)


def gc_step(policy: GcPolicy, table: str = "rt") -> RtStep:
    knob = f'[{table}] gc = "slack" | "disabled"'
    if policy == "normal":
        return RtStep("GC in loop", False, "normal: the collector may run inside a tick", knob)
    what = "the due generation collected only in slack time" if policy == "slack" else "never collected during the run"
    return RtStep("GC in loop", True, f"gc.freeze() + disabled in the loop, {what}", knob)


def apply_rt(
    *,
    sched_fifo_priority: int = 0,
    cpu_affinity: list[int] | None = None,
    mlockall: bool = False,
    timer_slack_ns: int = 0,
    gc: GcPolicy = "slack",
    table: str = "rt",
) -> list[RtStep]:
    """Apply each requested step to the calling thread (affinity, timer slack, policy) or process (mlockall);
    report every step. ``table`` names where the knobs are in the rig file."""
    return [
        _affinity(list(cpu_affinity or []), table),
        _mlockall(mlockall, table),
        _timer_slack(timer_slack_ns, table),
        _fifo(sched_fifo_priority, table),
        gc_step(gc, table),
    ]


#: The steps :func:`skipped_rt` reports, by name, with the knob of each (``{t}`` is the rig-file table).
SKIPPABLE = {
    "CPU affinity": '[{t}] cpu_affinity = [N, ...] | "auto"',
    "mlockall": "[{t}] mlockall = true",
    "timer slack": "[{t}] timer_slack_ns = 1",
    "SCHED_FIFO": "[{t}] sched_fifo_priority = 1..99",
    "CPU latency": "[{t}] cpu_latency_us = 0..1000",
    "zenoh threads": "[{t}] zenoh_fifo_priority = 1..98",
}


def skipped_rt(reason: str, *, gc: GcPolicy = "slack", table: str = "rt", **_requested: object) -> list[RtStep]:
    """The report when RT setup is not attempted at all (``--no-rt``, a virtual clock): every step, not applied,
    with ``reason``. The GC policy is still the scheduler's, so it is reported as configured."""
    steps = [RtStep(name, False, reason, knob.format(t=table)) for name, knob in SKIPPABLE.items()]
    return [*steps[:4], gc_step(gc, table), *steps[4:]]


CPU_DMA_LATENCY = "/dev/cpu_dma_latency"


class CpuLatencyRequest:
    """A PM QoS CPU latency request held open: ``/dev/cpu_dma_latency`` written with ``us`` as a native s32.

    What must hold: the descriptor stays open from :meth:`open` to :meth:`close` (the kernel keeps the request
    exactly that long); :meth:`close` is idempotent; a refusal is an :class:`RtStep` saying why, never an
    exception. ``path`` exists for tests (a FIFO or a file stands in for the device node)."""

    def __init__(self, us: int, *, table: str = "rt", path: str = CPU_DMA_LATENCY) -> None:
        self.us, self.table, self.path = us, table, path
        self.fd: int | None = None

    def open(self) -> RtStep:
        knob = f"[{self.table}] cpu_latency_us = 0..1000"
        if self.us < 0:
            return RtStep("CPU latency", False, "not requested (deep idle states allowed)", knob)
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CLOEXEC)
        except PermissionError:
            return RtStep(
                "CPU latency",
                False,
                f"{self.path} refused: it is root's (mode 0600); run the daemon as root, or give its user write "
                'access (a udev rule: KERNEL=="cpu_dma_latency", GROUP="realtime", MODE="0660")',
                knob,
            )
        except OSError as exc:
            return RtStep("CPU latency", False, f"{self.path} cannot be opened: {exc.strerror or exc}", knob)
        try:
            os.write(fd, struct.pack("=i", self.us))
        except OSError as exc:
            os.close(fd)
            return RtStep("CPU latency", False, f"writing {self.us} to {self.path} failed: {exc.strerror}", knob)
        self.fd = fd
        return RtStep("CPU latency", True, f"{self.us} µs requested, held while the daemon runs", knob)

    def close(self) -> None:
        fd, self.fd = self.fd, None
        if fd is not None:
            os.close(fd)


def _thread_names() -> dict[int, str]:
    names = {}
    for entry in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{entry}/comm") as fh:
                names[int(entry)] = fh.read().strip()
        except OSError:  # the thread ended meanwhile
            continue
    return names


class ThreadPriorities:
    """Keep this process's threads whose name matches ``pattern`` at ``SCHED_FIFO`` ``priority`` on ``cpus``.

    What must hold: :meth:`apply` sets every matching thread not yet set and reports one :class:`RtStep` naming
    how many threads were set (and each refusal's reason); :meth:`step` (a slow task in the loop) rescans only
    when the process's thread count changed, so a thread zenoh starts later (its rx/tx runtimes, when a peer
    connects) is caught within one run of the task. The calling thread is never touched. ``priority`` 0
    reports "not requested" and sets nothing."""

    def __init__(
        self, pattern: str, priority: int, *, cpus: set[int] | None = None, table: str = "rt", what: str = "threads"
    ) -> None:
        self.pattern = re.compile(pattern)
        self.priority, self.cpus, self.table, self.what = priority, cpus, table, what
        self.set_tids: dict[int, str] = {}
        self.refused: dict[int, str] = {}
        self._count = -1
        self.rescans = 0

    @property
    def knob(self) -> str:
        return f"[{self.table}] zenoh_fifo_priority = 1..98"

    def _set(self, tid: int) -> str | None:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(self.priority))
        except PermissionError:
            return (
                f"priority {self.priority} refused: needs CAP_SYS_NICE or an RLIMIT_RTPRIO >= {self.priority} "
                "(systemd LimitRTPRIO, /etc/security/limits.conf rtprio)"
            )
        except OSError as exc:
            return f"failed: {exc.strerror or exc}"
        if self.cpus:
            try:
                os.sched_setaffinity(tid, self.cpus)
            except OSError as exc:
                return f"CPUs {sorted(self.cpus)} refused: {exc.strerror or exc}"
        return None

    def apply(self) -> RtStep:
        if self.priority <= 0:
            return RtStep(self.name, False, "not requested (they keep the default policy)", self.knob)
        self.rescans += 1
        me = threading.get_native_id()
        for tid, name in _thread_names().items():
            if tid == me or tid in self.set_tids or tid in self.refused or not self.pattern.fullmatch(name):
                continue
            problem = self._set(tid)
            if problem is None:
                self.set_tids[tid] = name
            else:
                self.refused[tid] = f"{name}: {problem}"
        self._count = len(os.listdir("/proc/self/task"))
        return self.report()

    def report(self) -> RtStep:
        if self.priority <= 0:
            return RtStep(self.name, False, "not requested (they keep the default policy)", self.knob)
        if self.refused:
            first = next(iter(self.refused.values()))
            return RtStep(
                self.name,
                False,
                f"{len(self.refused)} {self.what} not set ({first}); {len(self.set_tids)} set",
                self.knob,
            )
        if not self.set_tids:
            return RtStep(self.name, False, f"no {self.what} found (pattern {self.pattern.pattern})", self.knob)
        names = ", ".join(sorted(set(self.set_tids.values())))
        where = f" on CPUs {sorted(self.cpus)}" if self.cpus else ""
        return RtStep(
            self.name,
            True,
            f"{len(self.set_tids)} {self.what} at SCHED_FIFO {self.priority}{where} ({names})",
            self.knob,
        )

    @property
    def name(self) -> str:
        return "zenoh threads"

    def step(self, now_ns: int, period_s: float) -> None:
        if self.priority > 0 and len(os.listdir("/proc/self/task")) != self._count:
            self.apply()


@dataclass
class RtSetup:
    """What a daemon's RT setup did (``steps``) and what it holds until :meth:`close` (the CPU latency request)."""

    steps: list[RtStep]
    latency: CpuLatencyRequest | None = None
    threads: ThreadPriorities | None = field(default=None)

    def lines(self) -> list[str]:
        steps = list(self.steps)
        if self.threads is not None:  # its figure may have grown since the setup (threads started later)
            steps = [self.threads.report() if s.name == self.threads.name else s for s in steps]
        return [s.line() for s in steps]

    def close(self) -> None:
        if self.latency is not None:
            self.latency.close()


def reset_scheduling() -> None:
    """Return the calling thread to SCHED_OTHER (used after a benchmark run)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass


def as_dict(steps: list[RtStep]) -> dict[str, dict[str, Any]]:
    return {s.name: asdict(s) for s in steps}
