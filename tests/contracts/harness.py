"""What a device implementation hands the contract suites.

Each ``tests/contracts/impl_<name>.py`` module exposes lists ``HAND``, ``EMG``, ``STYLUS``, ``GLOVE``, ``ARM``
of ``(id, factory)`` pairs; ``factory()`` returns a :class:`Subject` whose device is *unconfigured*.
"""
from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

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


def implementations(kind_list: str) -> list[tuple[str, Callable[[], Subject]]]:
    """Every ``(id, factory)`` listed under ``kind_list`` by the ``impl_*`` modules next to this file."""
    found: list[tuple[str, Callable[[], Subject]]] = []
    here = Path(__file__).parent
    for info in sorted(pkgutil.iter_modules([str(here)]), key=lambda m: m.name):
        if info.name.startswith("impl_"):
            module = importlib.import_module(f"tests.contracts.{info.name}")
            found.extend(getattr(module, kind_list, []))
    return found
