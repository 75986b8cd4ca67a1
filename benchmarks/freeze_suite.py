"""Run pytest while the whole process group is frozen now and then, as a descheduled VM would be.

CI runs on a noisy 2-core VM whose processes sometimes do not run for tens of milliseconds. A test that judges
wall-clock delivery (messages counted in a fixed time, "no timeout", "arrived within N ms") passes on a quiet
machine and fails there. This tool finds such tests: it starts pytest in its own process group and sends that
group SIGSTOP for ``--stop-ms`` every 0.1–0.5 s (uniformly random), then SIGCONT, until pytest exits.

Every process of the group is frozen together (pytest, daemon subprocesses, device hosts), so the monotonic
clock runs on while nothing is scheduled. A test that SIGSTOPs a child itself (the MYO hung-host test) is
continued by the next SIGCONT and cannot pass under this tool; that is the tool's artefact, not a defect.

Example::

    .venv/bin/python benchmarks/freeze_suite.py --stop-ms 50 tests/test_daemons_feedback.py
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="example: .venv/bin/python benchmarks/freeze_suite.py --stop-ms 50 tests/test_daemons_feedback.py",
    )
    ap.add_argument("--stop-ms", type=float, default=50.0, help="how long each freeze lasts (default 50 ms)")
    ap.add_argument("--gap-s", type=float, nargs=2, default=(0.1, 0.5), metavar=("MIN", "MAX"),
                    help="running time between freezes, uniform in [MIN, MAX] s (default 0.1 0.5)")
    ap.add_argument("--seed", type=int, default=None, help="seed for the gaps (default: random)")
    ap.add_argument("pytest_args", nargs="*", default=["tests"], help="passed to pytest (default: tests)")
    args = ap.parse_args(argv)
    if args.stop_ms <= 0 or not 0 < args.gap_s[0] <= args.gap_s[1]:
        ap.error("--stop-ms must be > 0 and --gap-s MIN MAX must satisfy 0 < MIN <= MAX")
    rng = random.Random(args.seed)
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args.pytest_args],
                            start_new_session=True)
    freezes, frozen_s = 0, 0.0
    try:
        while proc.poll() is None:
            time.sleep(rng.uniform(*args.gap_s))
            try:
                os.killpg(proc.pid, signal.SIGSTOP)
            except ProcessLookupError:
                break
            try:
                time.sleep(args.stop_ms / 1000)
            finally:
                os.killpg(proc.pid, signal.SIGCONT)
            freezes += 1
            frozen_s += args.stop_ms / 1000
    except KeyboardInterrupt:
        os.killpg(proc.pid, signal.SIGCONT)
        os.killpg(proc.pid, signal.SIGINT)
    except ProcessLookupError:
        pass
    code = proc.wait()
    print(f"freeze_suite: {freezes} freezes of {args.stop_ms:g} ms ({frozen_s:.1f} s frozen); pytest exit {code}")
    return code


if __name__ == "__main__":
    sys.exit(main())
