"""Entry points that test_launch.py (next to this file) runs in child processes through the launcher (by name, so
they live in an importable module of their own)."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

from teleimpedance.runtime.apps.usage import UsageError

NOT_CALLABLE = 42


def print_lines(n: int, *, stderr_lines: int = 0) -> int:
    """``n`` JSON events, then lines that are not events, then ``stderr_lines`` lines on stderr."""
    for i in range(n):
        print(json.dumps({"event": "tick", "i": i}))
    print("plain text")
    print("[1, 2]")  # JSON, but not an object: not an event
    print('{"event": "truncated"')
    for i in range(stderr_lines):
        print(f"err {i}", file=sys.stderr)
    return 0


def exit_with(status: int) -> int:
    return status


def returns_junk() -> str:
    return "not a status"


def typed(count: int, ratio: float, path: Path, names: tuple[str, ...] = (), flag: bool = False) -> int:
    """Prints what it received, with the Python types."""
    got = {"count": count, "ratio": ratio, "path": str(path), "names": list(names), "flag": flag}
    types = {k: type(v).__name__ for k, v in {"count": count, "ratio": ratio, "path": path, "names": names}.items()}
    print(json.dumps({"event": "args", "got": got, "types": types}))
    return 0


def positive(value: int) -> int:
    """Its own check, as the real entry points do."""
    if value <= 0:
        raise UsageError(f"value must be > 0, got {value}")
    return 0


def until_sigint() -> int:
    """Ready, then an orderly stop on SIGINT (a last event, status 0)."""
    try:  # from the first line: the parent may signal as soon as it has read "ready"
        print(json.dumps({"event": "ready", "pid": os.getpid(), "sid": os.getsid(0)}), flush=True)
        while True:
            time.sleep(0.05)
    except KeyboardInterrupt:
        print(json.dumps({"event": "stopped"}), flush=True)
    return 0


def ignores_sigint() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(json.dumps({"event": "ready"}), flush=True)
    while True:
        time.sleep(0.05)


def supervises_one() -> int:
    """A supervisor: starts ``until_sigint`` as its own child, prints that child's pid, then waits to be killed."""
    from teleimpedance.runtime.apps.launch import ChildProcess

    c = ChildProcess(until_sigint, env={"PYTHONPATH": os.environ.get("PYTHONPATH", "")}).start()
    ready = c.wait_for(lambda e: e.get("event") == "ready", timeout=30)
    print(json.dumps({"event": "child", "pid": ready["pid"]}), flush=True)
    while True:
        time.sleep(0.05)
