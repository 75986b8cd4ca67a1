"""Device registry: a rig file names a device by kind and driver name; installed packages declare the drivers.

Drivers register themselves the way python-can's interfaces do (``can.interface`` entry points): a distribution
declares one entry point per driver in the group :data:`ENTRY_POINT_GROUP`, named ``<kind>.<driver>`` and
pointing at the class, e.g. ``"hand.sim" = "teleimpedance.hal_sim.hand:SimHand"`` in pyproject.toml's
``[project.entry-points."teleimpedance.drivers"]``. This module names no driver: teleimpedance's own drivers are
entry points of the teleimpedance distribution like any third-party one. :func:`register` adds a class in-process
(tests, notebooks); it takes precedence over an entry point of the same name.

What must hold:
- Lazy: the installed metadata is read when a driver is looked up, and a driver's module is imported only when
  that driver is created or its settings are validated, so ``driver = "sim"`` never imports serial or BLE stacks.
- ``create(kind, driver, settings, **objects)`` returns an *unconfigured* device built as
  ``cls(cls.Settings.model_validate(settings), **objects)``: ``settings`` is the rig-file mapping (validated once,
  here), ``objects`` are the in-process keyword arguments the constructor declares (``clock``, ``world``, ...).
- An unknown kind or driver raises :class:`UnknownDriver` listing every available name. An entry point that cannot
  be loaded (module missing, import error, not a device class of that kind, no ``Settings`` model) raises
  :class:`BrokenDriver` (an ``UnknownDriver``) naming the distribution that declared it, on one line; the other
  drivers are unaffected.
- A setting the driver does not know or a value its model refuses, a keyword the constructor does not take, or a
  ``TypeError``/``ValueError`` of the constructor raises :class:`InvalidSettings` (a ``DeviceError``) whose
  one-line message names the driver, the bad setting and every valid one.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from .errors import BrokenDriver, InvalidSettings, UnknownDriver
from .lifecycle import Device

KINDS: tuple[str, ...] = ("hand", "emg", "stylus", "glove", "arm", "dual_arm", "skeleton")

#: The entry-point group drivers are declared in; entry point names are ``<kind>.<driver>``.
ENTRY_POINT_GROUP = "teleimpedance.drivers"

#: The distribution whose drivers no other distribution can shadow (the one this registry belongs to).
OWN_DISTRIBUTION = "teleimpedance"

#: Shown as the provider of drivers added with :func:`register`.
IN_PROCESS = "register() in this process"


@dataclass(frozen=True)
class DriverEntry:
    """One driver a rig file can name: where it comes from, not yet imported."""

    kind: str
    name: str
    #: ``"module:Class"``.
    target: str
    #: The distribution that declares it, ``"name version"``, or :data:`IN_PROCESS`.
    distribution: str
    entry_point: importlib.metadata.EntryPoint | None = None

    @property
    def module(self) -> str:
        return self.target.partition(":")[0]


_registered: dict[str, dict[str, type[Device]]] = {k: {} for k in KINDS}
_loaded: dict[str, dict[str, type[Device]]] = {k: {} for k in KINDS}  # entry points imported so far

D = TypeVar("D", bound=type[Device])


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise UnknownDriver(f"unknown device kind {kind!r}; kinds: {', '.join(KINDS)}")


def _distribution(ep: importlib.metadata.EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    return f"{dist.name} {dist.version}" if dist is not None else "an unnamed distribution"


def _is_own(entry: DriverEntry) -> bool:
    return entry.distribution.split(" ")[0] == OWN_DISTRIBUTION


def _scan() -> tuple[dict[str, dict[str, DriverEntry]], list[str]]:
    """Every driver entry point installed, by kind and name, and why any entry point was ignored."""
    found: dict[str, dict[str, DriverEntry]] = {k: {} for k in KINDS}
    ignored: list[str] = []
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = _distribution(ep)
        kind, _, name = ep.name.partition(".")
        if kind not in KINDS or not name:
            ignored.append(
                f"entry point {ep.name!r} of {dist} ignored: a {ENTRY_POINT_GROUP} entry point is named "
                f"<kind>.<driver>, kind one of {', '.join(KINDS)}"
            )
            continue
        entry = DriverEntry(kind, name, ep.value, dist, ep)
        first = found[kind].get(name)
        if first is not None and first.distribution != dist:
            # teleimpedance's own drivers are never shadowed; otherwise the first on sys.path wins
            keep, drop = (entry, first) if _is_own(entry) and not _is_own(first) else (first, entry)
            ignored.append(
                f"{kind} driver {name!r} of {drop.distribution} ignored: {keep.distribution} declares it too"
            )
            entry = keep
        found[kind][name] = entry
    return found, ignored


def ignored_entry_points() -> list[str]:
    """One line per entry point of the group that names no driver (bad name, or a name declared twice)."""
    return _scan()[1]


def entries(kind: str) -> list[DriverEntry]:
    """Every driver of ``kind``, installed or registered in-process, by name (nothing is imported)."""
    _check_kind(kind)
    out = dict(_scan()[0][kind])
    for name, cls in _registered[kind].items():
        out[name] = DriverEntry(kind, name, f"{cls.__module__}:{cls.__qualname__}", IN_PROCESS)
    return [out[name] for name in sorted(out)]


def driver_names(kind: str) -> list[str]:
    """Every driver name declared for ``kind`` (installed or registered, loadable or not), sorted."""
    return [e.name for e in entries(kind)]


def _module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def available_drivers(kind: str) -> list[str]:
    """Driver names whose implementation module can be found (what ``create`` can build), without importing."""
    return [e.name for e in entries(kind) if e.entry_point is None or _module_exists(e.module)]


class _DistributionDrivers(Mapping[str, Mapping[str, str]]):
    """kind -> driver name -> ``"module:Class"`` of the drivers one distribution declares, read on first use."""

    def __init__(self, distribution: str) -> None:
        self._distribution = distribution

    def _table(self) -> dict[str, dict[str, str]]:
        table: dict[str, dict[str, str]] = {}
        for kind, by_name in _scan()[0].items():
            own = {n: e.target for n, e in by_name.items() if e.distribution.split(" ")[0] == self._distribution}
            if own:
                table[kind] = own
        return table

    def __getitem__(self, kind: str) -> Mapping[str, str]:
        return self._table()[kind]

    def __iter__(self) -> Iterator[str]:
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())

    def __repr__(self) -> str:
        return repr(self._table())


#: The drivers teleimpedance itself installs (its entry points), kind -> name -> ``"module:Class"``; read-only.
BUILTIN_DRIVERS: Mapping[str, Mapping[str, str]] = _DistributionDrivers(OWN_DISTRIBUTION)


def _convention_problem(cls: object, kind: str) -> str | None:
    """Why ``cls`` cannot be a ``kind`` driver, or ``None``."""
    if not (isinstance(cls, type) and issubclass(cls, Device)):
        return f"{cls!r} is not a Device class"
    if cls.kind != kind:
        return f"{cls.__qualname__} is of kind {cls.kind!r}, not {kind!r}"
    model = getattr(cls, "Settings", None)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        return f"{cls.__qualname__} declares no pydantic Settings model (docs/hal.md, settings convention)"
    if model.model_config.get("extra") != "forbid":
        return f"{cls.__qualname__}.Settings accepts unknown keys (it must derive from DriverSettings)"
    return None


def register(kind: str, driver: str) -> Callable[[D], D]:
    """Class decorator: make ``cls`` creatable as ``create(kind, driver)`` in this process.

    The class must follow the settings convention (docs/hal.md): a ``TypeError`` says what is missing.
    """
    _check_kind(kind)

    def deco(cls: D) -> D:
        problem = _convention_problem(cls, kind)
        if problem is not None:
            raise TypeError(f"register({kind!r}, {driver!r}): {problem}")
        cls.driver = driver
        _registered[kind][driver] = cls
        return cls

    return deco


def _load(entry: DriverEntry) -> type[Device]:
    where = f"{entry.kind} driver {entry.name!r} ({entry.target}, declared by {entry.distribution})"
    assert entry.entry_point is not None
    try:
        cls = entry.entry_point.load()
    except Exception as exc:  # any error of a third-party import: reported, never a traceback
        raise BrokenDriver(
            f"{where} cannot be loaded: {type(exc).__name__}: {exc}; reinstall or uninstall "
            f"{entry.distribution.split(' ')[0]}"
        ) from exc
    problem = _convention_problem(cls, entry.kind)
    if problem is not None:
        raise BrokenDriver(f"{where} is not usable: {problem}")
    device_class: type[Device] = cls  # _convention_problem checked it is one
    return device_class


def driver_class(kind: str, driver: str) -> type[Device]:
    """The class behind ``(kind, driver)``, importing its module on first use."""
    _check_kind(kind)
    cls = _registered[kind].get(driver) or _loaded[kind].get(driver)
    if cls is not None:
        return cls
    entry = _scan()[0][kind].get(driver)
    if entry is None:
        raise UnknownDriver(
            f"unknown {kind} driver {driver!r}; registered {kind} drivers: {', '.join(available_drivers(kind))}"
        )
    cls = _load(entry)
    cls.driver = driver
    _loaded[kind][driver] = cls
    return cls


def settings_model(kind: str, driver: str) -> type[BaseModel]:
    """The ``Settings`` model of ``(kind, driver)`` (what ``config check`` validates a settings table with)."""
    return driver_class(kind, driver).Settings


def setting_names(cls: type[Device]) -> list[str]:
    """The rig-file settings ``cls`` accepts: its ``Settings`` model's fields."""
    return list(cls.Settings.model_fields)


