"""MediaPipe skeleton tracker (``driver = "mediapipe"``): a webcam, MediaPipe's pose and hand landmarkers in a
device host of its own environment, frames through shared memory (docs/skeleton.md).

- :mod:`.landmarks`: MediaPipe landmarks → the 25 Kinect joints, hand states from hand landmarks (pure numpy).
- :mod:`.frame_ring`: the shared-memory frame ring between the host and the control process.
- :mod:`.host`: the device host (OpenCV camera, mediapipe), run by :mod:`.run_host` in ``.venv-tracker``.
- :class:`~.tracker.MediaPipeTracker`: the driver, in the project's environment.

Nothing here is imported at package import: the host loads this package in an environment without teleimpedance.
"""
