"""The emulated Inspire RH56 firmware as a process of its own: a pty (and CAN) served until a signal.

:func:`run_inspire_emulator` is what ``teleimpedance emulate inspire`` and the hardware-in-the-loop
experiment's :class:`~teleimpedance.runtime.apps.experiments.hil.EmulatorProcess` (through the child launcher)
both call, with the same keyword arguments and the same checks (:func:`check_emulator_arguments`).

What must hold: a bad argument is a :class:`~teleimpedance.runtime.apps.usage.UsageError` before anything is
opened (status 2); once the pty is served the banner is printed, its ``serial port: PATH`` line the one a
supervisor waits for; SIGINT or SIGTERM (or ``duration_s``) stop it, the pty link is removed and a last line
says how many requests it served (status 0); a CAN channel that does not open is status 1 with what to do.
Only the standard library is imported here; the emulator (numpy, MuJoCo for the sim backend) when it runs.
"""

from __future__ import annotations

import signal
import sys

from teleimpedance.runtime.apps.usage import UsageError, check_seconds

BACKENDS = ("kinematic", "sim")


#: The highest baud rate the emulator paces replies at (an RS485 adapter's ceiling is a few Mbaud).
MAX_BAUD = 12_000_000
#: The longest extra reply latency it adds, s (a real hand answers in ~4 ms; a driver times out long before 1 s).
MAX_TURNAROUND_S = 1.0
#: The stiffest virtual object, N/m (a metal bottle is ~50 000).
MAX_STIFFNESS = 1e6


def check_emulator_arguments(
    *,
    hand_id: int,
    baudrate: int,
    turnaround_s: float,
    backend: str,
    stiffness: float,
    sim_object: str,
    duration_s: float | None,
    link: str | None = None,
) -> None:
    """:class:`UsageError` for a value :func:`run_inspire_emulator` cannot use."""
    import math
    import os

    from teleimpedance.hal_sim.objects import OBJECT_NAMES

    if not 1 <= hand_id <= 254:
        raise UsageError(f"hand id must be 1..254, got {hand_id}")
    if baudrate <= 0:
        raise UsageError(f"baud rate must be > 0, got {baudrate}")
    if baudrate > MAX_BAUD:
        raise UsageError(f"baud rate must be at most {MAX_BAUD}, got {baudrate}")
    check_seconds("turnaround", turnaround_s, zero=True)
    if turnaround_s > MAX_TURNAROUND_S:
        raise UsageError(f"turnaround must be at most {MAX_TURNAROUND_S:g} s, got {turnaround_s}")
    if backend not in BACKENDS:
        raise UsageError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if not (isinstance(stiffness, int | float) and math.isfinite(stiffness) and 0 < stiffness <= MAX_STIFFNESS):
        raise UsageError(f"stiffness must be a finite number > 0 and <= {MAX_STIFFNESS:g} N/m, got {stiffness}")
    if sim_object not in OBJECT_NAMES:
        raise UsageError(f"unknown sim object {sim_object!r}; objects: {', '.join(OBJECT_NAMES)}")
    check_seconds("duration", duration_s, optional=True)
    if link is not None:
        folder = os.path.dirname(os.path.abspath(link))
        if os.path.lexists(link) and not os.path.islink(link):
            kind = "a directory" if os.path.isdir(link) else "a file"
            raise UsageError(f"link {link} is {kind}: give a path that does not exist (or an old emulator's link)")
        if not os.path.isdir(folder):
            raise UsageError(f"link {link}: its folder {folder} does not exist")


def run_inspire_emulator(
    *,
    link: str | None = None,
    hand_id: int = 1,
    baudrate: int = 115200,
    pace: bool = True,
    turnaround_s: float = 0.0,
    can: str | None = None,
    can_interface: str = "socketcan",
    backend: str = "kinematic",
    virtual_object: bool = False,
    stiffness: float = 500.0,
    sim_object: str = "sponge",
    duration_s: float | None = None,
) -> int:
    """Serve the emulated firmware on a pty (symlinked at ``link``; a temp path if ``None``) and, with
    ``can``, on that python-can channel, until SIGINT/SIGTERM or ``duration_s``. The exit status."""
    check_emulator_arguments(
        hand_id=hand_id,
        baudrate=baudrate,
        turnaround_s=turnaround_s,
        backend=backend,
        stiffness=stiffness,
        sim_object=sim_object,
        duration_s=duration_s,
        link=link,
    )
    from teleimpedance.hal_sim.inspire_emulator import (
        InspireEmulator,
        InspireFirmware,
        KinematicBackend,
        VirtualObject,
        sim_hand_backend,
    )

    if backend == "sim":
        physics = sim_hand_backend(sim_object)
    else:
        physics = KinematicBackend(VirtualObject(stiffness_n_per_m=stiffness) if virtual_object else None)
    firmware = InspireFirmware(physics, hand_id=hand_id)
    emu = InspireEmulator(firmware, baudrate=baudrate, pace=pace, turnaround_s=turnaround_s)
    try:
        path = emu.serve_pty(link)
        if can:
            try:
                emu.serve_can(can, interface=can_interface)
            except Exception as exc:  # python-can raises backend-specific errors for a missing interface
                print(
                    f"teleimpedance emulate: error: cannot open CAN {can_interface}:{can}: {exc}; "
                    + can_hint(can_interface, can),
                    file=sys.stderr,
                )
                return 1
        print(
            f"Inspire RH56 emulator (hand id {hand_id}, {baudrate} baud, "
            f"{'paced' if pace else 'unpaced'}, {backend} physics)"
        )
        print(f"serial port: {path}  (-> {emu.pty.pts})")
        if can:
            print(f"CAN: {can_interface}:{can}")
        print(f'use it as: driver = "inspire-serial", port = "{path}"; Ctrl-C to stop', flush=True)
        signal.signal(signal.SIGTERM, _interrupt)  # clean up the pty link on `kill` too
        try:
            emu.run(duration_s)
        except KeyboardInterrupt:
            pass
        fw = emu.firmware
        print(
            f"served {emu.serial.requests} serial requests"
            + (f", {emu.can.requests} CAN requests" if emu.can is not None else "")
            + f"; physics steps dropped to keep up with wall time: {fw.dropped_steps} "
            f"(in {fw.truncated_catchups} catch-ups)",
            flush=True,
        )
        return 0
    finally:
        emu.close()


def can_hint(interface: str, channel: str) -> str:
    """What to do next when python-can cannot open ``interface:channel``."""
    if interface == "socketcan":
        return (
            f"create the interface first (virtual: sudo ip link add {channel} type vcan && "
            f"sudo ip link set up {channel}; an adapter: check `ip link show {channel}`)"
        )
    if interface == "udp_multicast":
        return (
            "the channel must be a multicast group such as 239.0.0.1 (or ff15:7079:7468:6f6e:6465:6d6f:6d63:6173), "
            "the host must allow multicast on loopback, and python-can needs msgpack (pip install msgpack)"
        )
    return (
        f"check that python-can supports the interface {interface!r} and the channel name (python-can's interface docs)"
    )


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt
