"""Run a Python entry point in a child process with keyword arguments, and read what it prints.

    from teleimpedance.runtime.apps.daemons.run import run_daemon

    with ChildProcess(run_daemon, {"role": "follower", "rig_path": "deploy/demo.toml", "json_status": True}) as c:
        c.wait_for(lambda e: e.get("event") == "started", timeout=30)
    c.returncode                    # run_daemon's return value (leaving the block sent SIGINT and waited)

What must hold:

- The child runs ``python -m teleimpedance.runtime.apps.launch MODULE:FUNCTION ARGUMENTS``, ``ARGUMENTS`` being
  the keyword arguments as one JSON object (paths as strings). No command line is composed from them, and
  the function is the one its CLI command calls, so both paths run the same code on the same values.
- In the child, before the call: the target must import and be callable, the arguments must bind to its
  signature, and every argument with an annotation must match it (pydantic, strict, JSON rules: an int is
  a float, a list is a tuple, a string is a ``Path``; a bool is not an int). Any failure, and a
  :class:`~teleimpedance.runtime.apps.usage.UsageError` raised by the function itself (its own checks, which
  its CLI command shares), exits with status 2 and one line on stderr. A SIGINT before the function has
  taken over signals exits quietly with status 130.
- The child's exit status is the function's return value: ``None`` is 0, an int 0..255 itself; anything else
  is reported on one line with status 1. An exception the function lets out prints its traceback (status 1).
- Here, in the supervising process: stdout and stderr are piped (stdin is ``/dev/null``) and read by two
  reader threads, so the child itself is not changed (a daemon stays single-threaded). A stdout line that is
  a JSON object is an event (``events``); any other line goes to ``other_lines``; the last ``stderr_lines``
  stderr lines are kept in ``stderr_tail``. Undecodable bytes are replaced, never an error.
- ``stop()`` sends SIGINT and waits, SIGKILL once ``timeout`` has passed; ``kill()`` sends SIGKILL at once;
  leaving a ``with`` block stops a child that is still running. ``own_session`` starts the child in a session
  of its own, so a terminal's Ctrl-C reaches only the supervisor, which then stops it.
- A child never outlives its supervisor: on Linux it asks the kernel for SIGINT when the thread that started
  it ends (``PR_SET_PDEATHSIG``; the supervisor killed, even by SIGKILL), which is the orderly stop ``stop()``
  sends, and a child whose parent is already gone when it starts exits with status 130. So a killed demo leaves
  no daemon holding its ports. Start children from a thread that lives as long as they should (the main
  thread, as every supervisor here does).
"""

from __future__ import annotations

import functools
import importlib
import inspect
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import typing
from collections import deque
from collections.abc import Callable, Mapping

CHILD_MODULE = "teleimpedance.runtime.apps.launch"
_TARGET = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
EXIT_BAD_LAUNCH = 2
EXIT_INTERRUPTED = 130
#: The supervising process's pid, for the child to check it is still there once its death signal is armed.
PARENT_ENV = "TELEIMPEDANCE_LAUNCH_PARENT"
PR_SET_PDEATHSIG = 1


def entry_point_name(entry: Callable | str) -> str:
    """``"package.module:function"`` for a function (or that string, checked); ``ValueError`` if a child
    could not import it by that name (a nested function, a lambda, something defined in ``__main__``)."""
    if isinstance(entry, str):
        name = entry
    else:
        module, qualname = getattr(entry, "__module__", None), getattr(entry, "__qualname__", None)
        if not module or not qualname or module == "__main__" or "<" in qualname:
            raise ValueError(f"{entry!r} cannot be imported by name in a child process")
        name = f"{module}:{qualname}"
    if not _TARGET.match(name):
        raise ValueError(f"entry point must be 'package.module:function', got {name!r}")
    return name


def encode_arguments(kwargs: Mapping[str, object]) -> str:
    """The keyword arguments as one JSON object; ``os.PathLike`` values become strings. ``TypeError`` for a
    value JSON cannot carry (or a key that is not a string), ``ValueError`` for NaN or infinity."""
    for key in kwargs:
        if not isinstance(key, str):
            raise TypeError(f"keyword argument names must be strings, got {key!r}")

    def _path(value):
        if isinstance(value, os.PathLike):
            return os.fspath(value)
        raise TypeError(f"{type(value).__name__} value {value!r} cannot be passed to a child process as JSON")

    return json.dumps(dict(kwargs), default=_path, allow_nan=False)


