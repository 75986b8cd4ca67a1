"""The MuJoCo world of a ``SimHand`` in its own process (``physics = "process"``), stepping on its own clock.

The loop process keeps the HAL side (clipping, validation, faults, stamps, noise); the physics process owns a
lockstep :class:`SimHand` (world, firmware, object sequence) and steps it every ``timestep`` of CLOCK_MONOTONIC.
They share one file in ``/dev/shm`` holding a control block and two :class:`~.exchange.Exchange` s: commands
(loop → physics) and states (physics → loop).

What must hold:
- The loop never waits on the physics: :meth:`PhysicsProcess.state` returns the newest complete state, or the
  previous one when a read is torn (counted), in a few µs. Only :meth:`PhysicsProcess.start` (it waits for the
  first state) and :meth:`PhysicsProcess.stop` / :meth:`PhysicsProcess.report` (off the loop) block, bounded.
- The physics process applies the newest command before each batch of steps, runs as many steps as its clock
  has moved on (at most ``max_catchup_s`` worth; the rest is let slip and counted), publishes one state after
  each batch, then sleeps until its next step is due.
- A physics process that exits (or is killed) is seen by the loop at its next read once no new state has come
  for ``check_after_s``: :meth:`PhysicsProcess.state` raises :class:`PhysicsGone`; one that is alive but has
  published nothing for ``stall_s`` raises it too. The physics process exits by itself when its parent dies
  (``PR_SET_PDEATHSIG``, and its parent id checked every 100 batches). ``PR_SET_PDEATHSIG`` fires when
  the parent *thread* that started it ends: call :meth:`PhysicsProcess.start` (``configure()``) from a thread
  that lives as long as the hand (the daemons' main thread). The physics side is
  ``hal_sim/physics_host.py`` (``python -m teleimpedance.hal_sim.physics_host``).
"""

from __future__ import annotations

import json
import mmap
import os
import secrets
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .exchange import Exchange

#: Firmware status of a DOF as sent through the exchange (index = code).
STATUS_NAMES: tuple[str, ...] = ("torque", "force_reached", "position_reached", "grasping", "releasing")
STATUS_CODE = {name: i for i, name in enumerate(STATUS_NAMES)}

#: Command kinds.
HOLD, POSITION, TORQUE, MOTORS_OFF = 1, 2, 3, 4
#: kind, then positions, speeds, max forces, torques (6 each).
COMMAND = struct.Struct("<Q24d")
#: steps, divergences, slipped steps, newest command applied, then positions, velocities, true forces (6, the
#: thumb rotation's 0), the firmware's target (6), the status codes (6).
STATE = struct.Struct("<4Q24d6B")

# control block, one u64 each, every field written by one side only: magic and the loop's stop request and
# report requests; the physics side's report answers and report length. The report text follows the exchanges.
U64 = struct.Struct("<Q")
MAGIC_AT, STOP_AT, ASKED_AT, ANSWERED_AT, LENGTH_AT = 0, 8, 16, 24, 32
MAGIC = 0x5449_5048_5953  # "TIPHYS"
REPORT_BYTES = 1 << 16
COMMANDS_AT = 40
STATES_AT = COMMANDS_AT + Exchange.size(COMMAND)
REPORT_AT = STATES_AT + Exchange.size(STATE)
SIZE = REPORT_AT + REPORT_BYTES


class PhysicsGone(RuntimeError):
    """The physics process exited or stalled; the message says which and what to do."""


