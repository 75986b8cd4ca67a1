"""Helpers shared by subcommands: consistent help formatting with examples."""
from __future__ import annotations

import argparse


def add_command(subparsers, name: str, help: str, description: str, examples: list[str]) -> argparse.ArgumentParser:
    """Register ``name`` with a description and an ``examples:`` epilog (every command has one)."""
    epilog = "examples:\n" + "\n".join(f"  {e}" for e in examples)
    return subparsers.add_parser(
        name, help=help, description=description, epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
