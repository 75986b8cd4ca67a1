"""Follower and master as processes on loopback: SIGKILL the master → the follower is safe within the timeout
plus one control cycle; a restarted master resumes control."""
from __future__ import annotations

import socket
import textwrap

import pytest

from teleimpedance.runtime.daemons.process import DaemonProcess

MS = 1_000_000
CYCLE = 1 * MS  # 1 kHz loop
# The loop is on a shared 2-CPU CI machine: the tick that notices the timeout may itself wake late. We allow
# one more cycle for that wake-up lateness (the exact tick arithmetic is tested on a virtual clock in
# tests/test_transport_watchdog.py).
WAKE_SLACK = 1 * MS


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_rig(tmp_path, *, master_gone: bool) -> str:
    fport, mport = free_port(), free_port()
    path = tmp_path / "rig.toml"
    path.write_text(textwrap.dedent(f"""
        [rig]
        name = "wd{fport}"
        [scheduler]
        status_hz = 5.0
        [follower]
        listen = ["tcp/127.0.0.1:{fport}"]
        safe_on_master_gone = {"true" if master_gone else "false"}
        [master]
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = ["tcp/127.0.0.1:{fport}"]
        [devices.hand]
        kind = "hand"
        driver = "memory"
        [devices.glove]
        kind = "glove"
        driver = "memory"
    """))
    return str(path)


def is_mode(mode, reason=None):
    return lambda e: e.get("event") == "mode" and e["mode"] == mode and (reason is None or e["reason"] == reason)


@pytest.mark.parametrize("master_gone", [False, True], ids=["timeout", "liveliness"])
def test_sigkill_master_makes_follower_safe_and_restart_resumes(tmp_path, master_gone):
    rig = write_rig(tmp_path, master_gone=master_gone)
    with DaemonProcess("follower", rig) as follower:
        follower.wait_for(lambda e: e.get("event") == "started", timeout=30)
        master = DaemonProcess("master", rig).start()
        try:
            active = follower.wait_for(is_mode("active"), timeout=30)
            n = len(follower.events)
            master.kill()
            safe = follower.wait_for(is_mode("safe"), timeout=10, start=n)
        finally:
            master.kill()
        timeout = safe["timeout_ns"]
        assert timeout == 20 * MS  # 4 periods of the 200 Hz command stream
        delay = safe["t_ns"] - safe["last_command_ns"]
        assert delay <= timeout + CYCLE + WAKE_SLACK, (delay, safe)
        if master_gone:
            assert safe["reason"] in ("master_gone", "stale")
        else:
            assert safe["reason"] == "stale"
            assert delay > timeout

        # A new master process (new source id, seq from 1) takes over once the old one timed out.
        n = len(follower.events)
        with DaemonProcess("master", rig) as master2:
            resumed = follower.wait_for(is_mode("active"), timeout=30, start=n)
            assert resumed["command_source"] != active["command_source"]
            status = follower.wait_for(lambda e: e.get("event") == "status" and e["mode"] == "active"
                                       and e["commands"]["sources"] == 2, timeout=10, start=n)
            assert status["watchdog"]["resumes"] == 2
            master2.wait_for(lambda e: e.get("event") == "status" and e["follower_mode"] == "active", timeout=10)
    assert follower.proc.returncode == 0
    summary = follower.summary
    assert summary is not None and summary["mode"] == "safe" and summary["reason"] == "stopping"
    assert summary["watchdog"]["trips"] >= 1
