"""``teleimpedance bench scheduler``: measure the real scheduler on this machine."""

from __future__ import annotations

import argparse
import json

from teleimpedance.runtime.apps.commands._common import add_command


def add_parser(sub) -> None:
    p = add_command(
        sub,
        "bench",
        "measure the runtime on this machine",
        "Benchmarks of the runtime. Side-by-side comparisons (C floor, naive loop) are in benchmarks/.",
        [
            "teleimpedance bench scheduler --hz 1000 --seconds 10 --load-us 200",
            "teleimpedance bench scheduler --hz 1000 --seconds 5 --fifo 80 --cpu 1 --json",
        ],
    )
    bsub = p.add_subparsers(dest="bench_command", metavar="WHAT", required=True)
    s = bsub.add_parser(
        "scheduler",
        help="run the scheduler with a synthetic load and report lateness, overruns, drift",
        description="Run the real scheduler for --seconds at --hz with a task that burns --load-us µs per tick.",
        epilog="example:\n  teleimpedance bench scheduler --hz 1000 --seconds 10 --load-us 200 --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--hz", type=float, default=1000.0, help="base rate (default 1000)")
    s.add_argument("--seconds", type=float, default=5.0, help="duration (default 5)")
    s.add_argument("--load-us", type=float, default=200.0, help="work per tick in µs (default 200)")
    s.add_argument("--fifo", type=int, default=0, metavar="PRIO", help="SCHED_FIFO priority 1..99 (default off)")
    s.add_argument("--cpu", type=int, action="append", default=[], help="pin to this CPU (repeatable)")
    s.add_argument(
        "--spin-us", type=int, default=50, help="final busy-wait margin in µs (default 50, as rig files; 0 = off)"
    )
    s.add_argument("--gc", choices=["slack", "disabled", "normal"], default="slack", help="GC policy (default slack)")
    s.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    s.set_defaults(func=_scheduler)


def _scheduler(args) -> int:
    from teleimpedance.runtime.apps.bench import run_scheduler_bench
    from teleimpedance.runtime.apps.report import print_timing
    from teleimpedance.runtime.apps.usage import UsageError, check_number, check_seconds

    check_number("--hz", args.hz, 0, 20000, low_open=True, unit="Hz")
    check_seconds("--seconds", args.seconds)
    check_number("--load-us", args.load_us, 0, 1e6, unit="µs")
    if not 0 <= args.fifo <= 99:
        raise UsageError(f"--fifo must be a SCHED_FIFO priority 1..99 (0 = off), got {args.fifo}")
    if not all(0 <= c <= 4095 for c in args.cpu):
        raise UsageError(f"--cpu must be CPU numbers 0..4095, got {args.cpu}")
    if not 0 <= args.spin_us <= 1000:
        raise UsageError(f"--spin-us must be 0..1000 µs, got {args.spin_us}")
    result = run_scheduler_bench(
        args.hz, args.seconds, args.load_us, fifo=args.fifo, cpus=args.cpu, spin_us=args.spin_us, gc=args.gc
    )
    snapshot = result.pop("snapshot")
    rt_lines = result.pop("rt_lines")
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_timing(snapshot, rt_lines)
        lat = result["lateness_us"]
        print(
            f"lateness p50 {lat['p50']:.1f} µs, p99 {lat['p99']:.1f} µs, p99.9 {lat['p999']:.1f} µs, "
            f"max {lat['max']:.1f} µs; overhead p50 {result['overhead_us']['p50']:.1f} µs; "
            f"drift {result['drift_ppm']:+.2f} ppm; overruns {result['overruns']}"
        )
    return 0
