"""The real tracker: MediaPipe 0.10.21's bundled models in the tracker environment, on a photo a package ships
(scikit-image's ``data.astronaut()``: Eileen Collins, head and shoulders, arms at her sides below the frame; no
hand visible) and on a virtual camera (a video file written by OpenCV, read through ``cv2.VideoCapture`` by the
host, the way it reads a webcam), through the ``skeleton.mediapipe`` driver and its shared-memory ring."""

from __future__ import annotations

import itertools
import json
import os
import signal
import time

import numpy as np
import pytest

from teleimpedance.runtime.hal import JOINT, DeviceUnavailable, HandShape, TrackingState, create, flags
from tests.drivers.mediapipe.conftest import run_in_tracker_env

ASTRONAUT = """
import json, socket, sys
import numpy as np
from skimage import data
from teleimpedance.drivers.mediapipe.host import HostConfig, MediaPipeBody
img = data.astronaut()
def no_network(*a, **k):
    raise OSError("the host tried to open a socket")
socket.socket = no_network  # from here on: the models must come from the wheel, not a hub
out = {}
for name, image, mirrored in (("photo", img, False), ("mirror", np.ascontiguousarray(img[:, ::-1]), True)):
    body = MediaPipeBody(HostConfig(mirrored=mirrored), static=True)
    j, t, h = body.process(image)
    body.close()
    out[name] = {"joints": j.tolist(), "tracking": t.tolist(), "hands": list(h)}
print(json.dumps(out))
"""


def test_the_bundled_models_find_the_astronaut_without_the_network(tracker_env):
    res = run_in_tracker_env(tracker_env, ASTRONAUT)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    photo = out["photo"]
    j, t = np.array(photo["joints"]), np.array(photo["tracking"])
    left, right = j[JOINT["ShoulderLeft"]], j[JOINT["ShoulderRight"]]
    assert t[JOINT["ShoulderLeft"]] == t[JOINT["ShoulderRight"]] == TrackingState.TRACKED
    assert left[0] < right[0]  # her left shoulder is on the sensor's right (−X), facing the camera
    assert 0.25 < np.linalg.norm(left - right) < 0.45  # a person's shoulder width, in metres
    assert j[JOINT["Head"], 1] > j[JOINT["SpineShoulder"], 1] + 0.1 > j[JOINT["SpineBase"], 1]
    assert photo["hands"] == [HandShape.NOT_TRACKED, HandShape.NOT_TRACKED]  # no hand in the photo
    # the mirror image, declared mirrored, gives the same person: the sides swap back (within 5 cm)
    jm = np.array(out["mirror"]["joints"])
    for name in ("ShoulderLeft", "ShoulderRight", "Head", "ElbowLeft"):
        assert np.linalg.norm(jm[JOINT[name]] - j[JOINT[name]]) < 0.05, name


WRITE_VIDEO = """
import sys, cv2, numpy as np
from skimage import data
img = cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR)
out = cv2.VideoWriter(sys.argv[1], cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (512, 512))
assert out.isOpened()
for k in range(60):  # the person sways 40 px left and right
    shift = 20.0 * np.sin(2 * np.pi * k / 60)
    out.write(cv2.warpAffine(img, np.float32([[1, 0, shift], [0, 1, 0]]), (512, 512), borderMode=cv2.BORDER_REPLICATE))
out.release()
"""


@pytest.fixture(scope="module")
def video(tracker_env, tmp_path_factory):
    path = tmp_path_factory.mktemp("camera") / "astronaut.avi"
    res = run_in_tracker_env(tracker_env, WRITE_VIDEO, str(path))
    assert res.returncode == 0 and path.stat().st_size > 10_000, res.stderr[-2000:]
    return path


def _tracker(video, **settings):
    return create("skeleton", "mediapipe", {"camera": str(video), "loop": True, **settings})


def test_frames_from_a_virtual_camera_reach_the_loop_through_the_ring(video):
    sk = _tracker(video)
    sk.configure()
    try:
        frames, stale, latencies, reads, read_ns = [], 0, [], 0, []
        end = time.monotonic() + 4.0
        while time.monotonic() < end:  # a 100 Hz loop
            t0 = time.perf_counter_ns()
            f = sk.read()
            read_ns.append(time.perf_counter_ns() - t0)
            reads += 1
            if f.flags & flags.STALE:
                stale += 1
            elif f.seq:
                frames.append(f)
                latencies.append(time.monotonic_ns() - f.stamp_ns)
            time.sleep(0.01)
        status = sk.status()
    finally:
        sk.finalize()
    assert len(frames) >= 8, (len(frames), status)  # MediaPipe on a loaded 2-core machine: ~5-15 frames/s
    seqs = [f.seq for f in frames]
    assert seqs == sorted(set(seqs)) and stale > 0  # each new frame once, in order; the loop outruns the camera
    stamps = [f.stamp_ns for f in frames]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    for f in frames:
        assert f.tracking[JOINT["ShoulderLeft"]] != TrackingState.NOT_TRACKED
        assert 0.25 < np.linalg.norm(f.joints[JOINT["ShoulderLeft"]] - f.joints[JOINT["ShoulderRight"]]) < 0.45
        assert f.hand_states == (HandShape.NOT_TRACKED, HandShape.NOT_TRACKED)
    # a read copies one slot: it does not wait for the host (a wait is a frame, 50 ms at 20 frames/s). Cold reads
    # beside MediaPipe's inference on the other core have a median near 0.2 ms on this VM (0.21 ms in one CI run)
    assert np.median(read_ns) < 2_000_000
    assert status["host_state"] == "streaming" and status["camera_frames"] >= len(frames)
    assert status["size"] == (512, 512)
    fps = (len(frames) - 1) / ((stamps[-1] - stamps[0]) / 1e9)
    print(
        f"tracker: {fps:.1f} frames/s, capture → read p50 {np.median(latencies) / 1e6:.0f} ms, "
        f"inference mean {status['inference_ns_sum'] / max(status['camera_frames'], 1) / 1e6:.0f} ms"
    )


def test_a_video_that_ends_and_a_killed_host_are_device_errors(video):
    sk = _tracker(video, loop=False, realtime=False)
    sk.configure()
    try:
        end = time.monotonic() + 60
        with pytest.raises(DeviceUnavailable, match="ended"):
            while time.monotonic() < end:
                sk.read()
                time.sleep(0.02)
        assert sk.state == "error"
    finally:
        sk.finalize()
    sk = _tracker(video)
    sk.configure()
    try:
        os.kill(sk._process.pid, signal.SIGKILL)
        sk._process.wait(timeout=10)
        with pytest.raises(DeviceUnavailable, match="killed by signal 9"):
            sk.read()
    finally:
        sk.finalize()


def test_a_camera_that_cannot_be_opened_fails_configure_with_the_hosts_reason(tracker_env, tmp_path):
    sk = create("skeleton", "mediapipe", {"camera": str(tmp_path / "no-such.avi")})
    with pytest.raises(DeviceUnavailable, match="cannot open video"):
        sk.configure()
    assert sk.state == "error"


def test_without_the_tracker_environment_configure_says_how_to_make_it(tmp_path):
    sk = create("skeleton", "mediapipe", {"python": str(tmp_path / "missing" / "python")})
    with pytest.raises(DeviceUnavailable, match="make tracker-env"):
        sk.configure()
