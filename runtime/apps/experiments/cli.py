"""What every ``teleimpedance experiment`` command does first: validate its settings, report bad ones as bad usage."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def checked_settings(args, settings_from_args: Callable[[Any], Any], name: str):
    """``(console, settings)``: a stderr console for progress and messages, and the experiment's settings built
    from ``args`` and checked, before anything runs: every number finite, ``--json`` a file and ``--plots`` a
    folder that can be written, then the experiment's own ``Settings.check()``. Invalid settings are printed as
    one line naming the command, and ``settings`` is ``None``: the caller returns exit status 2."""
    import math
    import sys

    from rich.console import Console

    from teleimpedance.runtime.apps.usage import UsageError, check_output_dir, check_output_file, one_line

    console = Console(stderr=True)
    try:
        for key, value in vars(args).items():
            if isinstance(value, float) and not math.isfinite(value):
                raise UsageError(f"--{key.replace('_', '-')} must be a finite number, got {value}")
            if key in ("seed", "trial") and isinstance(value, int) and value < 0:
                raise UsageError(f"--{key} must be >= 0 (a random draw's index), got {value}")
        if getattr(args, "json", None) is not None:
            check_output_file("--json", args.json)
        if getattr(args, "plots", None) is not None:
            check_output_dir("--plots", args.plots)
        settings = settings_from_args(args)
        settings.check()
    except ValueError as exc:  # a UsageError, or the settings' own check
        print(f"teleimpedance experiment {name}: {one_line(str(exc))}", file=sys.stderr)  # one line, never wrapped
        return console, None
    return console, settings
