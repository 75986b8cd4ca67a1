"""Inspire serial driver: state-update rate against what the wire allows for the registers it reads.

    .venv/bin/python benchmarks/bench_inspire_serial.py [--seconds 2] [--baud 115200] [--turnaround 0] [--json FILE]

Verdict: the default configuration (feedback "auto" = the block read, driven by a 1 kHz loop) must reach
``TARGET`` (90 %) of its wire limit; the script prints PASS or MISS with the figures and exits 1 on a miss
(2 if the emulator did not start). With ``--turnaround`` the hand's delay, not the wire, limits the rate, so
no verdict is given.

The firmware emulator runs in its own process on a pty and **paces every reply at the configured baud rate**
(10 bits per byte, 8N1: a reply is released when request + reply bytes could have crossed a 115200-baud
wire). A pty has no baud rate of its own, so without this pacing the figure would mean nothing. The hand's own
turnaround is not modelled unless ``--turnaround`` is given (pyrh56 measured 6.64 ms per 12-byte read on real
hardware, of which 2.5 ms is wire time).

Wire limit = baud / 10 / (request + reply bytes of one feedback cycle). Measured = complete states per second
delivered by ``read()``. Both feedback layouts are run, each driven two ways, side by side in one run:
- by a 1 kHz control loop (RealClock, absolute deadlines; one ``read()`` per tick): the real use;
- by a 10 kHz poll loop: what the pipeline achieves when a reply is noticed within 0.1 ms.
The driver only moves on when it is polled, so each transaction ends at the first poll after its reply:
the *poll-bound* limit is 1 / sum_i(ceil(t_i / P) * P) for transactions of wire time t_i polled every P
(printed too). At 1 kHz both layouts round up to 9 ms per state (split: 3 + 6 ticks; block: 9 ticks), so
the block layout (8.25 ms of wire) can reach at most 91.7 % of its wire limit and the split layout 84.8 %.
Per layout, ``read()`` is also timed hot and cold (:mod:`teleimpedance.runtime.apps.hot_cold`: back to back, and
each after a 1 ms sleep, as the 1 kHz loop calls it).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import tempfile
import time

import numpy as np

TARGET = 0.90


def _serve(link: str, ready, stop, turnaround: float, baudrate: int) -> None:
    from teleimpedance.hal_sim.inspire_emulator import InspireEmulator, KinematicBackend

    with InspireEmulator(backend=KinematicBackend(), baudrate=baudrate, turnaround_s=turnaround) as emu:
        emu.serve_pty(link)
        emu.start()
        ready.set()
        stop.wait()


def measure(link: str, block: bool, poll_hz: int, seconds: float, baudrate: int) -> dict:
    from teleimpedance.drivers.inspire import InspireSerialHand
    from teleimpedance.runtime.clock import RealClock
    from teleimpedance.runtime.hal import flags

    hand = InspireSerialHand(
        InspireSerialHand.Settings(port=link, baudrate=baudrate, feedback="block" if block else "split")
    )
    hand.configure()
    hand.activate()
    clock = RealClock()
    period = 1_000_000_000 // poll_hz
    read_ns, stamps = [], []
    n0 = hand.states_completed
    t_start = clock.now_ns()
    deadline = t_start + period
    end = t_start + int(seconds * 1e9)
    while deadline < end:
        clock.sleep_until(deadline)
        deadline += period
        t0 = time.perf_counter_ns()
        s = hand.read()
        read_ns.append(time.perf_counter_ns() - t0)
        if not s.flags & flags.STALE:
            stamps.append(s.stamp_ns)
    elapsed = (clock.now_ns() - t_start) / 1e9
    states = hand.states_completed - n0
    faults = dict(hand.faults)
    result = {
        "layout": "block (1 read)" if block else "split (2 reads)",
        "poll_hz": poll_hz,
        "bytes_per_state": hand.feedback_wire_bytes(),
        "wire_limit_hz": hand.wire_limited_rate_hz(),
        "measured_hz": states / elapsed,
        "state_interval_ms_p50": float(np.median(np.diff(stamps)) / 1e6) if len(stamps) > 2 else float("nan"),
        "state_interval_ms_p99": float(np.percentile(np.diff(stamps), 99) / 1e6) if len(stamps) > 2 else float("nan"),
        "read_us_p50": float(np.median(read_ns) / 1e3),
        "read_us_p99": float(np.percentile(read_ns, 99) / 1e3),
        "read_us_max": float(np.max(read_ns) / 1e3),
        "faults": faults,
    }
    result["ratio"] = result["measured_hz"] / result["wire_limit_hz"]
    byte_s = 10 / hand.baudrate
    ticks = sum(math.ceil(n * byte_s * poll_hz - 1e-9) for n in hand.feedback_transaction_bytes())
    result["poll_bound_hz"] = poll_hz / ticks
    result["ratio_to_poll_bound"] = result["measured_hz"] / result["poll_bound_hz"]
    if poll_hz == 1000:
        from teleimpedance.runtime.apps.hot_cold import hot_cold

        result["hot_cold"] = hot_cold({"read": hand.read}, hot_calls=1000, cold_calls=300)
    hand.finalize()
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=2.0, help="duration of each of the four runs")
    parser.add_argument(
        "--baud",
        type=int,
        choices=(115200, 57600, 19200),
        default=115200,
        help="baud rate of the driver and the emulator's pacing (the hand's BAUD values)",
    )
    parser.add_argument("--turnaround", type=float, default=0.0, help="emulated hand turnaround per reply, s")
    parser.add_argument("--json", default=None, help="also write the results to this file")
    args = parser.parse_args()

    from rich.console import Console
    from rich.table import Table

    console = Console()
    ctx = mp.get_context("spawn")
    link = os.path.join(tempfile.mkdtemp(prefix="bench-inspire-"), "ttyINSPIRE")
    ready, stop = ctx.Event(), ctx.Event()
    server = ctx.Process(target=_serve, args=(link, ready, stop, args.turnaround, args.baud), daemon=True)
    server.start()
    results = []
    try:
        if not ready.wait(30):
            console.print("[red]emulator process did not start[/red]")
            return 2
        runs = [(False, 1000), (False, 10_000), (True, 1000), (True, 10_000)]
        with console.status("measuring") as status:
            for block, hz in runs:
                status.update(f"{'block' if block else 'split'} layout, polled at {hz} Hz, {args.seconds} s")
                results.append(measure(link, block, hz, args.seconds, args.baud))
    finally:
        stop.set()
        server.join(5)

    table = Table(
        title=f"Inspire serial state rate vs wire limit ({args.baud} baud, emulator paced at 10 bits/byte, "
        f"turnaround {args.turnaround * 1e3:.1f} ms)"
    )
    for col in (
        "feedback",
        "polled at",
        "bytes/state",
        "wire limit Hz",
        "measured Hz",
        "ratio",
        "poll-bound Hz",
        "vs poll-bound",
        "interval p50/p99 ms",
        "read() p50/p99/max µs",
        "faults",
    ):
        table.add_column(col)
    for r in results:
        ok = "green" if r["ratio"] >= TARGET else "yellow"
        table.add_row(
            r["layout"],
            f"{r['poll_hz']} Hz",
            str(r["bytes_per_state"]),
            f"{r['wire_limit_hz']:.1f}",
            f"{r['measured_hz']:.1f}",
            f"[{ok}]{r['ratio'] * 100:.1f} %[/{ok}]",
            f"{r['poll_bound_hz']:.1f}",
            f"{r['ratio_to_poll_bound'] * 100:.1f} %",
            f"{r['state_interval_ms_p50']:.2f} / {r['state_interval_ms_p99']:.2f}",
            f"{r['read_us_p50']:.0f} / {r['read_us_p99']:.0f} / {r['read_us_max']:.0f}",
            ", ".join(f"{k}={v}" for k, v in r["faults"].items()) or "none",
        )
    console.print(table)
    default = next(r for r in results if r["layout"].startswith("block") and r["poll_hz"] == 1000)
    verdict = None if args.turnaround > 0 else default["ratio"] >= TARGET
    figures = (
        f"block read polled at 1 kHz (the default): {default['measured_hz']:.1f} of "
        f"{default['wire_limit_hz']:.1f} states/s = {default['ratio'] * 100:.1f} %, "
        f"target >= {TARGET * 100:.0f} % of the wire limit"
    )
    if verdict is None:
        console.print(
            f"no verdict (turnaround {args.turnaround * 1e3:.1f} ms limits the rate, not the wire): {figures}"
        )
    else:
        console.print(f"[{'green' if verdict else 'red'}]{'PASS' if verdict else 'MISS'}[/]: {figures}")
    from teleimpedance.runtime.apps.hot_cold import line

    for r in results:
        if "hot_cold" in r:
            print(line(f"{r['layout']} read()", r["hot_cold"]["read"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "baud": args.baud,
                    "turnaround_s": args.turnaround,
                    "target": TARGET,
                    "pass": verdict,
                    "runs": results,
                },
                fh,
                indent=2,
            )
    return 1 if verdict is False else 0


if __name__ == "__main__":
    raise SystemExit(main())
