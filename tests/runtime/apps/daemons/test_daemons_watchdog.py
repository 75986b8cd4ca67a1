"""Follower and master as processes on loopback: SIGKILL the master → the follower goes safe on the first tick
past the timeout (``stale``), or at once when the master's liveliness token goes (``master_gone``); a
restarted master resumes control.

Both bounds are checked on the follower's own tick times (its mode event carries the trip tick, the tick
before it and the time of the newest command), not on how late a loaded machine woke the loop: the exact
tick arithmetic is the logic under test; the wake-up lateness is the machine's."""

from __future__ import annotations

import textwrap

import pytest

from teleimpedance.runtime.apps.daemons.process import DaemonProcess
from tests.conftest import free_port
from tests.runtime.apps.daemons.conftest import is_mode

MS = 1_000_000
# The master-gone variant: a timeout long enough that the liveliness token's disappearance (a killed process's
# TCP link closes at once) wins the race on any machine; the stale variant keeps the default 20 ms.
GONE_TIMEOUT_MS = 1000.0  # the largest timeout a rig file may set


def write_rig(tmp_path, *, master_gone: bool) -> str:
    fport, mport = free_port(), free_port()
    path = tmp_path / "rig.toml"
    timeout = f"command_timeout_ms = {GONE_TIMEOUT_MS}" if master_gone else ""
    path.write_text(
        textwrap.dedent(f"""
        [rig]
        name = "wd{fport}"
        [scheduler]
        status_hz = 5.0
        [follower]
        listen = ["tcp/127.0.0.1:{fport}"]
        safe_on_master_gone = {"true" if master_gone else "false"}
        {timeout}
        [master]
        listen = ["tcp/127.0.0.1:{mport}"]
        connect = ["tcp/127.0.0.1:{fport}"]
        [devices.hand]
        kind = "hand"
        driver = "memory"
        [devices.glove]
        kind = "glove"
        driver = "memory"
    """)
    )
    return str(path)


def master_left(e) -> bool:
    return e.get("event") == "presence" and e["role"] == "master" and not e["present"]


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
            gone = follower.wait_for(master_left, timeout=10, start=n)  # reported either way
        finally:
            master.kill()
        timeout, last = safe["timeout_ns"], safe["last_command_ns"]
        if master_gone:
            assert timeout == GONE_TIMEOUT_MS * MS
            # the token's disappearance made it safe, in the tick that took it (the presence event comes first)
            assert safe["reason"] == "master_gone"
            assert gone["t_ns"] == safe["t_ns"] and follower.events.index(gone) < follower.events.index(safe)
            assert safe["t_ns"] - last <= timeout
        else:
            assert timeout == 20 * MS  # 4 periods of the 200 Hz command stream
            assert safe["reason"] == "stale"
            # the first tick past the timeout: the tick before it was within it
            assert safe["previous_tick_ns"] - last <= timeout < safe["t_ns"] - last, safe
            # the token went too and is reported, but does not make the follower safe here (nor change its reason)
            # (a status from between the token's loss and the trip may still say active: look after the trip)
            status = follower.wait_for(
                lambda e: e.get("event") == "status" and not e["master_present"],
                timeout=10,
                start=follower.events.index(safe) + 1,
            )
            assert status["mode"] == "safe" and status["reason"] == "stale"

        # A new master process (new source id, seq from 1) takes over once the old one timed out.
        n = len(follower.events)
        with DaemonProcess("master", rig) as master2:
            resumed = follower.wait_for(is_mode("active"), timeout=30, start=n)
            assert resumed["command_source"] != active["command_source"]
            status = follower.wait_for(
                lambda e: e.get("event") == "status" and e["mode"] == "active" and e["commands"]["sources"] == 2,
                timeout=10,
                start=n,
            )
            assert status["watchdog"]["resumes"] == 2
            master2.wait_for(lambda e: e.get("event") == "status" and e["follower_mode"] == "active", timeout=10)
    assert follower.proc.returncode == 0
    summary = follower.summary
    assert summary is not None and summary["mode"] == "safe" and summary["reason"] == "stopping"
    # two trips: the kill, then master2 leaving or the follower's own stop (whichever came first while active)
    assert summary["watchdog"]["trips"] == 2
