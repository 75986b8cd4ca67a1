"""The MediaPipe device host: a camera read with OpenCV, MediaPipe's pose and hand landmarkers, frames to the ring.

Runs in the tracker environment (``.venv-tracker``, ``make tracker-env``: mediapipe 0.10.21 with its bundled
models, numpy < 2), started by :class:`~teleimpedance.drivers.mediapipe.tracker.MediaPipeTracker` as
``<tracker python> drivers/mediapipe/run_host.py --ring NAME --config JSON --parent-pid PID``. teleimpedance is
not installed there; ``run_host.py`` loads this folder as the package ``teleimpedance.drivers.mediapipe`` (this
module imports nothing outside it but numpy, OpenCV and mediapipe).

Each turn of the loop: ``cap.read()`` (blocks until the camera's next frame), ``stamp_ns = time.monotonic_ns()``
right after it returns (CLOCK_MONOTONIC: the control process's clock), BGR → RGB, :class:`MediaPipeBody`
(pose, then hands; :mod:`.landmarks` maps them to the Kinect's 25 joints and hand states), one ring slot, the
heartbeat. A video file (``camera`` a path) is paced to its frame rate (``realtime``) and looped or ended.

The models: ``mp.solutions.pose.Pose(model_complexity=1)`` uses ``pose_landmark_full.tflite`` and
``pose_detection.tflite``, ``mp.solutions.hands.Hands(model_complexity=1)`` ``hand_landmark_full.tflite`` and
``palm_detection_full.tflite``: all four are inside the 0.10.21 wheel, so nothing is downloaded (complexity 0
and 2 of Pose would download a model at run time: refused by the driver's settings).

What must hold: the host exits by itself within one frame of ``stop_requested`` or of its parent dying; every
failure ends up in the ring's state and ``last_error`` (never only on stderr); the heartbeat advances at least
once per frame while the process is alive.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import landmarks as lm
from .frame_ring import FrameRing, HostState


@dataclass
class HostConfig:
    camera: int | str = 0  # a device index (/dev/videoN) or a path / URL OpenCV opens
    width: int = 640
    height: int = 480
    fps: float = 30.0
    mirrored: bool = False
    realtime: bool = True  # video files: one frame per 1/fps s (a camera paces itself)
    loop: bool = False  # video files: start again at the end (else the host reports ENDED)
    model_complexity: int = 1
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    max_hands: int = 2
    hands: bool = True  # run the hand landmarker (the hand states need it)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class MediaPipeBody:
    """MediaPipe's pose and hand landmarkers on RGB images → Kinect joints, tracking states and hand states."""

    def __init__(self, cfg: HostConfig, *, static: bool = False) -> None:
        import mediapipe as mp  # the tracker environment only

        if cfg.model_complexity != 1:
            raise ValueError("model_complexity must be 1: only the full pose model ships in the mediapipe wheel")
        self.cfg = cfg
        self.pose = mp.solutions.pose.Pose(
            static_image_mode=static,
            model_complexity=1,
            smooth_landmarks=not static,
            min_detection_confidence=cfg.min_detection_confidence,
            min_tracking_confidence=cfg.min_tracking_confidence,
        )
        self.hands = (
            mp.solutions.hands.Hands(
                static_image_mode=static,
                max_num_hands=cfg.max_hands,
                model_complexity=1,
                min_detection_confidence=cfg.min_detection_confidence,
                min_tracking_confidence=cfg.min_tracking_confidence,
            )
            if cfg.hands
            else None
        )

    def process(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
        """``(joints (25, 3), tracking (25,) uint8, (left, right) hand states)`` of one RGB image (H, W, 3) uint8."""
        pose = self.pose.process(rgb)
        if pose.pose_world_landmarks is None:
            return lm.kinect_frame(None, None)
        world = np.array([(p.x, p.y, p.z) for p in pose.pose_world_landmarks.landmark])
        vis = np.array([p.visibility for p in pose.pose_world_landmarks.landmark])
        image = np.array([(p.x, p.y) for p in pose.pose_landmarks.landmark])
        hands: list[np.ndarray | None] = [None, None]
        if self.hands is not None:
            found = self.hands.process(rgb)
            if found.multi_hand_landmarks:
                wrists = [np.array([h.landmark[0].x, h.landmark[0].y]) for h in found.multi_hand_landmarks]
                sides = lm.match_hands(image, wrists, self.cfg.mirrored)
                for side, hw in zip(sides, found.multi_hand_world_landmarks, strict=True):
                    if side is not None:
                        hands[side] = np.array([(p.x, p.y, p.z) for p in hw.landmark])
        return lm.kinect_frame(world, vis, (hands[0], hands[1]), mirrored=self.cfg.mirrored)

    def close(self) -> None:
        self.pose.close()
        if self.hands is not None:
            self.hands.close()


def _open(cfg: HostConfig):
    import cv2

    source = cfg.camera
    cap = cv2.VideoCapture(source)
    if not cap.isOpened():
        what = f"camera {source}" if isinstance(source, int) else f"video {source!r}"
        raise OSError(f"OpenCV cannot open {what}")
    if isinstance(source, int):
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, cfg.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cfg.height)
        cap.set(cv2.CAP_PROP_FPS, cfg.fps)
    return cap


