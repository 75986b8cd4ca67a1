"""``teleimpedance``: one command-line entry point; every subcommand lives in ``runtime/apps/commands/``.

Exit status: 0 success, 1 a run failed (a task raised, a device faulted), 2 bad usage or an invalid rig file
(one line: a :class:`~teleimpedance.runtime.apps.usage.UsageError`, of which an invalid rig file's
``ConfigError`` naming file and key is one).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from teleimpedance.runtime.apps.commands import MODULES
from teleimpedance.runtime.apps.usage import UsageError, one_line

EPILOG = """examples:
  teleimpedance demo --duration 20            # both daemons on loopback with simulated devices
  teleimpedance bench scheduler --hz 1000 --seconds 5 --json
  teleimpedance config check deploy/demo.toml
  teleimpedance <command> --help              # every command has its own examples
"""


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (what is wrong, and where the usage is) and exit status 2, like
    every other bad argument."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (usage: {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="teleimpedance",
        description="Bio-inspired compliant teleoperation runtime: daemons, experiments, benchmarks, tools.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in MODULES:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:  # bad arguments a command's own checks found, an invalid rig file (ConfigError)
        print(f"teleimpedance: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
