"""``teleimpedance demo``: the main job (replaced by the two-daemon demo when the transport lands)."""
from __future__ import annotations

from ._common import add_command


def add_parser(sub) -> None:
    p = add_command(sub, "demo", "run the end-to-end demo on simulated devices",
                    "Run the scheduler at 1 kHz driving in-memory glove and hand devices and print timing.",
                    ["teleimpedance demo --duration 5"])
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--json", default=None)
    p.add_argument("--headless", action="store_true")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from ..bench import run_scheduler_bench
    from ..report import print_timing

    r = run_scheduler_bench(1000, args.duration, 100)
    print_timing(r["snapshot"], r["rt_lines"])
    return 0
