"""``MediaPipeTracker`` (``driver = "mediapipe"``): a webcam tracked by MediaPipe, as a :class:`SkeletonTracker`.

``configure()`` creates the :class:`~.frame_ring.FrameRing`, starts the device host
(``<python> drivers/mediapipe/run_host.py``: the tracker environment's interpreter, ``.venv-tracker`` made by
``make tracker-env``) and waits, bounded by ``connect_timeout_s`` (importing mediapipe and building its graphs
takes a few seconds), until the host streams. ``read()`` then only copies the newest slot out of the ring: it
never blocks, never touches the camera and never starts a thread, so it is safe on the control loop.

What must hold:
- Frames arrive in order, each once at most, numbered by the host (``seq``); a read with no new frame returns the
  previous one flagged stale (the HAL base). The joints are in the Kinect's camera axes with the origin at the
  hips (a single camera measures no depth origin; :mod:`.landmarks`).
- A host that failed (state ``failed``) or exited puts the device in ``error`` and the read raises
  :class:`DeviceUnavailable` with the host's reason; one that stops heart-beating for ``host_timeout_s`` (hung)
  likewise; a video that ended (``loop = false``) is reported the same way, as ended.
- The tracker environment missing is a :class:`DeviceUnavailable` at ``configure()`` that says to run
  ``make tracker-env``.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
import weakref
from pathlib import Path

import numpy as np
from pydantic import Field

from teleimpedance.runtime.hal import (
    DeviceUnavailable,
    DriverSettings,
    SkeletonFrame,
    SkeletonTracker,
    StrictSetting,
    empty_frame,
)
from teleimpedance.runtime.hal.settings import accept_settings

from ..shm_ring import stop_host
from .frame_ring import FrameRing, HostState
from .host import HostConfig

HERE = Path(__file__).resolve().parent
RUN_HOST = HERE / "run_host.py"
#: The repository's tracker environment (an editable install: drivers/ is in the repository).
DEFAULT_PYTHON = HERE.parents[1] / ".venv-tracker" / "bin" / "python"
#: Overrides ``python`` when set (a tracker environment elsewhere, an installed teleimpedance).
PYTHON_ENV_VAR = "TELEIMPEDANCE_TRACKER_PYTHON"


def tracker_python(setting: str = "") -> Path:
    """The tracker environment's interpreter: the setting, else ``$TELEIMPEDANCE_TRACKER_PYTHON``, else the
    repository's ``.venv-tracker``."""
    return Path(setting or os.environ.get(PYTHON_ENV_VAR) or DEFAULT_PYTHON)