class ChildProcess:
    """One child process running ``entry(**kwargs)``; see the module docstring for what holds."""

    def __init__(
        self,
        entry: Callable | str,
        kwargs: Mapping[str, object] | None = None,
        *,
        name: str | None = None,
        own_session: bool = False,
        env: Mapping[str, str] | None = None,
        python: str = sys.executable,
        stderr_lines: int = 200,
    ) -> None:
        self.target = entry_point_name(entry)
        self.arguments = encode_arguments(kwargs or {})
        self.name = name or self.target
        self.own_session = own_session
        self.argv = [python, "-m", CHILD_MODULE, self.target, self.arguments]
        self.env = {**os.environ, **(env or {}), "PYTHONUNBUFFERED": "1", PARENT_ENV: str(os.getpid())}
        self.proc: subprocess.Popen | None = None
        self.events: list[dict] = []
        self.other_lines: list[str] = []
        self.stderr_tail: deque[str] = deque(maxlen=stderr_lines)
        self._cond = threading.Condition()
        self._readers: list[threading.Thread] = []

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> ChildProcess:
        if self.proc is not None:
            raise RuntimeError(f"{self.name}: already started")
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=self.env,
            text=True,
            errors="replace",
            bufsize=1,
            start_new_session=self.own_session,
        )
        for stream, on_line, what in (
            (self.proc.stdout, self._on_stdout, "stdout"),
            (self.proc.stderr, self._on_stderr, "stderr"),
        ):
            reader = threading.Thread(
                target=self._read, args=(stream, on_line), name=f"{self.name} {what}", daemon=True
            )
            reader.start()
            self._readers.append(reader)
        return self

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    @property
    def returncode(self) -> int | None:
        """The exit status once the child has exited (negative: killed by that signal), else ``None``."""
        return self.proc.poll() if self.proc is not None else None

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the child to exit by itself; its exit status. ``TimeoutError`` if it is still running."""
        proc = self._started()
        try:
            rc = proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise TimeoutError(f"{self.name}: still running after {timeout:g} s") from None
        self._join_readers()
        return rc

    def stop(self, timeout: float = 15.0) -> int | None:
        """SIGINT and wait, so the child shuts down in order; SIGKILL after ``timeout`` s. The exit status
        (``None`` if it was never started)."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        self._join_readers()
        return rc

    def kill(self) -> None:
        """SIGKILL: the child dies at once (nothing of its own shutdown runs)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
            self._join_readers()

    def __enter__(self) -> ChildProcess:
        return self if self.proc is not None else self.start()

    def __exit__(self, *exc) -> None:
        if self.running():
            self.stop()

    # ------------------------------------------------------------------ output
    def wait_for(self, predicate: Callable[[dict], bool], timeout: float = 10.0, start: int = 0) -> dict:
        """The first event (from index ``start``) matching ``predicate``. ``TimeoutError`` with the stderr tail
        if none came within ``timeout`` s, or if the child exited and its output ended without one."""
        return self._wait(self.events, predicate, timeout, start, "event")

    def wait_for_line(self, predicate: Callable[[str], bool], timeout: float = 10.0, start: int = 0) -> str:
        """The same over ``other_lines``: the first non-JSON stdout line matching ``predicate``."""
        return self._wait(self.other_lines, predicate, timeout, start, "line")

    def last_event(self, predicate: Callable[[dict], bool] = lambda e: True) -> dict | None:
        """The newest event matching ``predicate`` so far, else ``None``."""
        with self._cond:
            return next((e for e in reversed(self.events) if predicate(e)), None)

    def _wait(self, items: list, predicate: Callable, timeout: float, start: int, what: str):
        proc = self._started()
        end = time.monotonic() + timeout
        checked = start
        with self._cond:
            while True:
                for item in items[checked:]:
                    if predicate(item):
                        return item
                checked = max(checked, len(items))
                rc = proc.poll()
                left = end - time.monotonic()
                if rc is not None and (left <= 0 or not any(r.is_alive() for r in self._readers)):
                    raise TimeoutError(f"{self.name}: exited with status {rc} before a matching {what}" + self._tail())
                if left <= 0:
                    raise TimeoutError(
                        f"{self.name}: no matching {what} within {timeout:g} s (still running)" + self._tail()
                    )
                self._cond.wait(min(left, 0.1))

    def _tail(self) -> str:
        return "; stderr:\n" + "\n".join(self.stderr_tail)

    def _read(self, stream, on_line: Callable[[str], None]) -> None:
        for line in stream:
            with self._cond:
                on_line(line.rstrip("\n"))
                self._cond.notify_all()
        stream.close()
        with self._cond:
            self._cond.notify_all()

    def _on_stdout(self, line: str) -> None:
        try:
            event = json.loads(line)
        except ValueError:
            event = None
        if isinstance(event, dict):
            self.events.append(event)
        else:
            self.other_lines.append(line)

    def _on_stderr(self, line: str) -> None:
        self.stderr_tail.append(line)

    def _join_readers(self) -> None:
        for reader in self._readers:
            reader.join(2.0)  # a grandchild that inherited the pipes could keep them open: do not hang on it

    def _started(self) -> subprocess.Popen:
        if self.proc is None:
            raise RuntimeError(f"{self.name}: not started")
        return self.proc


# ---------------------------------------------------------------------------------------------- the child
class _BadLaunch(Exception):
    """The target or its arguments are wrong: one line, exit status 2."""


def _resolve(target: str) -> Callable:
    if not _TARGET.match(target):
        raise _BadLaunch(f"entry point must be 'package.module:function', got {target!r}")
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise _BadLaunch(f"cannot import {module_name}: {exc}") from None
    try:
        fn = functools.reduce(getattr, attr.split("."), module)
    except AttributeError:
        raise _BadLaunch(f"{module_name} has no {attr}") from None
    if not callable(fn):
        raise _BadLaunch(f"{attr} in {module_name} is not callable")
    return fn


def _bind(fn: Callable, arguments: str) -> dict:
    """The keyword arguments decoded, bound to ``fn``'s signature and checked against its annotations."""
    try:
        kwargs = json.loads(arguments)
    except ValueError as exc:
        raise _BadLaunch(f"the arguments are not JSON: {exc}") from None
    if not isinstance(kwargs, dict):
        raise _BadLaunch(f"the arguments must be a JSON object, got {type(kwargs).__name__}")
    try:
        signature = inspect.signature(fn)
        signature.bind(**kwargs)
    except (TypeError, ValueError) as exc:
        raise _BadLaunch(str(exc)) from None
    try:
        hints = typing.get_type_hints(fn)
    except Exception as exc:  # an annotation that does not resolve: the target is wrong, not the arguments
        raise _BadLaunch(f"cannot resolve the annotations: {type(exc).__name__}: {exc}") from None
    checked = {}
    for name, value in kwargs.items():
        param = signature.parameters.get(name)
        if name not in hints or param is None or param.kind is param.VAR_KEYWORD:
            checked[name] = value
            continue
        from pydantic import TypeAdapter, ValidationError

        try:
            checked[name] = TypeAdapter(hints[name]).validate_json(json.dumps(value), strict=True)
        except ValidationError:
            wanted = param.annotation if isinstance(param.annotation, str) else inspect.formatannotation(hints[name])
            raise _BadLaunch(f"argument {name}={value!r} is not {wanted}") from None
    return checked


