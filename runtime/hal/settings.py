"""The settings convention every driver follows (LeRobot's per-device config dataclasses, as pydantic models).

What must hold for a driver class ``D``:
- ``D.Settings`` is a :class:`DriverSettings` subclass holding exactly the keys a rig file's
  ``[devices.<name>.settings]`` table may contain: every field has a type, bounds where they exist and a
  description; an unknown key is an error (``extra="forbid"``); the object is immutable once validated.
- ``D(settings, **objects)``: the constructor takes the validated ``D.Settings`` object (``None`` means every
  default, for drivers without a required setting) and the in-process objects it needs (``clock``, ``world``,
  ``transport``, ...) as keyword-only arguments. In-process objects are never settings: a rig file cannot
  express them.
- ``create()`` (runtime/hal/registry.py) validates a rig-file mapping against ``D.Settings`` once, and
  ``config check`` validates through the same model.
"""

from __future__ import annotations

from typing import Annotated, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from .hand import SafeMode


class DriverSettings(BaseModel):
    """Base of every driver's ``Settings``: unknown keys refused, no NaN or infinite number, immutable once
    validated."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


#: ``strict`` of every device: what a malformed command does (docs/hal.md, "Bad input, in one place").
StrictSetting = Annotated[
    bool,
    Field(description="raise CommandRejected for a malformed command (default: count it, re-send the last good one)"),
]

#: ``safe_mode`` of every hand (docs/hal.md, "Safe actions").
SafeModeSetting = Annotated[
    SafeMode,
    Field(description="safe action: open (to fully open at the force floor), hold (measured positions), zero_torque"),
]

S = TypeVar("S", bound=DriverSettings)


def accept_settings(model: type[S], settings: S | None, driver: str) -> S:
    """What a driver constructor does with its ``settings`` argument: ``None`` gives every default, an instance of
    ``model`` is used as it is, anything else (a dict, a string) is a ``TypeError`` saying how to pass it."""
    if settings is None:
        return model()
    if not isinstance(settings, model):
        name = f"{model.__qualname__}"
        raise TypeError(
            f"{driver} takes a {name} object, got {type(settings).__name__}: build it with {name}(key=value, ...), "
            "or pass a rig-file mapping to teleimpedance.runtime.hal.create(kind, driver, settings)"
        )
    return settings
