"""EMG pipelines on the control thread, the streaming biquad against per-sample sosfilt, and sample accounting.

    .venv/bin/python benchmarks/bench_emg.py [--samples 20000] [--seconds 60] [--json FILE]

Everything is measured side by side in one run:

1. Butterworth stage (2nd order, 1 Hz, 8 channels): ``SosFilter.step`` per sample, ``scipy.signal.sosfilt``
   called once per sample with ``zi`` (the naive streaming way), and ``SosFilter.process`` on blocks of 10
   and 50 samples. Ratio = sosfilt per-sample median / step median.
2. Pipelines per 8-channel sample (target <= 10 µs at the median for every per-sample path: Luo, Fukuda, and
   Fukuda with its feature vector): Luo (200 Hz windows K=10, M=20) and Fukuda (1 kHz), per sample and per
   block, each task's ``step()`` including the HAL ``read()`` of one new sample, and that ``read()`` alone
   (MemoryEmg), so the pipeline's share of a tick is visible.
3. Acquisition: the real ``Scheduler`` on a ``VirtualClock`` at 1 kHz runs a 1 kHz amplifier SimEmg through the
   Fukuda task and a 200 Hz MYO SimEmg through the Luo task for ``--seconds`` of simulated time; every sample
   must arrive (count = rate x seconds + 1, stamps exactly one period apart). Then the device-host path: a
   producer process writes 1 kHz blocks into the shared-memory ring at 10x real time while this process
   reads it, for the same ``--seconds`` of samples.
4. Hot and cold (:mod:`teleimpedance.runtime.apps.hot_cold`): the per-sample Luo and Fukuda pushes and the
   Fukuda task step (HAL read included) back to back and each after a 1 ms sleep, what the 1 kHz loop sees.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import textwrap
import time

import numpy as np
from scipy import signal

from teleimpedance.drivers.myo.ring import EmgRing
from teleimpedance.hal_sim.memory import MemoryEmg
from teleimpedance.runtime.apps.hot_cold import hot_cold
from teleimpedance.runtime.apps.hot_cold import report as hot_cold_report
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.hal import create
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.tasks.biquad import SosFilter, butter_sos
from teleimpedance.tasks.emg_fukuda import FukudaEmgTask, FukudaParams, FukudaPipeline
from teleimpedance.tasks.emg_luo import LuoParams, LuoPipeline, LuoStiffnessTask


def stats_us(ns: np.ndarray) -> dict:
    us = np.asarray(ns, dtype=float) / 1e3
    return {"p50": float(np.median(us)), "p99": float(np.percentile(us, 99)), "max": float(us.max())}


def per_call(fn, items) -> np.ndarray:
    """Time ``fn(item)`` for each item separately (perf_counter_ns around each call)."""
    out = np.empty(len(items), dtype=np.int64)
    clock = time.perf_counter_ns
    for i, item in enumerate(items):
        t = clock()
        fn(item)
        out[i] = clock() - t
    return out


def per_block(fn, x: np.ndarray, block: int, repeats: int = 5) -> dict:
    """Amortised cost per sample of ``fn(block)`` over the whole signal; median of ``repeats`` passes."""
    costs = []
    for _ in range(repeats):
        t = time.perf_counter_ns()
        for i in range(0, len(x), block):
            fn(x[i : i + block])
        costs.append((time.perf_counter_ns() - t) / len(x))
    return {"p50": float(np.median(costs)) / 1e3}


def bench_filter(x: np.ndarray) -> dict:
    sos = butter_sos(2, 1.0, 1000.0)
    rows = np.abs(x).tolist()
    f = SosFilter(sos, 8)
    step = per_call(f.step, rows)
    zi = [np.zeros((1, 2, 8))]

    def sosfilt_one(row):
        y, zi[0] = signal.sosfilt(sos, np.asarray(row)[None, :], axis=0, zi=zi[0])
        return y

    naive = per_call(sosfilt_one, rows[: max(2000, len(rows) // 4)])
    ax = np.abs(x)
    return {
        "step": stats_us(step),
        "sosfilt_per_sample": stats_us(naive),
        "process_block10": per_block(SosFilter(sos, 8).process, ax, 10),
        "process_block50": per_block(SosFilter(sos, 8).process, ax, 50),
        "ratio_sosfilt_over_step": float(np.median(naive) / np.median(step)),
    }


def bench_pipelines(x_counts: np.ndarray, x_volts: np.ndarray) -> dict:
    luo_params = LuoParams(u_scale=180.0, rho_min=0.07, rho_max=0.93, a_min=200.0, a_max=1500.0)
    fk_params = FukudaParams(rest_mean=(1e-5,) * 8, mvc=(3e-4,) * 8)
    luo = LuoPipeline(luo_params)
    fk = FukudaPipeline(fk_params)
    fk2 = FukudaPipeline(fk_params)

    def fukuda_with_features(row):
        fk2.push_sample(row)
        fk2.features()

    out = {
        "luo_per_sample": stats_us(per_call(luo.push_sample, x_counts.tolist())),
        "luo_block1": per_block(LuoPipeline(luo_params).push_block, x_counts, 1, repeats=3),
        "luo_block10": per_block(LuoPipeline(luo_params).push_block, x_counts, 10),
        "fukuda_per_sample": stats_us(per_call(fk.push_sample, x_volts.tolist())),
        "fukuda_per_sample_with_features": stats_us(per_call(fukuda_with_features, x_volts.tolist())),
        "fukuda_block10": per_block(FukudaPipeline(fk_params).push_block, x_volts, 10),
        "fukuda_block50": per_block(FukudaPipeline(fk_params).push_block, x_volts, 50),
    }
    # Task step() including the HAL read() of exactly one new sample (the control-thread cost per tick).
    for name, task_cls, params, data, rate in (
        ("luo_task_step", LuoStiffnessTask, luo_params, x_counts, 200.0),
        ("fukuda_task_step", FukudaEmgTask, fk_params, x_volts, 1000.0),
    ):
        sensor = MemoryEmg(MemoryEmg.Settings(rate_hz=rate))
        sensor.configure()
        task = task_cls(sensor, params)
        if hasattr(task, "start"):
            task.start(0)
        costs = np.empty(len(data), dtype=np.int64)
        stamps = np.arange(len(data), dtype=np.int64)
        for i in range(len(data)):
            sensor.push(stamps[i : i + 1], data[i : i + 1])
            t = time.perf_counter_ns()
            task.step(i, 1.0 / rate)
            costs[i] = time.perf_counter_ns() - t
        out[name] = stats_us(costs)
    # The HAL read() alone (MemoryEmg, one new sample): the part of a task step that is not the pipeline.
    sensor = MemoryEmg(MemoryEmg.Settings(rate_hz=1000.0))
    sensor.configure()
    costs = np.empty(len(x_volts), dtype=np.int64)
    for i in range(len(x_volts)):
        sensor.push(np.array([i]), x_volts[i : i + 1])
        t = time.perf_counter_ns()
        sensor.read()
        costs[i] = time.perf_counter_ns() - t
    out["hal_read_one_sample"] = stats_us(costs)
    return out


def bench_acquisition(seconds: float) -> dict:
    clock = VirtualClock()
    amp = create("emg", "sim", {"variant": "amplifier", "profile": "co-contraction-steps", "seed": 1}, clock=clock)
    myo = create("emg", "sim", {"variant": "myo", "profile": "co-contraction-steps", "seed": 2}, clock=clock)
    amp.configure()
    myo.configure()
    fk_task = FukudaEmgTask(amp, FukudaParams(rest_mean=(1e-5,) * 8, mvc=(3e-4,) * 8))
    luo_task = LuoStiffnessTask(myo, LuoParams(u_scale=180.0, rho_min=0.07, rho_max=0.93))
    stamps = {"amp": [], "myo": []}
    amp_read, myo_read = amp.read, myo.read

    def recording(dev_read, key):
        def read():
            block = dev_read()
            stamps[key].append(block.stamps_ns)
            return block

        return read

    amp.read, myo.read = recording(amp_read, "amp"), recording(myo_read, "myo")
    sched = Scheduler(1000.0, clock=clock)
    sched.add_task(fk_task, rate_hz=1000.0)
    sched.add_task(luo_task, rate_hz=200.0)
    t = time.perf_counter()
    sched.run(cycles=int(seconds * 1000))
    wall = time.perf_counter() - t
    result = {"simulated_s": seconds, "wall_s": wall}
    for key, rate in (("amp", 1000), ("myo", 200)):
        s = np.concatenate(stamps[key])
        expected = int(seconds * rate)  # samples at t = 0 .. (seconds - 1/rate): one per tick window
        period = 1_000_000_000 // rate
        result[key] = {
            "rate_hz": rate,
            "delivered": len(s),
            "expected": expected,
            "lost": int(expected - len(s)),
            "duplicates": int(len(s) - len(np.unique(s))),
            "gaps": int(np.count_nonzero(np.diff(s) != period)),
        }
    result["fukuda_task_samples"] = fk_task.stats.samples
    result["luo_task_samples"] = luo_task.stats.samples
    return result


PRODUCER = textwrap.dedent("""
    import sys, time, numpy as np
    from teleimpedance.drivers.myo.ring import EmgRing
    ring = EmgRing.attach(sys.argv[1])
    n, block, speedup = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
    period = block / 1000.0 / speedup
    start = time.monotonic()
    k = 0
    while k < n:
        idx = np.arange(k, min(n, k + block))
        ring.write(idx.astype(np.int64), ((idx[:, None] + np.arange(8)) % 256 - 128).astype(np.int8))
        k += len(idx)
        ring.heartbeat(time.monotonic_ns())
        delay = start + (k // block) * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    ring.close()
""")


def bench_ring(seconds: float, speedup: float = 10.0) -> dict:
    n = int(seconds * 1000)
    ring = EmgRing.create(capacity=4096)
    try:
        proc = subprocess.Popen([sys.executable, "-c", PRODUCER, ring.name, str(n), "2", str(speedup)])
        got, read_ns = [], []
        deadline = time.monotonic() + seconds / speedup * 3 + 30
        total = 0
        while total < n and time.monotonic() < deadline:
            t = time.perf_counter_ns()
            s, _x, _lost = ring.read_new()
            read_ns.append(time.perf_counter_ns() - t)
            if len(s):
                got.append(s)
                total += len(s)
            time.sleep(0.001 / speedup * 2)
        proc.wait(timeout=30)
        s = np.concatenate(got) if got else np.zeros(0, np.int64)
        return {
            "samples": n,
            "received": len(s),
            "in_order": bool(np.array_equal(s, np.arange(n))),
            "overrun": ring.overrun,
            "speedup": speedup,
            "read_new": stats_us(np.array(read_ns)),
        }
    finally:
        ring.close()


def bench_hot_cold(x_counts: np.ndarray, x_volts: np.ndarray) -> dict:
    """Per call hot and cold: each call takes the next sample (cycling), as the loop does once per tick."""
    luo = LuoPipeline(LuoParams(u_scale=180.0, rho_min=0.07, rho_max=0.93, a_min=200.0, a_max=1500.0))
    fk_params = FukudaParams(rest_mean=(1e-5,) * 8, mvc=(3e-4,) * 8)
    fk = FukudaPipeline(fk_params)
    counts, volts = x_counts.tolist(), x_volts.tolist()
    sensor = MemoryEmg(MemoryEmg.Settings(rate_hz=1000.0))
    sensor.configure()
    task = FukudaEmgTask(sensor, fk_params)
    if hasattr(task, "start"):
        task.start(0)
    k = [0, 0, 0]

    def luo_push() -> None:
        k[0] += 1
        luo.push_sample(counts[k[0] % len(counts)])

    def fukuda_push() -> None:
        k[1] += 1
        fk.push_sample(volts[k[1] % len(volts)])

    def fukuda_step() -> None:
        k[2] += 1
        i = k[2] % len(x_volts)
        sensor.push(np.array([k[2]]), x_volts[i : i + 1])
        task.step(k[2], 1e-3)

    return hot_cold(
        {"luo push_sample": luo_push, "fukuda push_sample": fukuda_push, "fukuda task step (+read)": fukuda_step},
        hot_calls=2000,
        cold_calls=300,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=20000, help="samples per timing series (default 20000)")
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated acquisition (default 60)")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()

    clock = VirtualClock()
    amp = create("emg", "sim", {"variant": "amplifier", "seed": 3}, clock=clock)
    myo = create("emg", "sim", {"variant": "myo", "seed": 4}, clock=clock)
    amp.configure()
    myo.configure()
    clock.advance(int(args.samples / 1000 * 1e9))
    x_volts = amp.read().samples[: args.samples]
    clock.advance(int(args.samples / 200 * 1e9))
    x_counts = myo.read().samples[: args.samples]

    results = {"filter": bench_filter(x_volts), "pipelines": bench_pipelines(x_counts, x_volts)}
    results["acquisition"] = bench_acquisition(args.seconds)
    results["ring"] = bench_ring(args.seconds)
    results["hot_cold"] = bench_hot_cold(x_counts, x_volts)

    print("per 8-channel sample, µs (p50 / p99 / max; blocks: amortised p50)")
    for section in ("filter", "pipelines"):
        for name, v in results[section].items():
            if isinstance(v, dict):
                cols = " / ".join(f"{v[k]:7.2f}" for k in ("p50", "p99", "max") if k in v)
                print(f"  {section:9s} {name:34s} {cols}")
    print(f"  ratio sosfilt per sample / SosFilter.step: {results['filter']['ratio_sosfilt_over_step']:.1f}x")
    acq = results["acquisition"]
    print(
        f"acquisition over {acq['simulated_s']:g} s simulated "
        f"(scheduler on a VirtualClock, {acq['wall_s']:.1f} s wall):"
    )
    for key in ("amp", "myo"):
        a = acq[key]
        print(
            f"  {key} {a['rate_hz']} Hz: delivered {a['delivered']} of {a['expected']}, lost {a['lost']}, "
            f"duplicates {a['duplicates']}, gaps {a['gaps']}"
        )
    r = results["ring"]
    print(
        f"shared-memory ring at 1 kHz x{r['speedup']:g}: received {r['received']} of {r['samples']}, in order "
        f"{r['in_order']}, overrun {r['overrun']}, read_new p50 {r['read_new']['p50']:.2f} µs"
    )
    print(hot_cold_report("per call, hot (back to back) and cold (after one 1 ms loop period):", results["hot_cold"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)
    missed = missed_targets(results)
    print("targets met" if not missed else "TARGET MISSED: " + "; ".join(missed))
    return 0 if not missed else 1


#: Per-sample paths that run on the control thread, each held to PER_SAMPLE_TARGET_US at the median.
PER_SAMPLE_PATHS = ("luo_per_sample", "fukuda_per_sample", "fukuda_per_sample_with_features")
PER_SAMPLE_TARGET_US = 10.0


def missed_targets(results: dict) -> list[str]:
    """What the run missed, one line each (empty: every target met)."""
    missed = [
        f"{k} p50 {results['pipelines'][k]['p50']:.2f} µs > {PER_SAMPLE_TARGET_US:g} µs"
        for k in PER_SAMPLE_PATHS
        if results["pipelines"][k]["p50"] > PER_SAMPLE_TARGET_US
    ]
    acq, ring = results["acquisition"], results["ring"]
    missed += [f"acquisition {key}: {acq[key]['lost']} samples lost" for key in ("amp", "myo") if acq[key]["lost"]]
    if ring["received"] != ring["samples"]:
        missed.append(f"ring: received {ring['received']} of {ring['samples']}")
    return missed


if __name__ == "__main__":
    sys.exit(main())
