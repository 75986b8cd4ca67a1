"""Simulation speed of the MuJoCo hand with one object at a 1 ms physics step, as a real-time factor.

    .venv/bin/python benchmarks/bench_sim.py [--object soft_bottle] [--seconds 2] [--repeats 5] [--json FILE]

Each repeat closes the hand on the object (from open, so contacts form during the run) and times
``seconds`` of simulated grasp in five set-ups, back to back so a noisy moment hits all of them:

- ``physics``: bare ``mj_step``s with constant motor torques (the MuJoCo floor);
- ``torque`` / ``position`` / ``force_limited``: ``SimWorld.step`` with the SimHand firmware in that mode;
- ``device_loop``: what a lockstep experiment does per 1 ms tick: ``hand.read()``, ``hand.write()`` of a
  torque command, one world step.

Beside them, hot and cold per call (:mod:`teleimpedance.runtime.apps.hot_cold`): ``mj_step``, ``SimWorld.step``
and the device tick, back to back and each after a 1 ms sleep (what the follower's 1 kHz loop sees).

Reported: the median real-time factor (simulated s per wall s) over repeats, with the min and max, and the
median µs per step. Target (issue #3): at least 10x for the hand and one object at 1 ms; it applies to the
simulation itself (the three firmware modes). ``device_loop`` is reported beside it to show what the HAL's
``read``/``write`` add per tick (most of it the base class's validation), which an experiment also pays.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import mujoco
import numpy as np

from teleimpedance.hal_sim.hand import SimHand
from teleimpedance.hal_sim.objects import OBJECT_NAMES
from teleimpedance.runtime.apps.hot_cold import hot_cold, report
from teleimpedance.runtime.hal import HandCommand

TARGET_RTF = 10.0
GRASP = np.deg2rad([110, 110, 110, 110, 45, 60])
MODES = ("physics", "torque", "position", "force_limited", "device_loop")


def run_mode(mode: str, obj: str, seconds: float) -> float:
    """Wall seconds for ``seconds`` of simulated grasp in ``mode``."""
    hand = SimHand(SimHand.Settings(object=obj))
    hand.configure()
    hand.activate()
    world = hand.world
    n = round(seconds / world.timestep)
    # the fingers close on the object; the thumb is left unloaded (0.1 N·m pushed it ~12 mrad past its stop, so
    # every read took the HAL's repair path and device_loop timed that instead of a clean read)
    torques = np.array([0.08, 0.08, 0.08, 0.08, 0.0, 0.0])
    if mode in ("physics", "torque", "device_loop"):
        hand.write(HandCommand(np.zeros(6), torques=torques))
    elif mode == "position":
        hand.write(HandCommand(GRASP))
    else:
        hand.write(HandCommand(GRASP, max_forces=np.full(6, 2.5)))
    model, data = world.model, world.data
    if mode == "physics":
        start = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(model, data)
        return time.perf_counter() - start
    if mode == "device_loop":
        cmd = HandCommand(np.zeros(6), torques=torques)
        start = time.perf_counter()
        for _ in range(n):
            hand.read()
            hand.write(cmd)
            world.step()
        return time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(n):
        world.step()
    return time.perf_counter() - start


def cold_figures(obj: str) -> dict:
    """Hot and cold µs per call of the physics step, the world step and one device tick, on a closing hand."""
    hand = SimHand(SimHand.Settings(object=obj))
    hand.configure()
    hand.activate()
    world = hand.world
    cmd = HandCommand(np.zeros(6), torques=np.array([0.08, 0.08, 0.08, 0.08, 0.0, 0.0]))
    hand.write(cmd)
    model, data = world.model, world.data

    def device_tick() -> None:
        hand.read()
        hand.write(cmd)
        world.step()

    return hot_cold(
        {"mj_step": lambda: mujoco.mj_step(model, data), "SimWorld.step": world.step, "device tick": device_tick}
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--object", default="soft_bottle", choices=OBJECT_NAMES)
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", help="also write the results to this file")
    args = ap.parse_args()

    walls: dict[str, list[float]] = {m: [] for m in MODES}
    for r in range(args.repeats):
        for mode in MODES:
            walls[mode].append(run_mode(mode, args.object, args.seconds))
        print(f"repeat {r + 1}/{args.repeats} done", flush=True)

    steps = args.seconds / 0.001
    results = {}
    print(f"\nhand + {args.object}, 1 ms step, {args.seconds:g} s simulated x {args.repeats} repeats")
    print(f"{'mode':<14}{'RTF median':>11}{'min':>8}{'max':>8}{'us/step':>9}")
    for mode in MODES:
        rtf = [args.seconds / w for w in walls[mode]]
        med = statistics.median(rtf)
        us = statistics.median(walls[mode]) / steps * 1e6
        results[mode] = {"rtf_median": med, "rtf_min": min(rtf), "rtf_max": max(rtf), "us_per_step": us}
        print(f"{mode:<14}{med:>10.1f}x{min(rtf):>7.1f}x{max(rtf):>7.1f}x{us:>9.1f}")
    floor = results["physics"]["rtf_median"]
    for mode in MODES[1:]:
        print(f"{mode} runs at {results[mode]['rtf_median'] / floor:.2f} of the bare-physics speed")
    hal_us = results["device_loop"]["us_per_step"] - results["torque"]["us_per_step"]
    print(f"hand.read() + hand.write() add {hal_us:.1f} us per tick on top of the world step")
    cold = cold_figures(args.object)
    print(report("\nper call, hot (back to back) and cold (after one 1 ms loop period):", cold))
    worst = min(results[m]["rtf_median"] for m in ("torque", "position", "force_limited"))
    verdict = "meets" if worst >= TARGET_RTF else "MISSES"
    print(f"slowest simulation mode {worst:.1f}x real time: {verdict} the {TARGET_RTF:g}x target")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "object": args.object,
                    "seconds": args.seconds,
                    "repeats": args.repeats,
                    "target_rtf": TARGET_RTF,
                    "results": results,
                    "hot_cold": cold,
                },
                fh,
                indent=2,
            )
    return 0 if worst >= TARGET_RTF else 1


if __name__ == "__main__":
    raise SystemExit(main())