class MediaPipeTracker(SkeletonTracker):
    """A camera read by OpenCV and tracked by MediaPipe in a device host (see the module docstring)."""

    class Settings(DriverSettings):
        camera: int | str = Field(0, description="camera index (/dev/videoN) or a video file / URL OpenCV opens")
        width: int = Field(640, gt=0, le=4096, description="requested camera frame width, pixels")
        height: int = Field(480, gt=0, le=4096, description="requested camera frame height, pixels")
        fps: float = Field(30.0, gt=0, le=240, description="requested camera frame rate (and the nominal rate), Hz")
        mirrored: bool = Field(False, description="the camera delivers a mirror image (swap left and right)")
        realtime: bool = Field(True, description="video files: pace them to fps (false: as fast as inference runs)")
        loop: bool = Field(
            False, description="video files: start again at the end (false: the device fails at the end)"
        )
        hands: bool = Field(True, description="run the hand landmarker (hand states need it)")
        min_detection_confidence: float = Field(0.5, gt=0, lt=1, description="MediaPipe detection threshold")
        min_tracking_confidence: float = Field(0.5, gt=0, lt=1, description="MediaPipe tracking threshold")
        python: str = Field(
            "",
            description="the tracker environment's python; empty = $TELEIMPEDANCE_TRACKER_PYTHON or "
            "<repository>/.venv-tracker/bin/python (make tracker-env)",
        )
        connect_timeout_s: float = Field(60.0, gt=0, description="how long configure() waits for the host to stream")
        host_timeout_s: float = Field(3.0, gt=0, description="heartbeat age after which the host counts as hung, s")
        ring_capacity: int = Field(8, ge=2, le=1024, description="frames the shared-memory ring holds (power of 2)")
        strict: StrictSetting = False

    def __init__(self, settings: Settings | None = None) -> None:
        cfg = accept_settings(self.Settings, settings, "MediaPipeTracker")
        if cfg.ring_capacity & (cfg.ring_capacity - 1):
            raise ValueError(f"ring_capacity must be a power of two, got {cfg.ring_capacity}")
        super().__init__(rate_hz=cfg.fps, strict=cfg.strict)
        self.settings = cfg
        self._ring: FrameRing | None = None
        self._process: subprocess.Popen | None = None
        self._finalizer: weakref.finalize | None = None
        self._host_timeout_ns = int(cfg.host_timeout_s * 1e9)
        self._last: SkeletonFrame | None = None

    def host_config(self) -> HostConfig:
        s = self.settings
        return HostConfig(
            camera=s.camera,
            width=s.width,
            height=s.height,
            fps=s.fps,
            mirrored=s.mirrored,
            realtime=s.realtime,
            loop=s.loop,
            min_detection_confidence=s.min_detection_confidence,
            min_tracking_confidence=s.min_tracking_confidence,
            hands=s.hands,
        )

    # ------------------------------------------------------------- lifecycle
    def _on_configure(self) -> None:
        self._shutdown_host()
        python = tracker_python(self.settings.python)
        if not python.exists():
            raise DeviceUnavailable(
                f"{self._name()}: the tracker environment's python {python} does not exist; run `make tracker-env` "
                f"(or set python = / ${PYTHON_ENV_VAR} to one that has mediapipe 0.10.21)"
            )
        self._ring = FrameRing.create(self.settings.ring_capacity)
        self._last = None
        cmd = [
            str(python),
            str(RUN_HOST),
            "--ring",
            self._ring.name,
            "--config",
            json.dumps(self.host_config().to_dict()),
            "--parent-pid",
            str(os.getpid()),
        ]
        self._process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL)
        self._finalizer = weakref.finalize(self, stop_host, self._process, self._ring, 5.0)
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
                message = self._ring.last_error()
                self._shutdown_host()
                raise DeviceUnavailable(
                    f"{self._name()}: the tracker host was not streaming within {self.settings.connect_timeout_s:g} s "
                    f"(state {state.name.lower()}{', last error: ' + message if message else ''}); check the camera "
                    "or raise connect_timeout_s"
                )
            time.sleep(0.02)

    def _on_finalize(self) -> None:
        self._shutdown_host()

    def _shutdown_host(self) -> None:
        if self._finalizer is not None:
            self._finalizer()  # runs _shutdown once
        self._finalizer = None
        self._process = None
        self._ring = None

    def _host_failure(self) -> str | None:
        """Why the host is gone (failed, ended, exited), or ``None`` while it runs: one header load and one
        non-blocking ``waitpid``."""
        assert self._ring is not None and self._process is not None
        state = int(self._ring.header["host_state"])
        code = self._process.poll()
        if state not in (HostState.FAILED, HostState.ENDED) and code is None:
            return None
        if state == HostState.ENDED:
            return f"the video {self.settings.camera!r} ended (set loop = true to play it again)"
        reason = (self._ring.last_error() or "no reason left in the ring") if state == HostState.FAILED else None
        if code is not None:
            exit_text = f"exit code {code}" if code >= 0 else f"killed by signal {-code}"
            reason = f"{reason} ({exit_text})" if reason else exit_text
        return f"the tracker host {'failed' if state == HostState.FAILED else 'exited'}: {reason}"

    def status(self) -> dict:
        """Host state and counters (for status displays; not for the loop)."""
        if self._ring is None:
            return {"host_state": "not running"}
        return self._ring.status()

    # ----------------------------------------------------------------- reads
    def _read_raw(self) -> SkeletonFrame:
        ring = self._ring
        if ring is None:
            raise DeviceUnavailable(f"{self._name()}: no tracker host is running; call configure()")
        failure = self._host_failure()
        if failure is not None:
            message = f"{self._name()}: {failure}; call configure() to restart it"
            self.fail(message)
            raise DeviceUnavailable(message)
        if time.monotonic_ns() - int(ring.header["heartbeat_ns"]) > self._host_timeout_ns:
            message = (
                f"{self._name()}: the tracker host stopped responding (no heartbeat for "
                f"{self.settings.host_timeout_s:g} s); call configure() to restart it"
            )
            self.fail(message)
            raise DeviceUnavailable(message)
        slot = ring.read_newest()
        if slot is None:
            if self._last is not None:
                return self._last
            return empty_frame(time.monotonic_ns())  # no frame published yet: nobody in view
        if self._last is not None and int(slot["frame"]) == self._last.seq:
            return self._last
        hands = slot["hands"]
        self._last = SkeletonFrame(
            slot["joints"],
            slot["tracking"].astype(np.int8),
            (int(hands[0]), int(hands[1])),
            int(slot["stamp_ns"]),
            int(slot["frame"]),
        )
        return self._last
