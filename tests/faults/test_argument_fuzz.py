"""The argument fuzzer (issue #11, item 6): every command refuses a bad argument with one line and exit status 2,
before it starts anything.

Before: ``config check`` of a non-UTF-8 file or a directory, ``follower --rig DIR``, ``emulate inspire --baud 0``,
``--link DIR``, ``record --connect garbage``, a missing ``--zenoh-config`` (whose message named a ``[recorder]``
section that does not exist), ``--out DIR``, ``latency --connect garbage`` and ``--duration inf`` printed
tracebacks; ``--baud -9600``, ``--turnaround -1``, ``--stiffness nan`` and ``follower --duration -1`` were
accepted. (``--baud 0``, ``--sim-object unicorn`` with the sim backend, ``--rig-name 'a/**'``, ``--duration
inf``, ``--baud -9600``, ``--turnaround -1``, ``--stiffness nan`` and ``--duration -1`` were already refused
when this suite was written; ``--duration 1e300`` still overflowed.)

The cases come from the CLI's own parser: every option of every command whose type is a number gets NaN, ±inf,
±1e300 (floats) or ±10¹² (integers); every option that names a file or a folder gets the wrong kind of path
(a folder for a file, a file for a folder, a missing path, a non-UTF-8 file for a rig file); every endpoint
option gets garbage. A new option is covered without editing this file, except a string option this file
does not know, which fails until it is classified in :data:`TEXT_OPTIONS` or :data:`PATH_KINDS`. Each case runs
``teleimpedance`` in process under a 20 s alarm (a refused argument is refused at once); hypothesis then
combines up to three bad arguments in one command line.
"""

from __future__ import annotations

import argparse
import gc
import signal
from pathlib import Path

from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from teleimpedance.runtime.apps.cli import build_parser, main

from .harness import record, seed_value

ROOT = Path(__file__).resolve().parents[2]
DEMO_RIG = str(ROOT / "deploy" / "demo.toml")
#: String options that are free text (any value is the command's to judge at run time, not a path or endpoint).
TEXT_OPTIONS = {"address", "left_address", "right_address", "can", "can_interface"}
#: String options that name a path, by kind: the wrong kinds of path are the hostile values.
PATH_KINDS = {
    "rig": "rig",
    "file": "rig",
    "zenoh_config": "input",
    "recover": "input",
    "skill": "input",
    "demos": "demos",
    "keep": "folder",
    "link": "link",
    "json": "output",
    "plot": "output",
    "out": "output",
    "plots": "folder",
    "sim_object": "object",
    "rig_name": "rig name",
    "bind": "address",
    "save": "output",
}
#: ``demo --out`` is the run folder, not a file.
FOLDER_OPTIONS = {("demo", "out")}


