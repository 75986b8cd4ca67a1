"""MuJoCo's own passive viewer on a simulated follower's live world: ``teleimpedance follower --viewer``.

Where a display exists, a MuJoCo window shows the follower's world as it runs (the hand with its object, or the
arm and its table), contacts included. It is kept off the loop thread's critical path:

- :class:`MujocoWindow` is a scheduler task at :data:`WINDOW_HZ` whose step only copies ``qpos`` of the
  device's world into a slot (a few µs; ``docs/viewer.md`` has the measured cost). The loop never waits for it.
- A thread of its own takes the newest copy, poses a *private* ``MjData`` with it (``mj_forward``: the window
  reads nothing the loop writes) and syncs the window; MuJoCo renders in its own thread. The model is shared
  read-only (an object swap changes its colours and wall parameters between two frames, which is harmless).

What must hold: :func:`display_problem` says why no window can open (no ``DISPLAY``/``WAYLAND_DISPLAY``), so a
daemon asked for ``--viewer`` without a display stops before it starts anything, with a message that says what
to do; :func:`sim_world` finds the world of a simulated hand (``SimHand.world``) or arm (``SimArm``), else
``None``. :meth:`MujocoWindow.open` raises ``RuntimeError`` if the window does not open;
:meth:`MujocoWindow.close` returns once MuJoCo's render thread has stopped (a process that exits while it still
draws dies of an X error).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping

from teleimpedance.runtime.timing import TimingStat

WINDOW_HZ = 25.0


def display_problem(env: Mapping[str, str] = os.environ) -> str | None:
    """Why MuJoCo's viewer cannot open a window here, or ``None`` when a display is set."""
    if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return None
    return (
        "no display (DISPLAY and WAYLAND_DISPLAY are unset), and MuJoCo's viewer opens a window: run on a "
        "desktop or under X (`xvfb-run teleimpedance follower ... --viewer` for a virtual one), or watch the rig "
        "in a browser with `teleimpedance view`"
    )


def sim_world(device):
    """``(model, data)`` of a simulated device's MuJoCo world, or ``None`` for a device without one."""
    world = getattr(device, "world", None)
    if world is not None and getattr(world, "model", None) is not None:
        return world.model, world.data
    if getattr(device, "model", None) is not None and getattr(device, "data", None) is not None:
        return device.model, device.data
    return None


class MujocoWindow:
    """A MuJoCo passive-viewer window mirroring ``data`` (see the module docstring)."""

    name = "mujoco_window"

    def __init__(self, model, data) -> None:
        import mujoco

        self.model = model
        self.source = data
        self.data = mujoco.MjData(model)
        self.handle = None
        self.copies = 0
        self.syncs = 0
        self.sync_time = TimingStat("mujoco_window.sync")
        self._latest = None
        self._closing = False
        self._thread: threading.Thread | None = None

    def open(self) -> MujocoWindow:
        import mujoco
        import mujoco.viewer

        try:
            self.handle = mujoco.viewer.launch_passive(self.model, self.data, show_left_ui=False, show_right_ui=False)
        except Exception as exc:  # GLFW could not initialise, no GL
            raise RuntimeError(f"MuJoCo's viewer did not open: {type(exc).__name__}: {exc}") from exc
        if not self.handle.is_running():
            raise RuntimeError("MuJoCo's viewer did not open (GLFW could not create a window)")
        self.data.qpos[:] = self.source.qpos
        mujoco.mj_forward(self.model, self.data)
        self._thread = threading.Thread(target=self._run, name="mujoco window", daemon=True)
        self._thread.start()
        return self

    # the loop thread: the task's whole cost
    def step(self, now_ns: int, period_s: float) -> None:
        self._latest = self.source.qpos.copy()  # one reference swap: no lock, no wake-up of the other thread
        self.copies += 1

    def _run(self) -> None:
        import mujoco

        taken = None
        while not self._closing and self.handle is not None and self.handle.is_running():
            time.sleep(1.0 / WINDOW_HZ)  # polls: waking this thread from the loop would cost the loop a GIL hand-off
            qpos = self._latest
            if qpos is None or qpos is taken:
                continue
            taken = qpos
            t0 = time.perf_counter_ns()
            self.data.qpos[:] = qpos
            mujoco.mj_forward(self.model, self.data)
            with self.handle.lock():
                self.handle.sync()
            self.sync_time.record(time.perf_counter_ns() - t0)
            self.syncs += 1

    def running(self) -> bool:
        return self.handle is not None and self.handle.is_running()

    def close(self, timeout: float = 3.0) -> None:
        self._closing = True
        if self._thread is not None:
            self._thread.join(timeout)
        if self.handle is not None:
            self.handle.close()
            end = time.monotonic() + timeout
            while self.handle.is_running() and time.monotonic() < end:
                time.sleep(0.02)

    def summary(self) -> dict:
        s = self.sync_time.snapshot()
        return {
            "rate_hz": WINDOW_HZ,
            "copies": self.copies,
            "syncs": self.syncs,
            "sync_us_p50": s.p50 / 1e3 if s.count else None,
            "sync_us_p99": s.p99 / 1e3 if s.count else None,
        }
