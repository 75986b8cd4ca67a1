"""``teleimpedance follower --rig FILE``: the follower daemon (1 kHz hand loop behind zenoh)."""
from __future__ import annotations

from ._common import add_command


def add_parser(sub) -> None:
    p = add_command(
        sub, "follower", "run the follower daemon (hand loop, watchdog, state and feedback over zenoh)",
        "Run the 1 kHz hand loop of the rig file's [follower] hand: commands from the master (zenoh), the hand "
        "pipeline (contact, stiffness identification, DCP, impedance), state and feedback back, and a watchdog "
        "that puts the hand in its safe state when commands stop. Prints a status line at [scheduler] status_hz "
        "and the timing table on exit (Ctrl-C or SIGTERM stop it cleanly).",
        ["teleimpedance follower --rig deploy/demo.toml",
         "teleimpedance follower --rig deploy/follower-pc.toml --json     # JSON lines for a supervisor",
         "teleimpedance follower --rig deploy/demo.toml --duration 10"])
    p.add_argument("--rig", required=True, metavar="FILE", help="rig file (TOML)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--json", action="store_true", help="status and summary as JSON lines on stdout")
    p.add_argument("--no-rt", action="store_true", help="skip the [rt] setup (SCHED_FIFO, affinity, mlockall)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from ..daemons.run import run_daemon

    return run_daemon("follower", args.rig, duration_s=args.duration, json_status=args.json, no_rt=args.no_rt)