def _exit_status(target: str, result: object) -> int:
    if result is None:
        return 0
    if isinstance(result, int) and 0 <= result <= 255:
        return int(result)
    print(f"{target}: returned {result!r}, not an exit status (0..255)", file=sys.stderr)
    return 1


def _stop_with_parent() -> bool:
    """Arm SIGINT for when the supervisor goes (Linux); whether it is still there (``False``: it went first)."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith("linux"):
        return True
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGINT))
    return os.getppid() == int(parent)  # checked after arming: a parent that died before is seen here


def child_main(argv: list[str]) -> int:
    """What the child runs: ``argv`` is ``[MODULE:FUNCTION, ARGUMENTS_JSON]``. Returns the exit status."""
    from teleimpedance.runtime.apps.usage import UsageError

    try:
        if not _stop_with_parent():
            print("launch: the supervising process is gone: not starting", file=sys.stderr)
            return EXIT_INTERRUPTED
    except KeyboardInterrupt:  # the parent went while arming
        return EXIT_INTERRUPTED
    if len(argv) != 2:
        print(f"launch: error: usage: python -m {CHILD_MODULE} MODULE:FUNCTION ARGUMENTS_JSON", file=sys.stderr)
        return EXIT_BAD_LAUNCH
    target, arguments = argv
    try:
        fn = _resolve(target)
        kwargs = _bind(fn, arguments)
        return _exit_status(target, fn(**kwargs))
    except (_BadLaunch, UsageError) as exc:
        print(f"{target}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_BAD_LAUNCH
    except KeyboardInterrupt:
        print(f"{target}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(child_main(sys.argv[1:]))
