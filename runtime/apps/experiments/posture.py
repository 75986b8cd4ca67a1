"""Teleoperation by posture in lockstep: the daemons' task objects in one process, recorded as the recorder would.

:func:`record_trial` runs the simulated Kinect operator (``hal_sim/skeleton.py``, script ``teach`` by default:
switch on, one push-down, switch off) through the master's tasks
(:class:`~teleimpedance.tasks.space_vector.SpaceVectorAngles`, :class:`~teleimpedance.tasks.hand_switch.HandSwitch`)
into the follower's :class:`~teleimpedance.tasks.arm_pair_follower.ArmPairFollower` on two simulated arms, on one
virtual clock, and writes the ``joint_command`` and ``joint_state`` messages a ``teleimpedance record`` of the
two daemons would hold (wire encoding, log time = the loop's time) into an MCAP file. ``teleimpedance learn
motion`` then learns from it like from a real recording (docs/learning.md): the joint-space demonstrations of
the paper's §6.2, with per-trial time scaling so that DTW has something to align.

What must hold: the same tasks as the daemons (only the transport is replaced by the port between them); the
recording's engaged span starts and ends at the hand-state switch's events.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleimpedance.hal_sim.arm import SimArm
from teleimpedance.hal_sim.skeleton import SimSkeleton
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.ports import FixedAuthority, Port
from teleimpedance.runtime.transport import keys, wire
from teleimpedance.tasks.arm_pair_follower import ArmPairFollower, PairTarget
from teleimpedance.tasks.hand_switch import HandSwitch
from teleimpedance.tasks.space_vector import SpaceVectorAngles


@dataclass(frozen=True)
class TrialResult:
    path: Path
    frames: int
    events: list[tuple[float, str]]  # (loop time s, "on" | "off")
    duration_s: float


def record_trial(
    path: str | Path,
    *,
    script: str = "teach",
    time_scale: float = 1.0,
    seed: int = 0,
    noise_m: float = 0.005,
    flicker: float = 0.05,
    rate_hz: int = 500,
    state_rate_hz: int = 100,
    rig: str = "sim",
) -> TrialResult:
    """One trial recorded into ``path`` (see the module docstring)."""
    from teleimpedance.runtime.apps.recorder import McapSink

    if rate_hz % state_rate_hz:
        raise ValueError("state_rate_hz must divide rate_hz")
    clock = VirtualClock()
    tracker = SimSkeleton(
        SimSkeleton.Settings(script=script, time_scale=time_scale, seed=seed, noise_m=noise_m, flicker=flicker),
        clock=clock,
    )
    arms = (SimArm(SimArm.Settings(table=False), clock=clock), SimArm(SimArm.Settings(table=False), clock=clock))
    for device in (tracker, *arms):
        device.configure()
    for arm in arms:
        arm.activate()
    angles = SpaceVectorAngles(tracker)
    switch = HandSwitch(angles.frame)
    posture_in, events_in = angles.posture.reader(), switch.events.reader()
    command: Port[PairTarget] = Port("command")
    follower = ArmPairFollower(arms, command=command, authority=FixedAuthority(), clock=clock.now_ns)
    sink = McapSink(path, "wire")
    cmd_key, state_key = keys.key(rig, "master", "joint_command"), keys.key(rig, "follower", "joint_state")
    period_ns, every = round(1e9 / rate_hz), rate_hz // state_rate_hz
    ticks = int((tracker.script.duration + 1.0) * rate_hz)
    events: list[tuple[float, str]] = []
    frames = cmd_seq = applied_seq = 0
    cmd_source = 0
    try:
        for tick in range(ticks):
            now = clock.now_ns()
            angles.step(now, 1 / rate_hz)
            switch.step(now, 1 / rate_hz)
            event = events_in.take()
            if event is not None:
                events.append((now / 1e9, event))
            posture = posture_in.take()
            if posture is not None:
                frames += 1
                g = switch.grippers
                msg = wire.JointCommandMsg(
                    right=posture.joints[0],
                    left=posture.joints[1],
                    grippers=(g[0], g[1]),
                    angles=posture.angles.ravel(),
                    engaged=switch.engaged,
                    tracked=(wire.TRACKED_RIGHT_ARM if posture.tracked[0] else 0)
                    | (wire.TRACKED_LEFT_ARM if posture.tracked[1] else 0),
                    frame_seq=posture.seq,
                    source_ns=posture.stamp_ns,
                )
                cmd_seq += 1
                sink.write_sample(cmd_key, wire.encode(msg, source=1, seq=cmd_seq, send_ns=now), now)
                command.write(PairTarget(posture.joints.copy(), (g[0], g[1]), switch.engaged), now)
                cmd_source = posture.stamp_ns
            applied_before = follower.applied.count
            follower.step(now, 1 / rate_hz)
            if follower.applied.count != applied_before:
                applied_seq = cmd_seq
            if tick % every == 0 and follower.state.value is not None:
                r, lf = follower.state.value
                state = wire.JointStateMsg(
                    right=r.joints,
                    left=lf.joints,
                    right_target=follower.targets[0],
                    left_target=follower.targets[1],
                    grippers=(r.gripper or 0.0, lf.gripper or 0.0),
                    stamp_ns=r.stamp_ns,
                    engaged=follower.engaged,
                    mode=wire.FollowerMode.ACTIVE,
                    safe_reason=wire.SafeReason.NONE,
                    cmd_seq=applied_seq,
                    cmd_source_ns=cmd_source,
                    cmd_applied_ns=follower.applied.stamp_ns,
                )
                sink.write_sample(state_key, wire.encode(state, source=2, seq=tick // every + 1, send_ns=now), now)
            clock.advance(period_ns)
    finally:
        sink.close()
        for device in (tracker, *arms):
            device.finalize()
    return TrialResult(Path(path), frames, events, ticks / rate_hz)


def record_trials(
    out_dir: str | Path, trials: int, *, seed: int = 0, time_spread: float = 0.2, **kw
) -> list[TrialResult]:
    """``trials`` trials into ``out_dir/trial_NN.mcap``, each time-scaled by U(1 − spread, 1 + spread)."""
    rng = np.random.default_rng(seed)
    out = Path(out_dir)
    return [
        record_trial(
            out / f"trial_{k:02d}.mcap",
            time_scale=float(rng.uniform(1 - time_spread, 1 + time_spread)),
            seed=seed + k,
            **kw,
        )
        for k in range(trials)
    ]
