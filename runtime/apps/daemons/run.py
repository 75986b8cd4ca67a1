"""Start a daemon from a rig file: devices, zenoh session, scheduler, signals; report on every way out.

Order matters: the zenoh session is opened *before* the RT setup, so zenoh's own threads keep the default
affinity and only the loop thread gets SCHED_FIFO / the pinned CPU; then zenoh's threads get their own, lower
``zenoh_fifo_priority`` (:mod:`~teleimpedance.runtime.apps.loop_setup`), again for any thread zenoh starts later
(a 1 Hz ``rt_threads`` task that rescans when the thread count changes). The CPU latency request is held until
the loop has stopped.

Output (stdout): with ``json_status`` one JSON object per line — ``{"event": "started", ...}`` once,
``"status"`` at ``[scheduler] status_hz``, ``"mode"``/``"presence"``/``"follower_mode"`` when they change,
and ``{"event": "summary", ...}`` last (latency histograms and the scheduler's timing snapshot); the timing
table then goes to stderr. Without it, plain status lines and the timing table on stdout.
Exit status: 0 after a clean stop, 1 if a task raised or a device failed to start; a bad role or duration
and a bad rig file raise :class:`~teleimpedance.runtime.apps.usage.UsageError` (the CLI command and the child
launcher both exit 2 with its one line).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from teleimpedance.runtime.apps.config import load_rig
from teleimpedance.runtime.apps.config.rig import check_role
from teleimpedance.runtime.apps.daemons.common import (
    DaemonError,
    StatusWriter,
    _json_default,
    install_stop_signals,
    lockstep_hooks,
)
from teleimpedance.runtime.apps.daemons.supervisor import start_device
from teleimpedance.runtime.apps.daemons.table import daemon_kind
from teleimpedance.runtime.apps.loop_setup import build_scheduler
from teleimpedance.runtime.apps.report import print_timing
from teleimpedance.runtime.apps.usage import UsageError, check_seconds
from teleimpedance.runtime.rt import RtSetup
from teleimpedance.runtime.scheduler import TaskFailed
from teleimpedance.runtime.task import FunctionTask
from teleimpedance.runtime.transport.session import Transport, TransportError

ROLES = ("follower", "master")


def _check_skill_file(skill: str) -> None:
    """``--skill`` names a skill file that loads (before any device is opened: a bad one is bad usage, exit 2)."""
    from teleimpedance.tasks.skill import Skill

    if not Path(skill).is_file():
        what = "a directory" if Path(skill).is_dir() else "no such file"
        raise UsageError(f"--skill {skill}: {what}; write a skill with 'teleimpedance learn skill --out FILE'")
    try:
        Skill.load(skill)
    except ValueError as exc:  # names the file and what to do
        raise UsageError(f"--skill: {exc}") from None


def run_daemon(
    role: str,
    rig_path: str,
    *,
    duration_s: float | None = None,
    json_status: bool = False,
    no_rt: bool = False,
    skill: str | None = None,
    viewer: bool = False,
) -> int:
    """Run the ``role`` daemon of the rig file until SIGINT/SIGTERM or ``duration_s``; the exit status.

    ``skill`` (master only): a learned skill file (relative to the working directory) that replaces the rig
    file's ``[master] skill``. With ``viewer`` (a follower on a simulated device) MuJoCo's passive viewer shows its
    world (:mod:`~teleimpedance.runtime.apps.viewer.mujoco_window`); without a display that is a ``UsageError``
    before anything starts. What ``teleimpedance follower|master`` and :class:`~.process.DaemonProcess`
    (through the child launcher) both call."""
    if role not in ROLES:
        raise UsageError(f"role must be one of {', '.join(ROLES)}, got {role!r}")
    check_seconds("duration", duration_s, optional=True)
    rig = load_rig(rig_path)  # ConfigError is a UsageError
    if skill is not None:
        if role != "master" or rig.master.device != "arm":
            raise UsageError('--skill needs the master of an arm rig ([master] device = "arm")')
        _check_skill_file(skill)
        rig.master.skill = str(Path(skill).resolve())
    check_role(rig, role, rig_path)  # the file names this daemon's devices (before anything is opened)
    if viewer:
        _check_viewer(rig, role)
    base_dir = Path(rig_path).resolve().parent
    out = StatusWriter()
    section = getattr(rig, role)
    kind = daemon_kind(rig, role)
    devices = []
    try:
        for name, device_kind in kind.device_names(rig):
            devices.append(start_device(rig, name, device_kind, role))
    except DaemonError as exc:
        print(f"teleimpedance {role}: {exc}", file=sys.stderr)
        for dev in devices:
            dev.finalize()
        return 1
    try:
        transport = Transport(rig.transport, rig.rig.name, role, section, base_dir=base_dir).open()
    except (TransportError, ValueError) as exc:
        print(f"teleimpedance {role}: {exc}", file=sys.stderr)
        for dev in devices:
            dev.finalize()
        return 1
    status = 0
    daemon = scheduler = window = None
    rt_setup = RtSetup([])
    try:
        scheduler, rt_setup = build_scheduler(
            rig,
            name=role,
            role=role,
            apply_rt_setup=not (no_rt or viewer),
            skip_reason=VIEWER_NO_RT if viewer and not no_rt else "RT setup skipped (--no-rt)",
        )
        if viewer:
            window = _open_window(devices, scheduler)
        daemon = kind.build(rig, devices, transport, base_dir=base_dir, out=out, json_status=json_status)
        daemon.attach(scheduler)
        for hook in lockstep_hooks(devices):
            scheduler.add_hook(hook)
        threads = rt_setup.threads
        if threads is not None and threads.priority > 0:  # last in the tick: it never delays the device tasks
            scheduler.add_task(FunctionTask("rt_threads", threads.step), rate_hz=1)
        install_stop_signals(scheduler)
        if json_status:
            out.event(
                "started",
                role=role,
                device=section.device,
                rig=rig.rig.name,
                pid=os.getpid(),
                source=transport.source,
                listen=section.listen,
                connect=section.connect,
                rate_hz=scheduler.rate_hz,
                rt=rt_setup.lines(),
                t_ns=time.monotonic_ns(),
            )
        else:
            out.line(
                f"{role} {rig.rig.name}: listening on {', '.join(section.listen) or '-'}, connecting to "
                f"{', '.join(section.connect) or '-'}, loop {scheduler.rate_hz:g} Hz (Ctrl-C stops)"
            )
        try:
            scheduler.run(duration_s=duration_s)
        except TaskFailed as exc:
            print(f"teleimpedance {role}: {exc}", file=sys.stderr)
            status = 1
    except (DaemonError, ValueError) as exc:
        print(f"teleimpedance {role}: {exc}", file=sys.stderr)
        status = 1
    finally:
        if window is not None:
            window.close()
        if daemon is not None:
            daemon.shutdown()
            time.sleep(0.02)  # let the last state leave before the session closes
        else:
            for dev in devices:
                dev.finalize()
        transport.close()
        rt_setup.close()
    if daemon is None or scheduler is None:
        return status
    snapshot = scheduler.snapshot()
    summary = daemon.summary()
    if window is not None:
        summary["mujoco_window"] = window.summary()
    rt_lines = rt_setup.lines()
    if json_status:
        print_timing(snapshot, rt_lines, file=sys.stderr, title=f"timing: {role}")
        # off the loop now: a plain blocking write (the summary is larger than one non-blocking pipe write)
        print(
            json.dumps({"event": "summary", **summary, "timing": snapshot, "rt": rt_lines}, default=_json_default),
            flush=True,
        )
    else:
        print_timing(snapshot, rt_lines, title=f"timing: {role}")
        print(f"{role} stopped: {snapshot['stop_reason']}")
    return status


#: MuJoCo's window (GLFW, Mesa's software renderer, a render thread) crashed the follower with SIGSEGV under the
#: demo rig's RT setup, in 3 of 3 runs under Xvfb, and not without it (which step: not isolated; mlockall alone
#: is not it). The window is a development view, so a follower with it runs without the RT setup, and says so.
VIEWER_NO_RT = "RT setup skipped: --viewer (MuJoCo's window crashes the follower under it)"


def _check_viewer(rig, role: str) -> None:
    """``--viewer`` needs a follower on a simulated device and a display: a ``UsageError`` saying which is missing."""
    from teleimpedance.runtime.apps.viewer.mujoco_window import display_problem

    if role != "follower":
        raise UsageError("--viewer shows the follower's simulated world; the master has none")
    section = rig.follower
    name = getattr(section, section.device)
    device = rig.devices.get(name)
    if device is not None and device.driver != "sim":
        raise UsageError(
            f'--viewer needs a simulated {section.device} ([devices.{name}] driver = "sim"), this rig drives '
            f"{device.driver!r}; `teleimpedance view` shows any rig in a browser"
        )
    problem = display_problem()
    if problem is not None:
        raise UsageError(f"--viewer: {problem}")


def _open_window(devices, scheduler):
    """MuJoCo's viewer on the simulated device's world, as a task at about 25 Hz; ``DaemonError`` if it fails."""
    from teleimpedance.runtime.apps.viewer.mujoco_window import WINDOW_HZ, MujocoWindow, sim_world

    found = next((w for w in map(sim_world, devices) if w is not None), None)
    if found is None:
        raise DaemonError(
            "--viewer: the follower's device has no MuJoCo world to show in this process (a sim hand with "
            'physics = "process" steps it elsewhere: set physics = "inline" in its settings to watch it)'
        )
    try:
        window = MujocoWindow(*found).open()
    except RuntimeError as exc:
        raise DaemonError(f"--viewer: {exc}") from exc
    divisor = max(1, round(scheduler.rate_hz / WINDOW_HZ))
    scheduler.add_task(window, rate_hz=scheduler.rate_hz / divisor)
    return window
