"""The in-memory reference devices go through every contract suite."""

import numpy as np

from teleimpedance.hal_sim import memory

from .harness import Subject


def _memory_hand() -> Subject:
    hand = memory.MemoryHand()
    return Subject(hand, received=lambda: hand.sent[-1].positions if hand.sent else None)


HAND = [("memory", _memory_hand)]


def _memory_emg() -> Subject:
    """A memory EMG whose ``advance`` pushes rate-exact ramp samples (a stand-in acquisition)."""
    emg = memory.MemoryEmg(memory.MemoryEmg.Settings(channels=8, rate_hz=200.0))
    state = {"t": 0, "n": 0}

    def advance(seconds: float) -> None:
        n = round(seconds * emg.rate_hz)
        stamps = state["t"] + (np.arange(n) + 1) * int(1e9 / emg.rate_hz)
        samples = ((np.arange(n)[:, None] + state["n"] + np.arange(8)) % 200) - 100.0
        emg.push(stamps, samples)
        state["t"] = int(stamps[-1]) if n else state["t"]
        state["n"] += n

    return Subject(emg, advance)


EMG = [("memory", _memory_emg)]
STYLUS = [("memory", lambda: Subject(memory.MemoryStylus()))]
GLOVE = [("memory", lambda: Subject(memory.MemoryGlove()))]
ARM = [("memory", lambda: Subject(memory.MemoryArm()))]


def _memory_skeleton() -> Subject:
    """A memory tracker whose ``advance`` injects a new frame of a fixed posture (a stand-in camera)."""
    from teleimpedance.hal_sim.skeleton import REST, body_points
    from teleimpedance.runtime.hal import N_JOINTS, HandShape, SkeletonFrame

    sk = memory.MemorySkeleton()
    joints = body_points(REST, REST)

    def advance(seconds: float) -> None:
        for _ in range(max(1, round(seconds * sk.rate_hz))):
            sk.inject(SkeletonFrame(joints.copy(), np.full(N_JOINTS, 2, np.int8), (HandShape.OPEN,) * 2, 0))

    return Subject(sk, advance)


SKELETON = [("memory", _memory_skeleton)]
