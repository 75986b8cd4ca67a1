"""The physics side of ``physics = "process"`` (see ``hal_sim/world/physics_process.py``): a lockstep
:class:`~teleimpedance.hal_sim.hand.SimHand` stepped on CLOCK_MONOTONIC, trading commands and states with the
loop through the shared-memory exchanges. Started by :class:`~.world.physics_process.PhysicsProcess` as
``python -m teleimpedance.hal_sim.physics_host PATH`` with its settings (JSON) on stdin."""

from __future__ import annotations

import ctypes
import json
import mmap
import os
import signal
import sys
import time
from typing import Any

from teleimpedance.hal_sim.hand import SimHand
from teleimpedance.hal_sim.world.exchange import Exchange
from teleimpedance.hal_sim.world.physics_process import (
    ANSWERED_AT,
    ASKED_AT,
    COMMAND,
    COMMANDS_AT,
    HOLD,
    LENGTH_AT,
    MAGIC,
    MAGIC_AT,
    MOTORS_OFF,
    POSITION,
    REPORT_AT,
    REPORT_BYTES,
    SIZE,
    STATE,
    STATES_AT,
    STATUS_CODE,
    STOP_AT,
    TORQUE,
    U64,
)
from teleimpedance.runtime.hal import HandCommand


def _die_with_parent() -> None:
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG


def run(path: str, settings: dict[str, Any]) -> int:
    """The physics process: a lockstep SimHand stepped on CLOCK_MONOTONIC (module docstring)."""
    parent = os.getppid()
    _die_with_parent()
    with open(path, "r+b") as f:
        m = mmap.mmap(f.fileno(), SIZE)
    if U64.unpack_from(m, MAGIC_AT)[0] != MAGIC:
        print(f"{path}: not a physics exchange", file=sys.stderr)
        return 2
    max_catchup_s = float(settings.pop("max_catchup_s", 0.1))
    hand = SimHand(SimHand.Settings(**{**settings, "physics": "inline", "realtime": False}))
    hand.configure()
    world, firmware = hand.world, hand.firmware
    assert firmware is not None
    commands, states = Exchange(m, COMMANDS_AT, COMMAND), Exchange(m, STATES_AT, STATE)
    dt_ns = world.dt_ns
    max_catchup = max(1, round(max_catchup_s / world.timestep))
    applied = slipped = 0
    answered = 0
    lower = hand.limits.lower

    def publish() -> None:
        q = world.hand_positions().tolist()
        status = firmware.status(q)
        forces = [*world.fingertip_forces().tolist(), 0.0]
        states.write(
            world.steps,
            world.divergences,
            slipped,
            applied,
            *q,
            *world.hand_velocities().tolist(),
            *forces,
            *firmware.target,
            *(STATUS_CODE[s] for s in status),
        )

    publish()
    start = time.monotonic_ns()
    done = 0  # steps run since start (slipped ones count as run)
    batches = 0
    while True:
        if U64.unpack_from(m, STOP_AT)[0]:
            break
        asked = U64.unpack_from(m, ASKED_AT)[0]
        if asked != answered:
            text = json.dumps(hand.report()).encode()[:REPORT_BYTES]
            m[REPORT_AT : REPORT_AT + len(text)] = text
            U64.pack_into(m, LENGTH_AT, len(text))
            answered = asked
            U64.pack_into(m, ANSWERED_AT, answered)
        got = commands.read() if commands.published != applied else None
        if got is not None:
            applied, (kind, *v) = got
            if kind == POSITION:
                firmware.command(HandCommand(v[0:6], max_forces=v[12:18], speeds=v[6:12]))
            elif kind == TORQUE or kind == MOTORS_OFF:
                firmware.command(HandCommand(lower, torques=v[18:24]))
            elif kind == HOLD:
                firmware.hold()
        due = (time.monotonic_ns() - start) // dt_ns
        behind = due - done
        if behind > max_catchup:
            slipped += behind - max_catchup
            done += behind - max_catchup
            behind = max_catchup
        for _ in range(behind):
            world.step()
        done += max(behind, 0)
        if behind > 0:
            publish()
        batches += 1
        if batches % 100 == 0 and os.getppid() != parent:
            break
        wait = start + (done + 1) * dt_ns - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait / 1e9)
    return 0


if __name__ == "__main__":
    sys.exit(run(sys.argv[1], json.loads(sys.stdin.read())))
