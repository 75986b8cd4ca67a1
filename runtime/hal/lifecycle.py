"""The device lifecycle every HAL device shares (ros2_control's model).

States and allowed transitions::

    unconfigured --configure()--> inactive --activate()--> active
    active --deactivate()--> inactive            (safe action runs first)
    any --finalize()--> finalized                (safe action runs if the device was active)
    any --fail(reason)--> error                  (safe action runs; configure() may recover)
    error --fail(reason)--> error                (nothing: counted and acted on when it failed)

What must hold:
- ``read()`` is allowed in ``inactive`` and ``active``; otherwise :class:`DeviceNotReady`.
- ``write()`` is allowed only in ``active``; otherwise :class:`DeviceNotActive`.
- A transition that raises leaves the device in ``error`` with the safe action run, never half-way.
- Faults from bad commands or readings are counted in :attr:`Device.faults` by reason, never lost; a reading
  that cannot be repaired (wrong shape) is counted as ``reading_malformed`` and raises :class:`DeviceFault`.

Subclasses implement the ``_on_*`` hooks and :meth:`_safe_action`; they never touch ``_state`` directly.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import ClassVar, Literal, NoReturn

from pydantic import BaseModel

from .errors import CommandRejected, DeviceError, DeviceFault, DeviceNotActive, DeviceNotReady, LifecycleError

State = Literal["unconfigured", "inactive", "active", "finalized", "error"]
STATES: tuple[State, ...] = ("unconfigured", "inactive", "active", "finalized", "error")


class Device:
    """Common lifecycle, fault counting and safe action of every device kind."""

    #: Device kind (``"hand"``, ``"emg"``, ``"stylus"``, ``"glove"``, ``"arm"``); set by the kind's ABC.
    kind: ClassVar[str] = ""
    #: Driver type name as used in rig files (``"sim"``, ``"inspire-serial"``); set by the registry.
    driver: ClassVar[str] = ""
    #: The rig-file settings of the driver (a :class:`~.settings.DriverSettings`); every registered driver has one.
    Settings: ClassVar[type[BaseModel]]
    #: What the device can do (e.g. ``{"position", "force_limited_position", "torque"}`` for a hand).
    capabilities: frozenset[str] = frozenset()

    def __init__(self, *, strict: bool = False) -> None:
        self._state: State = "unconfigured"
        self.strict = strict
        self.faults: Counter[str] = Counter()
        self.last_fault: str | None = None
        self.error_reason: str | None = None

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> State:
        return self._state

    @property
    def is_active(self) -> bool:
        return self._state == "active"

    # ------------------------------------------------------------ transitions
    def configure(self) -> None:
        """Bring communication up so that state is readable: unconfigured/error → inactive."""
        self._transition(("unconfigured", "error"), "inactive", self._on_configure)

    def activate(self) -> None:
        """Start accepting commands: inactive → active."""
        self._transition(("inactive",), "active", self._on_activate)

    def deactivate(self) -> None:
        """Stop accepting commands after running the safe action: active → inactive."""
        if self._state != "active":
            raise LifecycleError(f"{self._name()}: deactivate() needs state 'active', it is '{self._state}'")
        self._run_safe_action()
        self._transition(("active",), "inactive", self._on_deactivate)

    def finalize(self) -> None:
        """Release every resource: any state → finalized. Idempotent."""
        if self._state == "finalized":
            return
        if self._state == "active":
            self._run_safe_action()
        try:
            self._on_finalize()
        finally:
            self._state = "finalized"

    def fail(self, reason: str) -> None:
        """Enter the error state: run the safe action (best effort) and remember why. On a device already in
        error it changes nothing: a driver that failed itself and raised, then failed again by its supervisor,
        is one failure (one ``device_error``, the first reason)."""
        if self._state == "error":
            return
        self.error_reason = reason
        self.count_fault("device_error", reason)
        if self._state in ("active", "inactive"):
            self._run_safe_action()
        self._state = "error"

    # ------------------------------------------------------------- faults
    def count_fault(self, reason: str, message: str) -> None:
        """Count a fault by reason and keep the newest message for reports."""
        self.faults[reason] += 1
        self.last_fault = message

    def _reject(self, exc: Exception, what: str = "command") -> None:
        """A malformed command: count it; in strict mode raise :class:`CommandRejected` instead of going on."""
        message = f"{self._name()}: {what} rejected: {exc}"
        self.count_fault("command_rejected", message)
        if self.strict:
            raise CommandRejected(message) from exc

    def _malformed_reading(self, exc: Exception) -> NoReturn:
        """A reading that cannot be repaired (wrong length or shape): count it and raise :class:`DeviceFault`."""
        message = (
            f"{self._name()}: malformed reading from the driver: {exc}; "
            "check the driver's frame decoding or the link, then configure() again"
        )
        self.count_fault("reading_malformed", message)
        raise DeviceFault(message) from exc

    # ------------------------------------------------------------- guards
    def _require_readable(self) -> None:
        if self._state not in ("inactive", "active"):
            raise DeviceNotReady(
                f"{self._name()}: read() needs state 'inactive' or 'active', it is '{self._state}'; "
                "call configure() first"
            )

    def _require_active(self) -> None:
        if self._state != "active":
            raise DeviceNotActive(
                f"{self._name()}: write() needs state 'active', it is '{self._state}'; call activate() first"
            )

    # ------------------------------------------------------------- hooks
    def _on_configure(self) -> None:
        """Open communication; raise :class:`DeviceError` if the device does not answer."""

    def _on_activate(self) -> None:
        """Prepare to accept commands (enable motors, start streams)."""

    def _on_deactivate(self) -> None:
        """Stop accepting commands (called after the safe action)."""

    def _on_finalize(self) -> None:
        """Close communication and release resources."""

    def _safe_action(self) -> None:
        """Put the device in its safe state (open hand, zero torque, zero force). Must not raise."""

    # ------------------------------------------------------------- helpers
    def _name(self) -> str:
        return f"{self.kind}/{self.driver or type(self).__name__}"

    def _run_safe_action(self) -> None:
        try:
            self._safe_action()
        except Exception as exc:  # the safe action must never mask the original problem
            self.count_fault("safe_action_failed", f"{self._name()}: safe action failed: {exc!r}")

    def _transition(self, allowed: tuple[State, ...], target: State, hook: Callable[[], None]) -> None:
        if self._state not in allowed:
            names = " or ".join(repr(s) for s in allowed)
            raise LifecycleError(f"{self._name()}: cannot go to '{target}' from '{self._state}' (needs {names})")
        try:
            hook()
        except DeviceError as exc:
            self.fail(str(exc))
            raise
        except Exception as exc:
            self.fail(f"{type(exc).__name__}: {exc}")
            raise DeviceError(f"{self._name()}: {target} failed: {exc}") from exc
        self._state = target