def leaves(
    parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
) -> dict[tuple[str, ...], argparse.ArgumentParser]:
    """Every runnable command: its words and its parser."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return {prefix: parser}
    out = {}
    for name, sub in subs[0].choices.items():
        out.update(leaves(sub, (*prefix, name)))
    return out


def base_argv(words: tuple[str, ...], tmp: Path) -> list[str]:
    """A valid, quick command line for ``words`` (a hostile option is added to it)."""
    head = words[0]
    if head in ("follower", "master"):
        return [*words, "--rig", DEMO_RIG, "--duration", "0.1", "--no-rt"]
    if head == "record":
        return [*words, "--connect", "tcp/127.0.0.1:9", "--out", str(tmp / "r.mcap"), "--duration", "0.1"]
    if head == "latency":
        return [*words, "--connect", "tcp/127.0.0.1:9", "--timeout", "0.1", "--count", "1"]
    if head == "emulate":
        return [*words, "inspire", "--duration", "0.1", "--link", str(tmp / "tty")]
    if head == "bench":
        return [*words, "--seconds", "0.05"]
    if head == "demo":
        return [*words, "--duration", "0.1"]
    if head == "calibrate":
        return [*words, "--driver", "sim"]
    if words == ("config", "check"):
        return [*words, DEMO_RIG]
    return list(words)


def hostile_paths(tmp: Path) -> dict[str, list[str]]:
    folder = tmp / "a-folder"
    folder.mkdir(exist_ok=True)
    regular = tmp / "a-file"
    regular.write_text("x")
    binary = tmp / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00[rig]\n")
    missing = str(tmp / "missing" / "nothing.toml")
    return {
        "rig": [str(folder), str(binary), missing],
        "input": [str(folder), missing],
        "output": [str(folder), str(regular / "under-a-file")],
        "folder": [str(regular)],
        "demos": [missing, str(regular)],  # a folder of demos is valid; a file that is not one is not
        "link": [str(folder), str(regular), str(tmp / "no-such-folder" / "tty")],
        "endpoint": ["garbage", "tcp/", "tcp/127.0.0.1:9 x"],
        "object": ["unicorn", ""],
        "rig name": ["a/**", "", "x y", "a\nb"],
        "address": ["garbage", "", "300.1.1.1"],
    }


def cases(tmp: Path) -> list[tuple[list[str], str, str]]:
    """``(argv, option, value)``: the base command line of a command with one hostile argument."""
    paths = hostile_paths(tmp)
    out = []
    for words, parser in leaves(build_parser()).items():
        base = base_argv(words, tmp)
        for action in parser._actions:
            if not action.option_strings and action.dest != "file":
                continue
            flag = action.option_strings[0] if action.option_strings else None
            if flag in ("-h", "--help") or action.nargs == 0 or action.choices is not None:
                continue
            if action.type is float:
                values = ["nan", "inf", "-inf", "1e300", "-1e300"]
            elif action.type is int and action.dest in ("seed", "trial"):
                values = ["-1"]  # any other integer is a valid seed or draw (numpy refuses negative ones)
            elif action.type is int:
                values = [str(10**12), str(-(10**12))]
            elif action.dest == "connect":
                values = paths["endpoint"]
            elif action.dest in TEXT_OPTIONS:
                continue
            else:
                kind = "folder" if (words[0], action.dest) in FOLDER_OPTIONS else PATH_KINDS.get(action.dest)
                assert kind is not None, f"classify {' '.join(words)} {flag or action.dest} in this file"
                values = paths[kind]
            for value in values:
                if flag is None:  # the positional file of config check
                    argv = [*words, value]
                else:
                    argv = _with(base, flag, value)
                out.append((argv, flag or action.dest, value))
    return out


def _with(argv: list[str], flag: str, value: str) -> list[str]:
    """``argv`` with ``flag`` set to ``value`` (replaced if present; ``--flag=value`` so "-inf" is a value)."""
    out, skip = [], False
    for i, a in enumerate(argv):
        if skip:
            skip = False
            continue
        if a == flag:
            skip = i + 1 < len(argv)
            continue
        if a.startswith(flag + "="):
            continue
        out.append(a)
    return [*out, f"{flag}={value}"]


class Hung(Exception):
    pass


def refused(argv: list[str], capsys) -> tuple[int, list[str]]:
    """Run ``teleimpedance argv`` in process; its status and stderr lines. A run that has not refused within
    20 s is a failure (a refused argument never gets as far as starting anything)."""

    def alarm(signum, frame):
        raise Hung(" ".join(argv))

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM)}
    signal.signal(signal.SIGALRM, alarm)
    signal.alarm(20)
    try:
        try:
            status = main(argv)
        except SystemExit as exc:  # argparse's own errors
            status = int(exc.code or 0)
    finally:
        signal.alarm(0)
        for s, h in handlers.items():
            signal.signal(s, h)
        gc.enable()
    return status, capsys.readouterr().err.strip().splitlines()


CHECKED: list[int] = [0]


def test_every_command_refuses_each_bad_argument_with_one_line(tmp_path, capsys):
    failures = []
    all_cases = cases(tmp_path)
    assert len(all_cases) > 100  # the parser was walked
    for argv, _, _ in all_cases:
        try:
            status, err = refused(argv, capsys)
        except Exception as exc:  # a traceback the CLI let through, or Hung
            status, err = -1, [repr(exc)[:300]]
        if status != 2 or len(err) != 1:
            failures.append((" ".join(argv), status, err[-3:]))
    CHECKED[0] += len(all_cases)
    assert not failures, "\n".join(map(str, failures))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@seed(seed_value())
@given(data=st.data())
def test_several_bad_arguments_at_once_are_refused_with_one_line(tmp_path_factory, capsys, data):
    tmp = tmp_path_factory.mktemp("args")
    by_command: dict[tuple[str, ...], list[tuple[list[str], str, str]]] = {}
    for case in cases(tmp):
        by_command.setdefault(tuple(case[0][:2]), []).append(case)
    command = data.draw(st.sampled_from(sorted(by_command)))
    picked = data.draw(st.lists(st.sampled_from(by_command[command]), min_size=1, max_size=3))
    argv = picked[0][0]
    for _, option, value in picked[1:]:
        if option.startswith("-"):
            argv = _with(argv, option, value)
    status, err = refused(argv, capsys)
    CHECKED[0] += 1
    assert status == 2 and len(err) == 1, (argv, status, err)


def test_zz_report_argument_fuzz():
    record(
        "argument fuzzer (every option of every command; hypothesis combinations)",
        "a bad argument: one line, exit 2, nothing started",
        f"{CHECKED[0]} command lines, every one refused with one line and exit 2",
        command_lines=CHECKED[0],
    )


def test_a_rig_file_with_a_newline_in_a_value_is_refused_on_one_line(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text('[follower]\nzenoh_config = "a\\nb"\n')
    status, err = refused(["config", "check", str(rig)], capsys)
    assert status == 2 and len(err) == 1 and "a\\nb" in err[0], err
