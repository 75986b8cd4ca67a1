"""``teleimpedance master --rig FILE``: the master daemon (glove → hand commands, feedback → glove)."""
from __future__ import annotations

from ._common import add_command


def add_parser(sub) -> None:
    p = add_command(
        sub, "master", "run the master daemon (glove → hand commands, feedback → glove)",
        "Run the rig file's [master] glove at transport.command_rate_hz: filter and scale its flexion into hand "
        "commands published over zenoh, and turn the follower's feedback into force feedback and vibration on "
        "the glove. Prints a status line (latency, end-to-end figures) and the timing table on exit.",
        ["teleimpedance master --rig deploy/demo.toml",
         "teleimpedance master --rig deploy/master-pc.toml --json",
         "teleimpedance master --rig deploy/demo.toml --duration 10"])
    p.add_argument("--rig", required=True, metavar="FILE", help="rig file (TOML)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--json", action="store_true", help="status and summary as JSON lines on stdout")
    p.add_argument("--no-rt", action="store_true", help="skip the [rt] setup (SCHED_FIFO, affinity, mlockall)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from ..daemons.run import run_daemon

    return run_daemon("master", args.rig, duration_s=args.duration, json_status=args.json, no_rt=args.no_rt)
