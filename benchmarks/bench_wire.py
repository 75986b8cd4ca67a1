"""Encode and decode of every wire message: the declared codec beside the previous one, in one run.

    .venv/bin/python benchmarks/bench_wire.py [--baseline 215b728] [--hot 20000] [--cold 300] [--json FILE]

The previous codec is ``runtime/transport/wire.py`` at ``--baseline`` (read with ``git show`` and loaded as a
module of its own: it imports only numpy and the standard library); the new one is the working tree's, loaded
the same way. Both encode the same messages, built as
the daemons build them (numpy arrays from the HAL and the pipeline, enums, ints), and their payloads are
checked equal byte for byte before anything is timed. ``encode`` is ``wire.encode(msg, ...)``; ``into`` is the
new codec's ``wire.encode_into(buffer, msg, ...)`` (``pack_into`` one reused buffer) against the old ``encode``;
``decode`` is
``Decoder.decode(payload)`` (header checks, value checks, the message object).

- ``hot``: calls back to back, the two codecs alternating call by call;
- ``cold``: every timed call comes after a 1 ms sleep, what a 1 kHz control loop sees on this VM (caches and
  branch predictors cooled by the sleep), again alternating.

Times are ``perf_counter_ns`` around one call (its ~50 ns overhead is in both columns), in µs; the table gives
medians, ``ratio`` = new / old (below 1: faster) and ``pair`` = encode + decode medians. ``A/A`` is the same
ratio for the old codec loaded a second time and timed beside itself: the harness's own bias (5-13 % on
2026-12-20 for identical code: the later-loaded module, or its place in the interleave, times slower).
Verdict: exits 1 if any message's encode or decode ratio is more than 5 % above max(A/A, 1).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import subprocess
import sys
from pathlib import Path

import numpy as np

from teleimpedance.runtime.apps.hot_cold import LOOP_PERIOD_S

ROOT = Path(__file__).resolve().parents[1]
MARGIN = 1.05


def _git_show(rev: str, path: str) -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True, capture_output=True, text=True
    ).stdout


def _module(name: str, src: str, where: str):
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up while the classes are made
    exec(compile(src, where, "exec"), mod.__dict__)
    return mod


def load_baseline(rev: str | None, suffix: str = "baseline"):
    """``runtime/transport/wire.py`` at ``rev`` (``None``: the working tree) as the module ``wire_<suffix>``, with
    its ``wire_layout`` of the same revision, when it has one, as ``wire_layout_<suffix>``. Both codecs are loaded
    this way: an imported module and an exec'd one differ by a few % in call cost (measured: identical generated
    code, 0.29 against 0.31 µs), more than the verdict's margin."""

    def text(path: str) -> str:
        return (ROOT / path).read_text() if rev is None else _git_show(rev, path)

    where = rev or "tree"
    src = text("runtime/transport/wire.py")
    if "from .wire_layout import" in src:
        _module(f"wire_layout_{suffix}", text("runtime/transport/wire_layout.py"), f"{where}:wire_layout.py")
        src = src.replace("from .wire_layout import", f"from wire_layout_{suffix} import")
    return _module(f"wire_{suffix}", src, f"{where}:runtime/transport/wire.py")


