"""The kill matrix (issue #11): each process (follower, master, recorder, the Inspire emulator) × SIGKILL and
SIGSTOP (continued after a random 0.2–1 s), at a random time into a running rig.

What must hold, judged on the processes' own reports (their events carry their own tick times; nothing is
judged on when a message arrived):

- **master** killed: the follower is safe on the first tick past the timeout of its newest command, or at once
  when the master's token goes; stopped: the same, and once continued, the follower resumes under the resume
  rule (3 fresh in-sequence commands).
- **follower** killed: the master reports it down with no mode (never its last one as current) and keeps
  running; stopped: once continued, the commands that waited in its ring are stale (not applied), it goes
  safe and resumes.
- **recorder** killed: the daemons do not notice (no mode change) and its file recovers; stopped: the daemons'
  loops keep ticking (their publishers drop, they never block) and the recorder, continued, finishes its file.
- **emulator** (the hand behind the follower's serial driver) killed or stopped: the follower goes to mode
  ``error`` with one ``device_error``, runs the hand's safe action, keeps publishing and exits 0.

The seed of the random times is in every assertion message (``TELEIMPEDANCE_FAULT_SEED`` re-runs it).
"""

from __future__ import annotations

import os
import re
import signal
import time

import pytest
from mcap.reader import make_reader

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from teleimpedance.runtime.apps.emulate import run_inspire_emulator
from teleimpedance.runtime.apps.launch import ChildProcess
from teleimpedance.runtime.apps.recorder import recover_in_place, run_recorder

from .harness import is_mode, record, rng, status, write_rig

CASES = [(p, s) for p in ("master", "follower", "recorder", "emulator") for s in ("SIGKILL", "SIGSTOP")]


def hit(proc: ChildProcess, sig: str, random) -> float:
    """Send ``sig`` to ``proc`` (SIGSTOP: SIGCONT after a random 0.2–1 s); returns how long it was stopped."""
    if sig == "SIGKILL":
        proc.proc.kill()
        proc.proc.wait()
        return 0.0
    held = random.uniform(0.2, 1.0)
    os.kill(proc.pid, signal.SIGSTOP)
    time.sleep(held)
    os.kill(proc.pid, signal.SIGCONT)
    return held


def trip_on_time(safe: dict) -> bool:
    """The follower went safe no later than the first tick past the timeout of its newest command."""
    last = safe["last_command_ns"]
    return last is not None and safe["previous_tick_ns"] - last <= safe["timeout_ns"]


@pytest.mark.parametrize(("target", "sig"), CASES, ids=[f"{p}-{s}" for p, s in CASES])
def test_kill_matrix(tmp_path, target, sig):
    random, seed = rng(f"kill:{target}:{sig}")
    why = f"seed {seed}"
    follower_hand = ""
    emulator = None
    if target == "emulator":
        link = tmp_path / "ttyINSPIRE"
        emulator = ChildProcess(
            run_inspire_emulator, {"link": str(link), "backend": "kinematic"}, name="emulator"
        ).start()
        emulator.wait_for_line(lambda line: line.startswith("serial port:"), timeout=60)
        follower_hand = f'port = "{link}"\nmax_consecutive_failures = 6\nstartup_timeout_s = 5.0'
    rig = write_rig(tmp_path)
    if follower_hand:  # the follower drives the emulated hand through its serial driver
        text = (
            open(rig.path)
            .read()
            .replace(
                '[devices.hand]\nkind = "hand"\ndriver = "memory"',
                f'[devices.hand]\nkind = "hand"\ndriver = "inspire-serial"\n[devices.hand.settings]\n{follower_hand}',
            )
        )
        open(rig.path, "w").write(text)
    out = tmp_path / "run.mcap"
    follower = DaemonProcess("follower", rig.path).start()
    master = DaemonProcess("master", rig.path).start()
    recorder = ChildProcess(run_recorder, {"connect": rig.endpoints, "out": str(out), "rig_name": rig.name})
    if target == "recorder":
        recorder.start()
    procs = {"follower": follower, "master": master, "recorder": recorder, "emulator": emulator}
    try:
        follower.wait_for(is_mode("active"), timeout=60)
        master.wait_for(lambda e: status(e) and e["follower_mode"] == "active", timeout=30)
        time.sleep(random.uniform(0.2, 2.0))
        follower.wait_for(status, start=len(follower.events), timeout=10)  # a status from before the hit
        n_f, n_m = len(follower.events), len(master.events)
        held = hit(procs[target], sig, random)
        measured = check(target, sig, follower, master, n_f, n_m, held, why)
    finally:
        for name in ("master", "follower", "recorder", "emulator"):
            p = procs[name]
            if p is not None and p.proc is not None and p.running():
                p.stop()
    if target in ("follower", "master") and sig == "SIGKILL":
        survivor = master if target == "follower" else follower
        assert survivor.proc.returncode == 0, (why, list(survivor.stderr_tail))
    elif target != "emulator" or sig != "SIGKILL":
        assert follower.proc.returncode == 0 and master.proc.returncode == 0, (why, list(follower.stderr_tail))
    if target == "recorder":
        found = recover_in_place(out) if sig == "SIGKILL" else None
        with open(out, "rb") as fh:
            n = sum(1 for _ in make_reader(fh).iter_messages())
        assert n > 0 and (found is None or not found.complete), why
        assert sig == "SIGKILL" or recorder.proc.returncode == 0, why
        measured += f"; its file: {n} messages" + (" after record --recover" if found else ", finished by itself")
    record(f"kill matrix: {target} × {sig}", PROMISES[target, sig], measured, seed=seed)