_KEYWORDS: dict[type[Device], tuple[tuple[str, ...], bool]] = {}


def _keywords(cls: type[Device]) -> tuple[tuple[str, ...], bool]:
    """The constructor's named keyword parameters after ``settings``, and whether it takes ``**objects``
    (cached per class: ``inspect.signature`` costs more than building a memory device)."""
    got = _KEYWORDS.get(cls)
    if got is None:
        params = list(inspect.signature(cls).parameters.values())[1:]
        named = tuple(p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))
        got = _KEYWORDS[cls] = (named, any(p.kind is p.VAR_KEYWORD for p in params))
    return got


def object_names(cls: type[Device]) -> list[str]:
    """The in-process keyword arguments ``cls``'s constructor takes besides its settings (``clock``, ...)."""
    return list(_keywords(cls)[0])


def _invalid(kind: str, driver: str, cls: type[Device], setting: str, detail: str) -> InvalidSettings:
    where = f"setting {setting!r}: " if setting else ""
    valid = ", ".join(setting_names(cls)) or "none"
    return InvalidSettings(f"{kind} driver {driver!r}: {where}{detail}; valid settings: {valid}")


def _validation_detail(exc: ValidationError) -> tuple[str, str]:
    err = exc.errors()[0]
    setting = ".".join(str(part) for part in err.get("loc", ()))
    if err.get("type") == "extra_forbidden":
        return setting, f"unknown setting ({err['msg']})"
    return setting, f"{err['msg']}, got {err.get('input')!r}"


