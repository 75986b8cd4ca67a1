"""The per-tick pieces issue #15 item 4 made cheaper, old beside new in one run, hot and cold.

    .venv/bin/python benchmarks/bench_cold_ticks.py [--baseline 215b728] [--hot 5000] [--cold 500] [--json FILE]

The old version of each piece is its module at ``--baseline`` (``git show``, loaded as a module of its own, its
relative imports made absolute); the new one is this tree. Both get the same inputs, and their outputs are
checked equal (bit for bit) before anything is timed:

- ``operator``: the sim glove's scripted operator, ``flexion(t)`` + ``abduction(t)`` (what ``SimGlove.read``
  computes; the master reads its glove at 200 Hz);
- ``mapper``: ``GloveMapper.update`` on a new glove sample (the master's glove task);
- ``state``: the follower's hand-state message built as ``state_message`` builds it (old: ``np.full`` for the
  identified F_r/K_r; new: tuples) and encoded (``wire.encode``) (200 Hz);
- ``feedback``: the follower's feedback message from a ``HandFeedback`` (tuples) built and encoded (100 Hz);
- ``hand``: the follower's hand I/O per tick, ``read()`` + ``write()`` of a sim hand (1 kHz): old = the MuJoCo
  world inline (stepped to the clock inside the calls), new = ``physics = "process"`` (not compared: two worlds).

``hot``: calls back to back; ``cold``: each timed call after ``time.sleep(0.001)`` (one period of the 1 kHz loop:
what the loop sees on this VM). Old and new alternate call by call. Medians in µs, ratio new/old, and the
1-minute load average before and after (the machine is shared: figures only compare within one run).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_wire import load_baseline as load_wire_baseline  # noqa: E402

from teleimpedance.runtime.apps.hot_cold import LOOP_PERIOD_S, per_call_us  # noqa: E402


def load_module(rev: str, path: str):
    """``path`` (e.g. ``tasks/glove_mapping.py``) at ``rev`` as a module of its own."""
    src = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True, capture_output=True, text=True
    ).stdout
    package = "teleimpedance." + path.split("/")[0]
    src = src.replace("from .", f"from {package}.")
    name = path.replace("/", "_").removesuffix(".py") + "_baseline"
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    exec(compile(src, f"{rev}:{path}", "exec"), mod.__dict__)
    return mod


def cases(rev: str, with_hand: bool = True) -> dict[str, dict[str, object]]:
    """``{case: {"old": fn, "new": fn}}``: zero-argument callables returning comparable bytes."""
    from teleimpedance.hal_sim import operator as new_operator
    from teleimpedance.runtime.transport import wire as new_wire
    from teleimpedance.tasks import glove_mapping as new_mapping
    from teleimpedance.tasks.vibrotactile import HandFeedback

    old_operator = load_module(rev, "hal_sim/operator.py")
    old_mapping = load_module(rev, "tasks/glove_mapping.py")
    old_wire = load_wire_baseline(rev)
    out: dict[str, dict[str, object]] = {}

    profile = new_operator.GraspProfile(release_s=2.8)
    ops = {
        "old": old_operator.ScriptedOperator(old_operator.GraspProfile(release_s=2.8), seed=3, trial=1),
        "new": new_operator.ScriptedOperator(profile, seed=3, trial=1),
    }
    times = iter(np.random.default_rng(0).uniform(0.0, 4.0, 10_000_000).tolist())
    t_now = [1.0]

    def operator_call(op):
        def call():
            t = t_now[0]
            return op.flexion(t).tobytes() + op.abduction(t).tobytes()

        return call

    out["operator"] = {k: operator_call(op) for k, op in ops.items()}
    out["operator"]["_tick"] = lambda: t_now.__setitem__(0, next(times))

    lower, upper = np.zeros(6), np.array([1.4, 1.4, 1.4, 1.4, 0.6, 1.3])
    mappers = {"old": old_mapping.GloveMapper(lower, upper), "new": new_mapping.GloveMapper(lower, upper)}
    samples = np.random.default_rng(1).uniform(0, 1.2, (1000, 5, 2))
    sample = [samples[0]]

    def mapper_call(m):
        return lambda: m.update(sample[0]).tobytes()

    out["mapper"] = {k: mapper_call(m) for k, m in mappers.items()}
    k_sample = iter(range(10**9))
    out["mapper"]["_tick"] = lambda: sample.__setitem__(0, samples[next(k_sample) % 1000])

    pos, vel, frc = np.linspace(0.1, 0.6, 6), np.zeros(6), np.array([0.0, 0.1, 1.5, 2.0, 0.25, 0.0])
    k_s = np.full(6, 2.5)
    link = dict(
        mode=0, safe_reason=0, cmd_seq=77, cmd_source_ns=10**12, cmd_recv_ns=10**12, cmd_applied_ns=10**12,
        mode_since_ns=10**11, commands_received=1000, commands_bad=0, commands_gaps=2, commands_reordered=0,
        watchdog_trips=0, overruns=1,
    )  # fmt: skip
    F_r, K_r = np.float64(1.25), np.float64(3.0)

    def state_old():
        msg = old_wire.HandStateMsg(
            positions=pos, velocities=vel, forces=frc, stamp_ns=10**12, control_mode=2, contact=12, hand_flags=0,
            torques=None, f_ref=np.full(6, F_r), k_ref=np.full(6, K_r), k_s=k_s, **link,
        )  # fmt: skip
        return old_wire.encode(msg, source=5, seq=7, send_ns=10**12)

    def state_new():
        msg = new_wire.HandStateMsg(
            positions=pos, velocities=vel, forces=frc, stamp_ns=10**12, control_mode=2, contact=12, hand_flags=0,
            torques=None, f_ref=(float(F_r),) * 6, k_ref=(float(K_r),) * 6, k_s=k_s, **link,
        )  # fmt: skip
        return new_wire.encode(msg, source=5, seq=7, send_ns=10**12)

    out["state"] = {"old": state_old, "new": state_new}

    fb = HandFeedback((0.0, 0.25, 0.5, 0.75, 1.0), 0b10011, (1, 2, 3, 0, 0, 0, 0, 0), (0.5,) * 8, (0.1,) * 8,
                      (10, 20, 30, 0, 0, 0, 0, 0))  # fmt: skip

    def feedback_call(w):
        def call():
            msg = w.FeedbackMsg(
                force_feedback=fb.force_feedback, contact=fb.contact, vib_count=fb.vib_count,
                vib_amplitude=fb.vib_amplitude, vib_duration=fb.vib_duration, vib_onset_ns=fb.vib_onset_ns,
            )  # fmt: skip
            return w.encode(msg, source=5, seq=7, send_ns=10**12)

        return call

    out["feedback"] = {"old": feedback_call(old_wire), "new": feedback_call(new_wire)}
    if with_hand:
        out["hand"] = hand_case()
    return out


def hand_case() -> dict[str, object]:
    """The follower's hand I/O per tick, ``read()`` + ``write()``: old = the world inline (each call steps it to
    the clock), new = ``physics = "process"`` (the newest state from shared memory; physics on its own clock).
    Different worlds: their outputs are not compared."""
    from teleimpedance.hal_sim.hand import SimHand
    from teleimpedance.runtime.hal import HandCommand

    hands = {
        "old": SimHand(SimHand.Settings(object="soft_bottle", realtime=True)),
        "new": SimHand(SimHand.Settings(object="soft_bottle", realtime=True, physics="process")),
    }
    calls: dict[str, object] = {"_compare": False, "_cleanup": []}
    for label, hand in hands.items():
        hand.configure()
        hand.activate()
        cmd = HandCommand((hand.limits.lower + hand.limits.upper) / 2)

        def call(hand=hand, cmd=cmd):
            hand.read()
            hand.write(cmd)

        calls[label] = call
        calls["_cleanup"].append(hand.finalize)  # type: ignore[union-attr]
    return calls


def timed(pairs: dict, rounds: int, sleep_s: float) -> dict[str, list[float]]:
    """Old and new alternating call by call (the shared helper), a new input for both before each round."""
    return per_call_us({"old": pairs["old"], "new": pairs["new"]}, rounds, sleep_s, before_round=pairs.get("_tick"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="215b728", help="git revision of the old modules")
    ap.add_argument("--hot", type=int, default=5000, help="timed calls per version and case, back to back")
    ap.add_argument("--cold", type=int, default=500, help="timed calls per version and case after a 1 ms sleep")
    ap.add_argument("--no-hand", action="store_true", help="leave out the hand case (it starts a physics process)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    all_cases = cases(args.baseline, with_hand=not args.no_hand)
    for name, pairs in all_cases.items():  # same outputs before timing
        for _ in range(50):
            pairs.get("_tick", lambda: None)()
            if pairs.get("_compare", True) and pairs["old"]() != pairs["new"]():
                print(f"{name}: old and new give different outputs", file=sys.stderr)
                return 2
    rows = []
    for name, pairs in all_cases.items():
        load_before = os.getloadavg()[0]
        row = {"case": name}
        for mode, n, sleep_s in (("hot", args.hot, 0.0), ("cold", args.cold, LOOP_PERIOD_S)):
            got = timed(pairs, n, sleep_s)
            o, w = statistics.median(got["old"]), statistics.median(got["new"])
            row[mode] = {"old_us": o, "new_us": w, "ratio": w / o}
        row["load"] = (load_before, os.getloadavg()[0])
        rows.append(row)
    print(
        f"per-tick pieces, medians in µs (old = {args.baseline}, new = this tree); hot n={args.hot}, cold n={args.cold}"
    )
    print(
        f"{'case':10s} {'hot old':>8s} {'new':>7s} {'ratio':>6s} | {'cold old':>8s} {'new':>7s} {'ratio':>6s} "
        "| load 1 min"
    )
    for r in rows:
        h, c = r["hot"], r["cold"]
        print(
            f"{r['case']:10s} {h['old_us']:8.2f} {h['new_us']:7.2f} {h['ratio']:6.2f} | "
            f"{c['old_us']:8.2f} {c['new_us']:7.2f} {c['ratio']:6.2f} | {r['load'][0]:.2f} → {r['load'][1]:.2f}"
        )
    for pairs in all_cases.values():
        for cleanup in pairs.get("_cleanup", []):
            cleanup()
    if args.json:
        Path(args.json).write_text(json.dumps({"baseline": args.baseline, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