class PhysicsProcess:
    """The loop side: start the physics process, send commands, read states, stop it (module docstring)."""

    def __init__(
        self,
        settings: dict[str, Any],
        *,
        check_after_s: float = 0.02,
        stall_s: float = 0.5,
        start_timeout_s: float = 30.0,
    ) -> None:
        self.settings = dict(settings)
        self.check_after_ns = int(check_after_s * 1e9)
        self.stall_ns = int(stall_s * 1e9)
        self.start_timeout_s = start_timeout_s
        self.proc: subprocess.Popen[bytes] | None = None
        self._stderr: Any = None  # the physics process's stderr (a temporary file)
        self._path: Path | None = None
        self._map: mmap.mmap | None = None
        self.commands: Exchange | None = None
        self.states: Exchange | None = None
        self._newest: tuple[Any, ...] | None = None
        self._newest_n = 0
        self._newest_at = 0
        self._report: dict[str, Any] = {}

    # -------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Spawn the physics process and wait (bounded) for its first state."""
        self.stop()
        path = Path("/dev/shm") / f"teleimpedance-physics-{os.getpid()}-{secrets.token_hex(4)}"
        with open(path, "w+b") as f:
            f.truncate(SIZE)
            self._map = mmap.mmap(f.fileno(), SIZE)
        self._path = path
        U64.pack_into(self._map, MAGIC_AT, MAGIC)
        self.commands = Exchange(self._map, COMMANDS_AT, COMMAND)
        self.states = Exchange(self._map, STATES_AT, STATE)
        self._newest, self._newest_n = None, 0
        cmd = [sys.executable, "-m", "teleimpedance.hal_sim.physics_host", str(path)]
        # stderr into an unnamed file, never a pipe: a pipe nobody drains would block a chatty physics process
        self._stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._stderr)
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps(self.settings).encode())
        self.proc.stdin.close()
        end = time.monotonic() + self.start_timeout_s
        while self.states.published == 0:
            if self.proc.poll() is not None:
                self._stderr.seek(0)
                err = self._stderr.read().decode(errors="replace")
                self._close_map()
                raise PhysicsGone(f"the physics process exited at start (code {self.proc.returncode}): {err[-800:]}")
            if time.monotonic() > end:
                self.stop()
                raise PhysicsGone(f"the physics process gave no state within {self.start_timeout_s} s")
            time.sleep(0.005)
        path.unlink()  # both sides have it mapped: nothing is left behind whoever dies
        self._path = None
        self._newest_at = time.monotonic_ns()

    def stop(self) -> None:
        """Ask for the final report, stop the process (bounded: then killed) and unmap. Idempotent."""
        proc = self.proc
        if proc is not None and proc.poll() is None and self._map is not None:
            self.report(timeout_s=5.0)
            U64.pack_into(self._map, STOP_AT, 1)
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=2.0)
        self.proc = None
        self._close_map()

    def _close_map(self) -> None:
        if self._stderr is not None and self.proc is None:
            self._stderr.close()
            self._stderr = None
        if self._path is not None:
            self._path.unlink(missing_ok=True)
            self._path = None
        for exchange in (self.commands, self.states):
            if exchange is not None:
                exchange.release()
        self.commands = self.states = None
        if self._map is not None:
            self._map.close()
            self._map = None

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    # -------------------------------------------------------------------- I/O
    def command(self, kind: int, values: list[float]) -> None:
        """Send a command (``values``: positions, speeds, max forces, torques; 24 floats)."""
        if self.commands is None:
            raise PhysicsGone("the physics process is not running; configure() the hand to start it")
        self.commands.write(kind, *values)

    def state(self) -> tuple[Any, ...]:
        """The newest state record (:data:`STATE` fields), never waiting; :class:`PhysicsGone` if it is gone."""
        states = self.states
        if states is None:
            raise PhysicsGone("the physics process is not running; configure() the hand to start it")
        if states.published != self._newest_n:
            got = states.read()
            if got is not None:
                self._newest_n, self._newest = got
                self._newest_at = time.monotonic_ns()
                return got[1]
        assert self._newest is not None  # start() waited for the first one
        quiet = time.monotonic_ns() - self._newest_at
        if quiet > self.check_after_ns:
            if self.proc is None or self.proc.poll() is not None:
                code = None if self.proc is None else self.proc.returncode
                raise PhysicsGone(f"the physics process exited (code {code}); configure() the hand to restart it")
            if quiet > self.stall_ns:
                raise PhysicsGone(
                    f"the physics process published nothing for {quiet / 1e6:.0f} ms; configure() the hand to "
                    "restart it"
                )
        return self._newest

    @property
    def age_ns(self) -> int:
        """How long ago the newest state arrived (loop clock)."""
        return time.monotonic_ns() - self._newest_at

    def report(self, timeout_s: float = 5.0) -> dict[str, Any]:
        """The physics side's ``SimHand.report()`` (asked for and waited on, bounded; the last one when gone)."""
        m = self._map
        if m is None or not self.alive:
            return self._report
        asked = U64.unpack_from(m, ASKED_AT)[0] + 1
        U64.pack_into(m, ASKED_AT, asked)
        end = time.monotonic() + timeout_s
        while U64.unpack_from(m, ANSWERED_AT)[0] < asked:
            if time.monotonic() > end or not self.alive:
                return self._report
            time.sleep(0.002)
        length = U64.unpack_from(m, LENGTH_AT)[0]
        self._report = json.loads(bytes(m[REPORT_AT : REPORT_AT + length]).decode())
        return self._report
