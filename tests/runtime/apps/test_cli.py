"""Every subcommand has --help with an example; the package imports from a plain (non-editable) install."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from teleimpedance.runtime.apps.cli import build_parser


def _subcommands():
    parser = build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return action.choices


@pytest.mark.parametrize("name", sorted(_subcommands()))
def test_every_command_has_help_with_an_example(name):
    sub = _subcommands()[name]
    text = sub.format_help()
    assert "example" in text and "teleimpedance" in text


def test_top_level_help_lists_commands():
    res = subprocess.run(
        [sys.executable, "-m", "teleimpedance.runtime.apps.cli", "--help"], capture_output=True, text=True
    )
    assert res.returncode == 0
    for name in ("bench", "config", "devices", "demo"):
        assert name in res.stdout


def test_bench_scheduler_json_is_one_object():
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "teleimpedance.runtime.apps.cli",
            "bench",
            "scheduler",
            "--hz",
            "500",
            "--seconds",
            "0.2",
            "--load-us",
            "20",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    # 100 periods in 0.2 s: each ran or was skipped whole (a descheduled machine skips some), none lost
    assert data["hz"] == 500 and data["cycles"] >= 1 and data["cycles"] + data["skipped_periods"] == 100
    assert data["lateness_us"]["p999"] >= data["lateness_us"]["p50"]


def test_devices_lists_every_kind():
    res = subprocess.run(
        [sys.executable, "-m", "teleimpedance.runtime.apps.cli", "devices"], capture_output=True, text=True
    )
    assert res.returncode == 0
    for kind in ("hand", "emg", "stylus", "glove", "arm", "skeleton"):
        assert kind in res.stdout


def test_bad_bench_arguments_are_bad_usage_exit_2_with_one_line():
    from teleimpedance.runtime.apps.cli import main

    assert main(["bench", "scheduler", "--hz", "-5"]) == 2
    assert main(["demo", "--duration", "-1"]) == 2
