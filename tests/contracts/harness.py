"""What a device implementation hands the contract suites.

Each ``tests/contracts/impl_<name>.py`` module exposes lists ``HAND``, ``EMG``, ``STYLUS``, ``GLOVE``, ``ARM``,
``SKELETON``
of ``(id, factory)`` pairs; ``factory()`` returns a :class:`Subject` whose device is *unconfigured*.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from teleimpedance.runtime.hal import Device


def _no_wait(seconds: float) -> None:
    return None


@dataclass
class Subject:
    device: Device
    #: Let ``seconds`` of device time pass (step a simulator, advance a virtual clock, or sleep).
    advance: Callable[[float], None] = _no_wait
    #: Called after the suite is done with the device (close ptys, stop emulators).
    cleanup: Callable[[], None] = field(default=lambda: None)
    #: What the device itself last received, observed on the device's side of ``_send`` (the memory device's
    #: record, the simulator's target, the emulator's registers), never from ``write()``'s return value: for a
    #: hand, joint positions in rad (``None`` before anything arrived). Every hand implementation provides it.
    received: Callable[[], Any] | None = None


def implementations(kind_list: str) -> list[tuple[str, Callable[[], Subject]]]:
    """Every ``(id, factory)`` listed under ``kind_list`` by the ``impl_*`` modules next to this file."""
    found: list[tuple[str, Callable[[], Subject]]] = []
    here = Path(__file__).parent
    for info in sorted(pkgutil.iter_modules([str(here)]), key=lambda m: m.name):
        if info.name.startswith("impl_"):
            module = importlib.import_module(f"tests.contracts.{info.name}")
            found.extend(getattr(module, kind_list, []))
    return found


def eventually(
    check: Callable[[], bool], advance: Callable[[float], None], timeout_s: float = 5.0, step_s: float = 0.005
) -> bool:
    """Let device time pass in ``step_s`` steps until ``check()`` holds; False if it still fails after
    ``timeout_s`` of device time (immediate for in-process devices, real time for emulated links)."""
    for _ in range(int(timeout_s / step_s) + 1):
        if check():
            return True
        advance(step_s)
    return check()