def _alive(parent_pid: int | None) -> bool:
    return parent_pid is None or os.getppid() == parent_pid


def run_host(ring: FrameRing, cfg: HostConfig, parent_pid: int | None = None) -> None:
    """The loop (see the module docstring); returns when asked to stop, orphaned, or at the end of a video."""
    import cv2

    ring.set_state(HostState.LOADING)
    ring.heartbeat(time.monotonic_ns())
    body = MediaPipeBody(cfg)
    cap = _open(cfg)
    is_file = not isinstance(cfg.camera, int)
    h = ring.header
    h["camera_fps"] = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    h["width"], h["height"] = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    period_ns = round(1e9 / cfg.fps)
    next_ns = time.monotonic_ns()
    failures_in_a_row = 0
    ring.set_state(HostState.STREAMING)
    try:
        while not h["stop_requested"]:
            ring.heartbeat(time.monotonic_ns())
            if not _alive(parent_pid):
                break  # orphaned: nobody will read the ring or ask us to stop
            if is_file and cfg.realtime:
                delay = next_ns - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay / 1e9)
                next_ns = max(next_ns + period_ns, time.monotonic_ns() - period_ns)
            ok, bgr = cap.read()
            stamp = time.monotonic_ns()
            if not ok:
                if is_file:
                    if cfg.loop and h["camera_frames"] > 0:
                        cap.release()
                        cap = _open(cfg)
                        continue
                    ring.set_state(HostState.ENDED)
                    return
                h["read_failures"] = int(h["read_failures"]) + 1
                failures_in_a_row += 1
                ring.set_error(f"camera {cfg.camera}: read failed ({failures_in_a_row} in a row)")
                if failures_in_a_row >= 30:
                    raise OSError(f"camera {cfg.camera} delivered no frame 30 times in a row: unplugged?")
                time.sleep(0.01)
                continue
            failures_in_a_row = 0
            h["camera_frames"] = int(h["camera_frames"]) + 1  # python ints: numpy 1 turns u64 + int into float
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            t0 = time.perf_counter_ns()
            joints, tracking, hands = body.process(rgb)
            took = time.perf_counter_ns() - t0
            h["inference_ns_sum"] = int(h["inference_ns_sum"]) + took
            h["inference_ns_max"] = max(int(h["inference_ns_max"]), took)
            if tracking.any():
                h["bodies"] = int(h["bodies"]) + 1
            ring.write(stamp, time.monotonic_ns(), joints, tracking, hands)
    finally:
        cap.release()
        body.close()
    ring.set_state(HostState.STOPPED)


def host_main(ring_name: str, config: dict[str, Any], parent_pid: int | None = None) -> None:
    ring = FrameRing.attach(ring_name)
    try:
        run_host(ring, HostConfig(**config), parent_pid)
    except BaseException as exc:  # the consumer learns about it through the ring, not through stderr
        ring.set_error(f"tracker host failed: {type(exc).__name__}: {exc}")
        ring.set_state(HostState.FAILED)
        raise
    finally:
        ring.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="run_host.py",
        description="MediaPipe skeleton tracker host (started by the skeleton.mediapipe driver; not run by hand)",
    )
    parser.add_argument("--ring", required=True, help="shared-memory name of the FrameRing")
    parser.add_argument("--config", required=True, help="HostConfig as JSON")
    parser.add_argument("--parent-pid", type=int, default=None, help="exit when this process is gone")
    args = parser.parse_args(argv)
    host_main(args.ring, json.loads(args.config), args.parent_pid)
    return 0


if __name__ == "__main__":
    sys.exit(main())
