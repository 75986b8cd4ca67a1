"""``teleimpedance follower --viewer``: MuJoCo's own window on the simulated world.

Without a display the daemon says so and starts nothing (status 2); with one (a virtual X server, Xvfb) the
window mirrors the world while the loop runs, and the loop's share of it is one copy of ``qpos``."""

from __future__ import annotations

import os
import subprocess
import time

import numpy as np
import pytest

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.daemons.run import run_daemon
from teleimpedance.runtime.apps.launch import ChildProcess
from teleimpedance.runtime.apps.usage import UsageError
from teleimpedance.runtime.apps.viewer.mujoco_window import MujocoWindow, display_problem, sim_world
from tests.runtime.apps.viewer.browser import require_gui_tool
from tests.runtime.apps.viewer.conftest import loopback_rig


def test_no_display_is_said_before_anything_starts(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rig = loopback_rig(tmp_path)
    started = time.monotonic()
    assert main(["follower", "--rig", str(rig), "--viewer", "--duration", "5"]) == 2
    err = capsys.readouterr().err
    assert "--viewer: no display" in err and "teleimpedance view" in err and "xvfb-run" in err
    assert time.monotonic() - started < 5.0  # no device, no zenoh session, no loop (a run of 5 s would be longer)
    assert display_problem({"DISPLAY": ":0"}) is None and display_problem({"WAYLAND_DISPLAY": "wayland-0"}) is None


def test_the_viewer_is_for_a_simulated_follower_only(tmp_path):
    rig = loopback_rig(tmp_path)
    with pytest.raises(UsageError, match="the master has none"):
        run_daemon("master", str(rig), viewer=True)
    memory = tmp_path / "memory.toml"
    memory.write_text('[follower]\nlisten = []\n[devices.hand]\nkind = "hand"\ndriver = "memory"\n')
    with pytest.raises(UsageError, match="needs a simulated hand"):
        run_daemon("follower", str(memory), viewer=True)


def test_the_loops_share_is_a_copy_of_qpos():
    import mujoco

    from teleimpedance.hal_sim.world import SimWorld

    world = SimWorld("sponge")
    model, data = sim_world(type("Hand", (), {"world": world})())
    window = MujocoWindow(model, data)  # not opened: step() is all the loop ever calls
    world.data.qpos[3] = 0.7
    window.step(0, 0.04)
    world.data.qpos[3] = 0.9  # the loop goes on writing its own data
    assert window._latest[3] == 0.7 and window._latest is not world.data.qpos
    assert window.data is not world.data and window.copies == 1
    mujoco.mj_step(model, world.data)  # unaffected by the window
    assert np.all(window.data.qpos == 0)  # the window's private data is posed only by its own thread


@pytest.fixture
def xvfb():
    """A virtual X display of its own (Xvfb picks a free display number and tells it on a pipe)."""
    (xvfb,) = require_gui_tool("Xvfb")
    read, write = os.pipe()
    proc = subprocess.Popen(
        [xvfb, "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    if not number or proc.poll() is not None:
        proc.kill()
        pytest.fail(f"Xvfb did not start (status {proc.poll()})")
    yield f":{number}"
    proc.terminate()
    proc.wait(10)


@pytest.mark.timeout(120)
def test_under_a_virtual_display_the_window_mirrors_the_running_world(tmp_path, xvfb):
    rig = loopback_rig(tmp_path)
    # the window shows the follower's own world: the demo rig's physics process has none in the follower
    rig.write_text(rig.read_text().replace('physics = "process"', 'physics = "inline"'))
    kwargs = {"role": "follower", "rig_path": str(rig), "duration_s": 4.0, "json_status": True, "viewer": True}
    with ChildProcess(run_daemon, kwargs, name="follower", env={"DISPLAY": xvfb}) as child:
        rc = child.wait(90)
    summary = child.last_event(lambda e: e.get("event") == "summary")
    assert rc == 0, list(child.stderr_tail)[-10:]
    window = summary["mujoco_window"]
    assert window["copies"] >= 40  # 25 Hz for 4 s (100), less what the loop skipped on a busy machine
    assert window["syncs"] >= 10  # the window thread took the copies and redrew
    task = next(t for t in summary["timing"]["tasks"] if t["name"] == "mujoco_window")
    assert task["rate_hz"] == 25.0
