"""Device registry: a rig file names a device by kind and driver type name (python-can's interface model).

Built-in drivers are listed in :data:`BUILTIN_DRIVERS` as ``"module:Class"`` strings and imported only when
created, so choosing ``driver = "sim"`` never imports serial or BLE stacks and vice versa. Third-party or test
drivers register with :func:`register`.

What must hold: ``create(kind, driver, **settings)`` returns an *unconfigured* device; an unknown kind or
driver raises :class:`UnknownDriver` whose message lists every registered name; a driver class may declare a
pydantic ``Settings`` model, in which case settings are validated against it before construction.
"""
from __future__ import annotations

import importlib
import importlib.util
from typing import Any, Callable, TypeVar

from .errors import UnknownDriver
from .lifecycle import Device

KINDS: tuple[str, ...] = ("hand", "emg", "stylus", "glove", "arm")

#: kind -> driver name -> "module:Class" (imported lazily by create()).
BUILTIN_DRIVERS: dict[str, dict[str, str]] = {
    "hand": {
        "memory": "teleimpedance.hal_sim.memory:MemoryHand",
        "sim": "teleimpedance.hal_sim.hand:SimHand",
        "inspire-serial": "teleimpedance.drivers.inspire.serial_hand:InspireSerialHand",
        "inspire-can": "teleimpedance.drivers.inspire.can_hand:InspireCanHand",
    },
    "emg": {
        "memory": "teleimpedance.hal_sim.memory:MemoryEmg",
        "sim": "teleimpedance.hal_sim.emg:SimEmg",
        "myo": "teleimpedance.drivers.myo.sensor:MyoSensor",
    },
    "stylus": {
        "memory": "teleimpedance.hal_sim.memory:MemoryStylus",
        "sim": "teleimpedance.hal_sim.stylus:SimStylus",
        "touchx": "teleimpedance.drivers.touchx.device:TouchX",
    },
    "glove": {
        "memory": "teleimpedance.hal_sim.memory:MemoryGlove",
        "sim": "teleimpedance.hal_sim.glove:SimGlove",
        "senseglove": "teleimpedance.drivers.senseglove.glove:SenseGlove",
    },
    "arm": {
        "memory": "teleimpedance.hal_sim.memory:MemoryArm",
        "sim": "teleimpedance.hal_sim.arm:SimArm",
    },
}

_registered: dict[str, dict[str, type[Device]]] = {k: {} for k in KINDS}

D = TypeVar("D", bound=type[Device])


def register(kind: str, driver: str) -> Callable[[D], D]:
    """Class decorator: make ``cls`` creatable as ``create(kind, driver)``."""
    _check_kind(kind)

    def deco(cls: D) -> D:
        cls.driver = driver
        _registered[kind][driver] = cls
        return cls

    return deco


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise UnknownDriver(f"unknown device kind {kind!r}; kinds: {', '.join(KINDS)}")


def driver_names(kind: str) -> list[str]:
    """Every driver name creatable for ``kind`` (built-in and registered), sorted."""
    _check_kind(kind)
    return sorted(set(BUILTIN_DRIVERS.get(kind, {})) | set(_registered[kind]))


def _module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def available_drivers(kind: str) -> list[str]:
    """Driver names whose implementation module is installed (lists what ``create`` can build)."""
    names = []
    for name in driver_names(kind):
        target = BUILTIN_DRIVERS.get(kind, {}).get(name)
        if name in _registered[kind] or (target and _module_exists(target.split(":")[0])):
            names.append(name)
    return names


def driver_class(kind: str, driver: str) -> type[Device]:
    """The class behind ``(kind, driver)``, importing a built-in driver module on first use."""
    _check_kind(kind)
    if driver in _registered[kind]:
        return _registered[kind][driver]
    target = BUILTIN_DRIVERS.get(kind, {}).get(driver)
    if target is None or not _module_exists(target.split(":")[0]):
        raise UnknownDriver(
            f"unknown {kind} driver {driver!r}; registered {kind} drivers: {', '.join(available_drivers(kind))}"
        )
    module_name, cls_name = target.split(":")
    cls = getattr(importlib.import_module(module_name), cls_name)
    cls.driver = driver
    _registered[kind][driver] = cls
    return cls


def create(kind: str, driver: str, **settings: Any) -> Device:
    """Build an unconfigured ``kind`` device of type ``driver`` from its settings."""
    cls = driver_class(kind, driver)
    model = getattr(cls, "Settings", None)
    if model is not None:
        settings = model.model_validate(settings).model_dump()
    return cls(**settings)
