"""Touch X and SenseGlove drivers against their C stubs: costs on the control thread and in the servo loop.

    .venv/bin/python benchmarks/bench_ctypes_drivers.py [--seconds 3] [--json FILE]

Touch X: a 1 kHz control loop (RealClock, absolute deadlines) reads the pose and writes a distinct force every
tick while the device host's Python servo callback runs at the stub's 1 kHz. Reported side by side from the one
run: control-thread read()/write() cost, servo-callback execution time (the host's 10 µs histogram) as a
fraction of the 1 ms servo period, missed/late servo ticks, and write → HD_CURRENT_FORCE latency (each written
force is unique, so the stub's force log tells when the servo applied it).

SenseGlove: write() and read() cost on the control thread at 1 kHz, and the achieved haptic send rate against
the 200 Hz limit.

Both: the same read() and write() hot and cold (:mod:`teleimpedance.runtime.apps.hot_cold`: back to back, and
each after a 1 ms sleep as in the loop) in the same run, under ``hot_cold``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time

import numpy as np

from teleimpedance.drivers.senseglove import SenseGlove
from teleimpedance.drivers.touchx import TouchX
from teleimpedance.hal_sim.stubs.build import build_stub
from teleimpedance.hal_sim.stubs.hd_control import ENV_VAR, HdStubControl
from teleimpedance.hal_sim.stubs.sg_control import SgStub
from teleimpedance.runtime.apps.hot_cold import hot_cold
from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report
from teleimpedance.runtime.clock import RealClock
from teleimpedance.runtime.hal import GloveCommand


def pct(values, q) -> float:
    return float(np.percentile(np.asarray(values), q))


def hist_pct(hist, q, bin_us=10.0) -> float:
    counts = np.asarray(hist, dtype=float)
    if counts.sum() == 0:
        return float("nan")
    cdf = np.cumsum(counts) / counts.sum()
    return (int(np.searchsorted(cdf, q / 100.0)) + 1) * bin_us  # upper edge of the bin


def bench_touchx(seconds: float) -> dict:
    workdir = tempfile.mkdtemp(prefix="bench-touchx-")
    control = HdStubControl(os.path.join(workdir, "hd-control"))
    control.block.nominal_max_force = 3.3
    os.environ[ENV_VAR] = str(control.path)
    dev = TouchX(TouchX.Settings(library=str(build_stub("hd")), force_timeout_s=0.5))
    dev.configure()
    dev.activate()
    clock = RealClock()
    period = 1_000_000
    n = int(seconds * 1000)
    read_ns, write_ns, written = [], [], {}
    start_count = control.block.force_count
    next_t = clock.now_ns() + period
    for k in range(n):
        clock.sleep_until(next_t)
        next_t += period
        t0 = time.perf_counter_ns()
        dev.read()
        t1 = time.perf_counter_ns()
        fx = 1e-3 * (k % 1000 + 1)  # unique within any 1 s window
        stamp = time.monotonic_ns()
        dev.write([fx, 0.0, 0.0])
        t2 = time.perf_counter_ns()
        read_ns.append(t1 - t0)
        write_ns.append(t2 - t1)
        written[(k, round(fx, 6))] = stamp
    time.sleep(0.1)
    stats = dev.host_stats()
    _, stamps, forces, _ = control.forces(since=start_count)
    hc = hot_cold({"touchx read": dev.read, "touchx write": lambda: dev.write([0.01, 0.0, 0.0])}, cold_calls=300)
    dev.finalize()
    control.close()
    # Latency: for each written value, the first servo frame that applied it after it was written.
    # A write superseded by the next one before any servo frame ran is never applied: counted, not timed.
    latency, superseded = [], 0
    fx_log = np.round(forces[:, 0], 6)
    for (_k, fx), t_w in written.items():
        idx = np.nonzero((fx_log == fx) & (stamps >= t_w) & (stamps < t_w + 100_000_000))[0]
        if idx.size:
            latency.append((stamps[idx[0]] - t_w) / 1e3)
        else:
            superseded += 1
    hist = stats["histogram_10us"]
    callbacks = stats["callbacks"]
    return {
        "control_read_us_p50": pct(read_ns, 50) / 1e3,
        "control_read_us_p99": pct(read_ns, 99) / 1e3,
        "control_write_us_p50": pct(write_ns, 50) / 1e3,
        "control_write_us_p99": pct(write_ns, 99) / 1e3,
        "servo_exec_us_mean": stats["exec_ns_sum"] / max(callbacks, 1) / 1e3,
        "servo_exec_us_p50": hist_pct(hist, 50),
        "servo_exec_us_p99": hist_pct(hist, 99),
        "servo_exec_us_max": stats["exec_ns_max"] / 1e3,
        "servo_exec_fraction_of_period_p99": hist_pct(hist, 99) / 1000.0,
        "servo_callbacks": callbacks,
        "servo_late_ticks": stats["late_ticks"],
        "servo_period_ms_max": stats["period_ns_max"] / 1e6,
        "write_to_force_latency_us_p50": statistics.median(latency) if latency else float("nan"),
        "write_to_force_latency_us_p99": pct(latency, 99) if latency else float("nan"),
        "writes_superseded_before_a_servo_frame": superseded,
        "writes": len(written),
        "hot_cold": hc,
    }


def bench_senseglove(seconds: float) -> dict:
    library = str(build_stub("sg_shim"))
    stub = SgStub(library)
    stub.reset()
    glove = SenseGlove(SenseGlove.Settings(library=library, connect_wait_s=0))
    glove.configure()
    glove.activate()
    clock = RealClock()
    period = 1_000_000
    n = int(seconds * 1000)
    read_ns, write_ns = [], []
    start = stub.record_count()
    next_t = clock.now_ns() + period
    t_begin = time.monotonic()
    for k in range(n):
        clock.sleep_until(next_t)
        next_t += period
        t0 = time.perf_counter_ns()
        glove.read()
        t1 = time.perf_counter_ns()
        glove.write(GloveCommand(np.full(5, (k % 100) / 100.0)))
        t2 = time.perf_counter_ns()
        read_ns.append(t1 - t0)
        write_ns.append(t2 - t1)
    elapsed = time.monotonic() - t_begin
    sends = len(stub.records(start, call="send"))
    cmd = GloveCommand(np.full(5, 0.3))
    hc = hot_cold({"senseglove read": glove.read, "senseglove write": lambda: glove.write(cmd)}, cold_calls=300)
    glove.finalize()
    return {
        "read_us_p50": pct(read_ns, 50) / 1e3,
        "read_us_p99": pct(read_ns, 99) / 1e3,
        "write_us_p50": pct(write_ns, 50) / 1e3,
        "write_us_p99": pct(write_ns, 99) / 1e3,
        "haptic_sends_per_s": sends / elapsed,
        "haptic_rate_limit_hz": 200.0,
        "send_rate_ratio": sends / elapsed / 200.0,
        "coalesced": glove.stats["coalesced"],
        "hot_cold": hc,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    results = {"touchx": bench_touchx(args.seconds), "senseglove": bench_senseglove(args.seconds)}
    for section, values in results.items():
        print(section)
        for key, value in values.items():
            if key == "hot_cold":
                print(hot_cold_report("  per call, hot and cold (after one 1 ms loop period):", value))
                continue
            print(f"  {key:38s} {value:10.2f}" if isinstance(value, float) else f"  {key:38s} {value:10d}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