def messages(w) -> dict:
    """One message of each type, as the daemons send them."""
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    z6 = np.zeros(6)
    return {
        "hand_command": w.HandCommandMsg(
            positions=np.array([0.5, 0.4, 0.3, 0.2, 0.25, 0.1]), mode=w.ControlMode.ADAPTIVE_IMPEDANCE, source_ns=10**12
        ),
        "hand_state": w.HandStateMsg(
            positions=np.linspace(0.1, 0.6, 6),
            velocities=z6,
            forces=np.array([0.0, 0.1, 1.5, 2.0, 0.25, 0.0]),
            stamp_ns=10**12,
            mode=w.FollowerMode.ACTIVE,
            safe_reason=w.SafeReason.NONE,
            control_mode=w.ControlMode.ADAPTIVE_IMPEDANCE,
            contact=0b1100,
            f_ref=np.full(6, 1.25),
            k_ref=np.full(6, 3.0),
            k_s=np.full(6, 2.5),
            cmd_seq=77,
            cmd_source_ns=10**12,
            cmd_recv_ns=10**12,
            cmd_applied_ns=10**12,
            mode_since_ns=10**11,
            commands_received=1000,
            commands_gaps=2,
            overruns=1,
        ),
        "feedback": w.FeedbackMsg(
            force_feedback=np.array([0.0, 0.25, 0.5, 0.75, 1.0]),
            contact=0b10011,
            vib_count=(1, 2, 3, 0, 0, 0, 0, 0),
            vib_amplitude=np.full(8, 0.5),
            vib_duration=np.full(8, 0.1),
            vib_onset_ns=(10, 20, 30, 0, 0, 0, 0, 0),
        ),
        "emg_stiffness": w.EmgStiffnessMsg(
            activation=0.375, stiffness=np.array([400.0, 410, 420, 10, 11, 12]), stamp_ns=42
        ),
        "status": w.StatusMsg(
            role=w.Role.FOLLOWER,
            mode=0,
            peer_present=True,
            rate_hz=1000.0,
            ticks=123456,
            overruns=3,
            bad_payloads=17,
            period_p50=1000.0,
            period_p99=1100.5,
            period_max=2000.0,
            work_p99=50.0,
            rtt_p50=300.0,
            rtt_p99=400.0,
            offset_ns=-987654321,
            age_p50=150.0,
            age_p99=250.0,
        ),
        "ping": w.PingMsg(),
        "pong": w.PongMsg(ping_source=0xDEADBEEF, ping_seq=99, ping_send_ns=1_000_000, ping_recv_ns=2_000_000),
        "arm_command": w.ArmCommandMsg(
            position=np.array([0.5, -0.25, 0.125]),
            stiffness=np.array([400, 400, 400, 10, 10, 10.0]),
            rotation=rot,
            activation=0.5,
            source_ns=123456789,
        ),
        "arm_state": w.ArmStateMsg(
            position=np.array([0.45, 0.0, 0.1]),
            rotation=rot,
            velocity=z6,
            wrench=np.array([0, 0, 12.5, 0, 0.1, 0]),
            stiffness=np.full(6, 800.0),
            stamp_ns=111,
            mode=w.FollowerMode.ACTIVE,
            safe_reason=w.SafeReason.NONE,
            cmd_seq=42,
            cmd_source_ns=222,
            cmd_recv_ns=333,
            cmd_applied_ns=444,
            mode_since_ns=555,
            commands_received=1000,
        ),
    }


def calls(w, msg):
    """``(encode, decode)`` of ``msg`` with codec ``w``: zero-argument callables, as the loop makes them."""
    dec = w.Decoder(msg.msg_type)
    payload = w.encode(msg, source=0x01020304, seq=7, send_ns=1_000_000_000)

    def encode():
        return w.encode(msg, source=0x01020304, seq=7, send_ns=1_000_000_000)

    def decode():
        return dec.decode(payload)

    return encode, decode, payload


