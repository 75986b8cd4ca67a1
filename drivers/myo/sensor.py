"""``MyoSensor`` (``driver = "myo"``): the MYO armband as an :class:`EmgSensor`, read from shared memory.

``configure()`` creates the :class:`~teleimpedance.drivers.myo.ring.EmgRing`, starts the device host process
(:func:`~teleimpedance.drivers.myo.host.host_main`) and waits, bounded by ``connect_timeout_s``, until the host
reports streaming. ``read()`` then only copies new slots out of the ring: it never blocks, never touches BLE
and never starts a thread, so it is safe on the control loop.

What must hold:
- Samples are int8 counts delivered as float64, every one exactly once and in arrival order; samples at
  -128 or 127 are flagged saturated by the HAL base.
- The host's counters become device faults: ``dropped_notification`` (inferred, and only with
  ``round_robin = true``), ``corrupt_notification``, ``ring_overrun`` (the consumer was lapped), counted as
  deltas so nothing is counted twice.
- A host that has failed (state ``failed``) or exited puts the device in ``error`` and the next ``read()``
  raises :class:`DeviceUnavailable` at once, with the host's reason; one that is alive but stops heart-beating
  for ``host_timeout_s`` (hung) does the same after that timeout; a lost armband while the host reconnects is
  *not* an error: reads return no samples and :attr:`link_up` is false (the stiffness task holds, then ramps to
  its safe value).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import weakref
from typing import Any

import numpy as np
from pydantic import Field, field_validator

from teleimpedance.runtime.hal import DeviceUnavailable, DriverSettings, EmgSensor, StrictSetting
from teleimpedance.runtime.hal.settings import accept_settings

from ..shm_ring import stop_host
from . import protocol as P
from .host import HostConfig
from .ring import EmgRing, HostState

_FAULTS = (("dropped_notifications", "dropped_notification"), ("corrupt_notifications", "corrupt_notification"))


class MyoSensor(EmgSensor):
    """Thalmic MYO over BLE through a device-host process."""

    class Settings(DriverSettings):
        address: str | None = Field(
            None, description="MAC (Linux) or UUID (macOS) of the armband; unset = the first one advertising"
        )
        client: str = Field(
            "bleak",
            description='BLE client: "bleak", or "module:factory" (e.g. "teleimpedance.hal_sim.myo_ble:host_client")',
        )
        client_options: dict[str, Any] = Field(
            default_factory=dict, description="keyword arguments for a module:factory client (JSON values)"
        )
        scan_timeout_s: float = Field(10.0, gt=0, description="how long one scan for the armband lasts, s")
        connect_timeout_s: float = Field(20.0, gt=0, description="how long configure() waits for the host to stream, s")
        host_timeout_s: float = Field(2.0, gt=0, description="heartbeat age after which the host counts as dead, s")
        ring_capacity: int = Field(
            8192, ge=2, description="samples the shared-memory ring holds, a power of two (8192: 41 s at 200 Hz)"
        )
        imu: bool = Field(True, description="stream the IMU too")
        round_robin: bool = Field(
            False, description="infer dropped notifications from a strict EMG0..3 rotation (docs/emg.md)"
        )
        stall_timeout_s: float = Field(
            1.0, gt=0, description="connected but no EMG for this long: the host reconnects, s"
        )
        backoff_initial_s: float = Field(0.5, gt=0, description="first reconnect delay, s (doubles per attempt)")
        backoff_max_s: float = Field(10.0, gt=0, description="longest reconnect delay, s")
        strict: StrictSetting = False

        @field_validator("ring_capacity")
        @classmethod
        def _power_of_two(cls, v: int) -> int:
            if v & (v - 1):
                raise ValueError(f"ring_capacity must be a power of two, got {v}")
            return v

    def __init__(self, settings: Settings | None = None) -> None:
        cfg = accept_settings(self.Settings, settings, "MyoSensor")
        super().__init__(
            channels=P.EMG_CHANNELS, rate_hz=P.EMG_RATE_HZ, sample_range=(-128.0, 127.0), strict=cfg.strict
        )
        self.settings = cfg
        self._ring: EmgRing | None = None
        self._process: subprocess.Popen | None = None
        self._finalizer: weakref.finalize | None = None
        self._seen = {name: 0 for name, _ in _FAULTS}
        self._host_timeout_ns = int(cfg.host_timeout_s * 1e9)

    # ------------------------------------------------------------- lifecycle
    def _host_config(self) -> HostConfig:
        s = self.settings
        return HostConfig(
            client=s.client,
            client_options=dict(s.client_options),
            address=s.address,
            scan_timeout_s=s.scan_timeout_s,
            connect_timeout_s=s.connect_timeout_s,
            imu=s.imu,
            round_robin=s.round_robin,
            stall_timeout_s=s.stall_timeout_s,
            backoff_initial_s=s.backoff_initial_s,
            backoff_max_s=s.backoff_max_s,
        )

    def _on_configure(self) -> None:
        self._shutdown_host()
        self._ring = EmgRing.create(self.settings.ring_capacity, P.EMG_CHANNELS)
        self._seen = {name: 0 for name, _ in _FAULTS}
        cmd = [
            sys.executable,
            "-m",
            "teleimpedance.drivers.myo.host",
            "--ring",
            self._ring.name,
            "--config",
            json.dumps(self._host_config().to_dict()),
            "--parent-pid",
            str(os.getpid()),
        ]
        self._process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL)
        self._finalizer = weakref.finalize(self, stop_host, self._process, self._ring)
        deadline = time.monotonic() + self.settings.connect_timeout_s
        unlinked = False
        while True:
            state = HostState(int(self._ring.header["host_state"]))
            if state != HostState.STARTING and not unlinked:
                self._ring.unlink()  # both ends have it mapped: drop the name so a double crash leaks nothing
                unlinked = True
            if state == HostState.STREAMING:
                return
            failure = self._host_failure()
            if failure is not None:
                self._shutdown_host()
                raise DeviceUnavailable(f"{self._name()}: {failure}")
            if time.monotonic() > deadline:
                message = self._ring.status()["last_error"]
                self._shutdown_host()
                address = self.settings.address
                where = f"at address {address}" if address else "advertising the MYO control service"
                raise DeviceUnavailable(
                    f"{self._name()}: no MYO {where} was streaming within {self.settings.connect_timeout_s:g} s"
                    f" (host state {state.name.lower()}{', last error: ' + message if message else ''}); "
                    "wake the armband, close Myo Connect, or set address= / raise connect_timeout_s"
                )
            time.sleep(0.01)

    def _on_finalize(self) -> None:
        self._shutdown_host()

    def _shutdown_host(self) -> None:
        if self._finalizer is not None:
            self._finalizer()  # runs _shutdown once
        self._finalizer = None
        self._process = None
        self._ring = None

    def _host_failure(self) -> str | None:
        """Why the host is gone (it set ``failed``, or its process exited), or ``None`` while it runs.

        Cheap enough for every read: one header load and one non-blocking ``waitpid``.
        """
        failed = int(self._ring.header["host_state"]) == HostState.FAILED
        code = self._process.poll()
        if not failed and code is None:
            return None
        reason = (self._ring.status()["last_error"] or "no reason left in the ring") if failed else None
        if code is not None:
            exit_text = f"exit code {code}" if code >= 0 else f"killed by signal {-code}"
            reason = f"{reason} ({exit_text})" if reason else exit_text
        return f"the MYO device host {'failed' if failed else 'exited'}: {reason}"

    # ----------------------------------------------------------------- reads
    @property
    def link_up(self) -> bool:
        """The host is streaming from a connected armband."""
        ring = self._ring
        return ring is not None and int(ring.header["host_state"]) == HostState.STREAMING

    def status(self) -> dict:
        """Host state, counters, battery and firmware (for status displays; not for the loop).

        ``drop_rule`` says how ``dropped_notifications`` was obtained: ``"round-robin (inferred)"``, or ``"off"``
        (the count stays 0; losses show only as ``long_gaps`` and as gaps in the stamps).
        """
        if self._ring is None:
            return {"host_state": "not running"}
        return {**self._ring.status(), "drop_rule": "round-robin (inferred)" if self.settings.round_robin else "off"}

    def _read_raw(self):
        ring = self._ring
        if ring is None:
            raise DeviceUnavailable(f"{self._name()}: no device host is running; call configure()")
        failure = self._host_failure()
        if failure is not None:
            message = f"{self._name()}: {failure}; call configure() to restart it"
            self.fail(message)
            raise DeviceUnavailable(message)
        if time.monotonic_ns() - int(ring.header["heartbeat_ns"]) > self._host_timeout_ns:
            message = (
                f"{self._name()}: the MYO device host stopped responding "
                f"(no heartbeat for {self.settings.host_timeout_s:g} s); call configure() to restart it"
            )
            self.fail(message)
            raise DeviceUnavailable(message)
        stamps, samples, lost = ring.read_new()
        if lost:
            self.count_fault("ring_overrun", f"{self._name()}: {ring.overrun} samples overwritten before read")
            self.faults["ring_overrun"] += lost - 1
        header = ring.header
        for field, reason in _FAULTS:
            value = int(header[field])
            delta = value - self._seen[field]
            if delta > 0:
                self._seen[field] = value
                self.faults[reason] += delta
                self.last_fault = f"{self._name()}: {value} {reason.replace('_', ' ')}s so far"
        return stamps, samples.astype(np.float64)
