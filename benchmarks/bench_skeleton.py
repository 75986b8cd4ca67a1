"""Operator tracking (issue #14): the space-vector angles per frame, the hand-state switch, the tracker's ring read
beside a plain copy of a frame, and the real MediaPipe tracker end to end on a virtual camera.

    .venv/bin/python benchmarks/bench_skeleton.py [--rounds 7] [--calls 2000] [--e2e-s 20] [--json FILE]

Targets (issue #14): the angle computation ≤ 20 µs per frame (both arms); the tracker host delivers frames to the
loop without blocking it (a read copies one ring slot: compared with ``ndarray.copy()`` of a frame's joints in the
same run). Rounds alternate the measurements so a noisy moment hits all; medians of per-round medians. Beside
them, hot and cold per call (:mod:`teleimpedance.runtime.apps.hot_cold`: each call after a 1 ms sleep).

The end-to-end part (skipped with ``--e2e-s 0`` or without ``.venv-tracker``): the demo of teleoperation by
posture with ``driver = "mediapipe"`` on a video OpenCV wrote (scikit-image's astronaut, swaying), read by the
host through ``cv2.VideoCapture`` at 30 frames/s: the tracker's delivered frame rate, its inference time, and
camera frame → arm command applied on the follower (the frame's capture stamp, CLOCK_MONOTONIC right after
``cap.read()``, to the follower's write of the arms for the command built from it; one host, one clock).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from teleimpedance.drivers.mediapipe.frame_ring import FrameRing
from teleimpedance.drivers.mediapipe.tracker import tracker_python
from teleimpedance.hal_sim.skeleton import SimSkeleton
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.ports import Port
from teleimpedance.tasks.hand_switch import HandSwitch
from teleimpedance.tasks.space_vector import SpaceVectorAngles

REPO = Path(__file__).resolve().parents[1]


def per_call_us(fn, calls: int) -> float:
    clock = time.perf_counter_ns
    t0 = clock()
    for _ in range(calls):
        fn()
    return (clock() - t0) / calls / 1e3


def micro(rounds: int, calls: int) -> dict:
    sk = SimSkeleton(SimSkeleton.Settings(script="teleop", noise_m=0.005, flicker=0.05), clock=VirtualClock())
    sk.configure()
    frames = [sk.make_frame(k) for k in range(300)]
    sv = SpaceVectorAngles()
    switch = HandSwitch(Port("frame"))
    ring = FrameRing.create(8)
    f = frames[100]
    ring.write(f.stamp_ns, f.stamp_ns, f.joints, f.tracking.astype(np.uint8), f.hand_states)
    it = iter(range(10**9))

    def angles():
        sv.compute(frames[next(it) % 300])

    def switching():
        switch.update(frames[next(it) % 300], 0)

    results: dict[str, list[float]] = {"angles": [], "switch": [], "ring_read": [], "copy": []}
    for _ in range(rounds):
        results["angles"].append(per_call_us(angles, calls))
        results["switch"].append(per_call_us(switching, calls))
        results["ring_read"].append(per_call_us(ring.read_newest, calls))
        results["copy"].append(per_call_us(f.joints.copy, calls))
    from teleimpedance.runtime.apps.hot_cold import hot_cold

    out: dict = {k: statistics.median(v) for k, v in results.items()}
    out["hot_cold"] = hot_cold(
        {"angles": angles, "switch": switching, "ring read": ring.read_newest}, hot_calls=calls, cold_calls=300
    )
    ring.close()
    return out


WRITE_VIDEO = """
import sys, cv2, numpy as np
from skimage import data
img = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR)
out = cv2.VideoWriter(sys.argv[1], cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (512, 512))
for k in range(90):
    shift = 20.0 * np.sin(2 * np.pi * k / 90)
    out.write(cv2.warpAffine(img, np.float32([[1, 0, shift], [0, 1, 0]]), (512, 512), borderMode=cv2.BORDER_REPLICATE))
out.release()
"""


def end_to_end(seconds: float) -> dict | None:
    python = tracker_python()
    if seconds <= 0 or not python.exists():
        return None
    from teleimpedance.runtime.apps.demo.supervisor import run_demo

    work = Path(tempfile.mkdtemp(prefix="bench-skeleton-"))
    video = work / "astronaut.avi"
    boot = f"import sys; sys.path.insert(0, {str(REPO / 'drivers' / 'mediapipe')!r}); import run_host\n"
    subprocess.run([str(python), "-c", boot + WRITE_VIDEO, str(video)], check=True, capture_output=True)
    rig = (REPO / "deploy" / "demo-skeleton.toml").read_text()
    rig = rig.replace("127.0.0.1:7447", "127.0.0.1:17447").replace("127.0.0.1:7448", "127.0.0.1:17448")
    start = rig.index("[devices.skeleton]")
    end = rig.index("[devices.right_arm]")
    rig = (
        rig[:start] + f'[devices.skeleton]\nkind = "skeleton"\ndriver = "mediapipe"\n[devices.skeleton.settings]\n'
        f'camera = "{video}"\nloop = true\n\n' + rig[end:]
    )
    rig = rig.replace("command_timeout_ms = 140.0", "command_timeout_ms = 1000.0")  # ~7 frames/s from MediaPipe
    path = work / "rig.toml"
    path.write_text(rig)
    summary = run_demo(str(path), work / "run", seconds, headless=True)
    lat = summary["latency_ms"]
    tracker = (summary.get("master") or {}).get("tracker") or {}
    return {
        "ok": summary["ok"],
        "frames": tracker.get("frames"),
        "seconds": seconds,
        "frames_per_s": (tracker.get("frames") or 0) / seconds,
        "camera_to_arm_p50_ms": lat["camera_to_arm_p50"],
        "camera_to_arm_p99_ms": lat["camera_to_arm_p99"],
        "camera_to_arm_count": lat["camera_to_arm_count"],
        "run_dir": str(work / "run"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--e2e-s", type=float, default=20.0, help="seconds of the real-tracker demo (0: skip)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    m = micro(args.rounds, args.calls)
    print(f"load average {os.getloadavg()[0]:.1f}")
    print(f"space-vector angles, both arms, per frame : {m['angles']:7.2f} µs  (target ≤ 20 µs)")
    print(f"hand-state switch, per frame               : {m['switch']:7.2f} µs")
    print(f"tracker ring read of the newest frame      : {m['ring_read']:7.2f} µs")
    print(f"  beside ndarray.copy() of a frame's joints: {m['copy']:7.2f} µs  (ratio {m['ring_read'] / m['copy']:.1f})")
    from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report

    print(hot_cold_report("per call, hot (back to back) and cold (after one 1 ms loop period):", m["hot_cold"]))
    e2e = end_to_end(args.e2e_s)
    if e2e is not None:
        print(
            f"real tracker (MediaPipe on a virtual camera, {e2e['seconds']:g} s): {e2e['frames_per_s']:.1f} frames/s, "
            f"camera → arm applied p50 {e2e['camera_to_arm_p50_ms']:.0f} ms, p99 {e2e['camera_to_arm_p99_ms']:.0f} ms "
            f"({e2e['camera_to_arm_count']} commands; ok {e2e['ok']})"
        )
    else:
        print("real tracker: skipped (--e2e-s 0, or no .venv-tracker: make tracker-env)")
    if args.json:
        Path(args.json).write_text(json.dumps({"micro_us": m, "end_to_end": e2e, "load": os.getloadavg()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