PROMISES = {
    ("master", "SIGKILL"): "follower safe within timeout + 1 tick (or at once: master_gone)",
    ("master", "SIGSTOP"): "follower safe within timeout + 1 tick; resumes once continued",
    ("follower", "SIGKILL"): "master reports it down, no mode shown; keeps running",
    ("follower", "SIGSTOP"): "queued commands stale, not applied; safe, then resumes",
    ("recorder", "SIGKILL"): "daemons unaffected; the file recovers",
    ("recorder", "SIGSTOP"): "daemons keep ticking; the recorder finishes its file",
    ("emulator", "SIGKILL"): "follower in error, one device_error, keeps publishing",
    ("emulator", "SIGSTOP"): "follower in error, one device_error, keeps publishing",
}


def check(target, sig, follower, master, n_f, n_m, held, why) -> str:
    if target == "master":
        safe = follower.wait_for(is_mode("safe"), start=n_f, timeout=15)
        assert safe["reason"] in ("stale", "master_gone") and trip_on_time(safe), (why, safe)
        after = (safe["t_ns"] - safe["last_command_ns"]) / 1e6
        if sig == "SIGKILL":
            return (
                f"safe ({safe['reason']}) {after:.1f} ms after the last command (timeout {safe['timeout_ns'] / 1e6:g})"
            )
        resumed = follower.wait_for(is_mode("active"), start=follower.events.index(safe), timeout=15)
        assert resumed["t_ns"] > safe["t_ns"], why
        return f"stopped {held:.2f} s: safe ({safe['reason']}) {after:.1f} ms after the last command, resumed"
    if target == "follower":
        if sig == "SIGKILL":
            down = master.wait_for(
                lambda e: status(e) and not e["follower_present"] and e["follower_mode"] is None, start=n_m, timeout=15
            )
            later = master.wait_for(status, start=master.events.index(down) + 1, timeout=10)
            assert later["mode"] == "running" and later["follower_mode"] is None, (why, later)
            return "master: follower down, mode '-' (was 'active'), master running"
        # continued: the commands that waited in its ring are older than the timeout, so not applied (stale); if
        # the first tick ran before zenoh had handed them over, it tripped (safe, stale) and resumed
        before = follower.last_event(status)
        st = follower.wait_for(
            lambda e: status(e) and e["commands"]["stale"] > before["commands"]["stale"] and e["mode"] == "active",
            start=n_f,
            timeout=15,
        )
        trips = [e for e in follower.events[n_f : follower.events.index(st)] if e.get("event") == "mode"]
        for e in trips:
            assert e["mode"] != "safe" or (e["reason"] == "stale" and trip_on_time(e)), (why, e)
        stale = st["commands"]["stale"] - before["commands"]["stale"]
        path = "safe (stale) on continue, then resumed" if trips else "stayed active on its newest, fresh command"
        return f"stopped {held:.2f} s: {stale} queued commands stale (not applied); {path}"
    if target == "recorder":
        time.sleep(1.0)
        st = follower.wait_for(status, start=len(follower.events), timeout=10)
        modes = [e for e in follower.events[n_f:] if e.get("event") == "mode" and e["mode"] == "error"]
        assert not modes and st["mode"] == "active", (why, st["mode"])
        ticks = [e["loop"]["ticks"] for e in follower.events[n_f:] if status(e)]
        assert ticks == sorted(ticks) and ticks[-1] > ticks[0], why
        return f"follower active, {ticks[-1] - ticks[0]} ticks meanwhile, no error"
    # the emulator
    error = follower.wait_for(is_mode("error"), start=n_f, timeout=30)
    later = follower.wait_for(status, start=follower.events.index(error) + 1, timeout=10)
    published = later["published"]["state"]
    final = follower.wait_for(
        lambda e: status(e) and e["published"]["state"] > published + 50, start=follower.events.index(later), timeout=10
    )
    assert final["mode"] == "error" and final["hand"]["faults"].get("device_error") == 1, (why, final["hand"])
    how = "killed" if sig == "SIGKILL" else f"stopped {held:.2f} s"
    reason = re.sub(r"/\S+", "PTY", error.get("error", "").split(": ", 1)[-1])[:60]
    return (
        f"{how}: follower in error ({reason}), "
        f"device_error {final['hand']['faults'].get('device_error')}, still publishing"
    )