def validate_settings(kind: str, driver: str, settings: Mapping[str, Any] | BaseModel | None = None) -> BaseModel:
    """``settings`` (a rig-file table, or already the driver's ``Settings`` object) validated against the driver's
    model; :class:`InvalidSettings` if it does not pass."""
    cls = driver_class(kind, driver)
    model = cls.Settings
    if isinstance(settings, model):
        return settings
    if settings is not None and not isinstance(settings, Mapping):
        raise _invalid(kind, driver, cls, "", f"settings must be a mapping, got {type(settings).__name__}")
    try:
        return model.model_validate(dict(settings or {}))
    except ValidationError as exc:
        raise _invalid(kind, driver, cls, *_validation_detail(exc)) from exc


def _check_objects(kind: str, driver: str, cls: type[Device], objects: Mapping[str, Any]) -> None:
    takes, takes_any = _keywords(cls)
    if takes_any:
        return
    for name in objects:
        if name in takes:
            continue
        if name in setting_names(cls):
            raise _invalid(
                kind, driver, cls, name, "a setting, not an in-process object: put it in the settings mapping"
            )
        raise InvalidSettings(
            f"{kind} driver {driver!r}: unknown keyword {name!r}; in-process objects it takes: "
            f"{', '.join(takes) or 'none'} (settings go in the mapping: {', '.join(setting_names(cls)) or 'none'})"
        )


def create(kind: str, driver: str, settings: Mapping[str, Any] | BaseModel | None = None, **objects: Any) -> Device:
    """Build an unconfigured ``kind`` device of type ``driver`` from its rig-file ``settings`` and the in-process
    ``objects`` its constructor takes (:class:`InvalidSettings` if either is wrong)."""
    cls = driver_class(kind, driver)
    validated = validate_settings(kind, driver, settings)
    _check_objects(kind, driver, cls, objects)
    try:
        # Device's own __init__ is keyword-only (strict=); every driver's takes (settings, *, objects): checked by
        # _convention_problem when the class was loaded
        return cls(validated, **objects)  # type: ignore[call-arg, arg-type]
    except ValidationError as exc:  # a nested model built inside the constructor
        raise _invalid(kind, driver, cls, *_validation_detail(exc)) from exc
    except (TypeError, ValueError) as exc:  # a check that needs the in-process objects (a shared world's object)
        raise _invalid(kind, driver, cls, "", f"{type(exc).__name__}: {exc}") from exc