def timed(fns: dict, rounds: int, sleep_s: float) -> dict[str, list[float]]:
    """Per-call times (µs) of each ``fns`` entry, interleaved call by call, each after ``sleep_s`` if > 0 (the
    shared hot/cold measurement: :func:`teleimpedance.runtime.apps.hot_cold.per_call_us`)."""
    from teleimpedance.runtime.apps.hot_cold import per_call_us

    return per_call_us(fns, rounds, sleep_s)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", default="215b728", help="git revision of the previous wire.py")
    ap.add_argument("--hot", type=int, default=20000, help="timed calls per codec, message and operation")
    ap.add_argument("--cold", type=int, default=300, help="timed calls after a 1 ms sleep, per codec, message, op")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    old = load_baseline(args.baseline)
    new = load_baseline(None, "tree")
    again = load_baseline(args.baseline, "again")  # the old codec once more: the harness's own bias (A/A)
    rows = []
    for name in messages(new):
        fns = {}
        payloads = {}
        for label, w in (("old", old), ("new", new), ("aa", again)):
            enc, dec, payloads[label] = calls(w, messages(w)[name])
            fns[(label, "encode")], fns[(label, "decode")] = enc, dec
        msg, buf = messages(new)[name], bytearray(len(payloads["new"]))
        new.encode_into(buf, msg, source=0x01020304, seq=7, send_ns=1_000_000_000)
        if bytes(buf) != payloads["new"]:
            print(f"{name}: encode_into gives other bytes than encode", file=sys.stderr)
            return 2
        fns[("new", "into")] = lambda m=msg, b=buf: new.encode_into(b, m, source=1, seq=7, send_ns=1_000_000_000)
        fns[("old", "into")] = fns[("old", "encode")]
        if payloads["old"] != payloads["new"]:
            print(f"{name}: the two codecs give different bytes", file=sys.stderr)
            return 2
        for fn in fns.values():  # warm up
            for _ in range(200):
                fn()
        hot = timed(fns, args.hot, 0.0)
        cold = timed(fns, args.cold, LOOP_PERIOD_S)
        row = {"message": name, "bytes": len(payloads["new"])}
        for mode, got in (("hot", hot), ("cold", cold)):
            for op in ("encode", "decode", "into"):
                o, n = statistics.median(got[("old", op)]), statistics.median(got[("new", op)])
                aa = statistics.median(got[("aa", op if op != "into" else "encode")]) / o
                row[f"{mode}_{op}"] = {"old_us": o, "new_us": n, "ratio": n / o, "aa": aa}
            pair_old = row[f"{mode}_encode"]["old_us"] + row[f"{mode}_decode"]["old_us"]
            pair_new = row[f"{mode}_encode"]["new_us"] + row[f"{mode}_decode"]["new_us"]
            pair_aa = (row[f"{mode}_encode"]["aa"] * row[f"{mode}_encode"]["old_us"] + row[f"{mode}_decode"]["aa"]
                       * row[f"{mode}_decode"]["old_us"]) / pair_old  # fmt: skip
            row[f"{mode}_pair"] = {"old_us": pair_old, "new_us": pair_new, "ratio": pair_new / pair_old, "aa": pair_aa}
        rows.append(row)

    def cell(d):
        return f"{d['old_us']:6.2f} {d['new_us']:6.2f} {d['ratio']:5.2f} {d['aa']:5.2f}"

    print(
        f"wire codec, medians in µs (old = {args.baseline}, new = this tree), ratio new/old; hot n={args.hot}, "
        f"cold n={args.cold} (1 ms sleep before each call)"
    )
    columns = f"{'old':>6s} {'new':>6s} {'ratio':>5s} {'A/A':>5s}"
    print(f"{'message':14s} {'op':6s}     {columns}  |       {columns}")
    slower = []
    for row in rows:
        for op in ("encode", "into", "decode", "pair"):
            print(f"{row['message']:14s} {op:6s} hot {cell(row[f'hot_{op}'])}  |  cold {cell(row[f'cold_{op}'])}")
            if op in ("encode", "decode"):
                slower += [
                    f"{row['message']} {op} {m}"
                    for m in ("hot", "cold")
                    if row[f"{m}_{op}"]["ratio"] > MARGIN * max(row[f"{m}_{op}"]["aa"], 1.0)
                ]
    verdict = (
        "PASS: no message more than 5 % slower than the A/A ratio"
        if not slower
        else "FAIL: slower: " + ", ".join(slower)
    )
    print(verdict)
    if args.json:
        Path(args.json).write_text(json.dumps({"baseline": args.baseline, "rows": rows, "slower": slower}, indent=1))
    return 0 if not slower else 1


if __name__ == "__main__":
    sys.exit(main())
