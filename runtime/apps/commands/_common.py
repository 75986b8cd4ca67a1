"""Helpers shared by subcommands: consistent help formatting with examples."""

from __future__ import annotations

import argparse


def add_command(subparsers, name: str, help: str, description: str, examples: list[str]) -> argparse.ArgumentParser:
    """Register ``name`` with a description and an ``examples:`` epilog (every command has one)."""
    epilog = "examples:\n" + "\n".join(f"  {e}" for e in examples)
    return subparsers.add_parser(
        name,
        help=help,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def add_daemon_command(
    subparsers, role: str, help: str, description: str, examples: list[str], *, skill: bool = False
) -> argparse.ArgumentParser:
    """Register the ``follower`` or ``master`` daemon: ``--rig``, ``--duration``, ``--json``, ``--no-rt``, run by
    :func:`~teleimpedance.runtime.apps.daemons.run.run_daemon` (imported when it runs: zenoh stays out of
    ``--help``); returns the parser, for a command's own flags (the follower's ``--viewer``)."""
    p = add_command(subparsers, role, help, description, examples)
    p.add_argument("--rig", required=True, metavar="FILE", help="rig file (TOML)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    p.add_argument("--json", action="store_true", help="status and summary as JSON lines on stdout")
    p.add_argument("--no-rt", action="store_true", help="skip the [rt] setup (SCHED_FIFO, affinity, mlockall)")
    if skill:
        p.add_argument(
            "--skill", default=None, metavar="FILE", help="play this learned skill (arm rigs; overrides [master] skill)"
        )

    def _run(args) -> int:
        from teleimpedance.runtime.apps.daemons.run import run_daemon

        extra = {"skill": args.skill} if skill and args.skill is not None else {}
        viewer = getattr(args, "viewer", False)  # the follower's --viewer (MuJoCo's window)
        return run_daemon(
            role, args.rig, duration_s=args.duration, json_status=args.json, no_rt=args.no_rt, viewer=viewer, **extra
        )

    p.set_defaults(func=_run)
    return p
