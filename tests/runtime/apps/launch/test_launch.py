"""The child-process launcher (runtime/apps/launch.py): a named entry point with keyword arguments in a child,
its output read here, its exit status its return value; a wrong entry point or wrong arguments exit 2 with one
line; ``stop()`` is SIGINT then SIGKILL after the timeout."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleimpedance.runtime.apps.launch import CHILD_MODULE, ChildProcess, encode_arguments, entry_point_name
from tests.conftest import REPO_ROOT
from tests.runtime.apps.launch import launch_children

ENV = {"PYTHONPATH": str(REPO_ROOT)}  # the children import this folder's launch_children wherever pytest runs from


def child(entry, kwargs=None, **kw) -> ChildProcess:
    return ChildProcess(entry, kwargs, env=ENV, **kw)


def one_error_line(c: ChildProcess) -> str:
    lines = [line for line in c.stderr_tail if line.strip()]
    assert len(lines) == 1, lines
    return lines[0]


def test_json_lines_are_events_and_other_lines_are_kept_in_order():
    c = child(launch_children.print_lines, {"n": 3, "stderr_lines": 2}).start()
    assert c.wait(30) == 0
    assert c.events == [{"event": "tick", "i": 0}, {"event": "tick", "i": 1}, {"event": "tick", "i": 2}]
    assert c.other_lines == ["plain text", "[1, 2]", '{"event": "truncated"']
    assert list(c.stderr_tail) == ["err 0", "err 1"]
    assert c.last_event() == {"event": "tick", "i": 2}
    assert c.last_event(lambda e: e["i"] == 0) == {"event": "tick", "i": 0}


def test_wait_for_finds_an_event_and_a_line_and_a_child_that_ended_without_one_is_reported():
    c = child(launch_children.print_lines, {"n": 5}).start()
    assert c.wait_for(lambda e: e["i"] == 3, timeout=30) == {"event": "tick", "i": 3}
    assert c.wait_for_line(lambda line: line.startswith("plain"), timeout=30) == "plain text"
    with pytest.raises(TimeoutError, match="exited with status 0 before a matching event"):
        c.wait_for(lambda e: e["i"] == 99, timeout=30)
    with pytest.raises(TimeoutError, match=r"no matching event within 0\.2 s \(still running\)"):
        with child(launch_children.until_sigint) as running:
            running.wait_for(lambda e: e["event"] == "ready", timeout=30)
            running.wait_for(lambda e: e["event"] == "never", timeout=0.2)


def test_the_stderr_tail_is_bounded_to_the_last_lines():
    c = child(launch_children.print_lines, {"n": 0, "stderr_lines": 500}, stderr_lines=50).start()
    assert c.wait(30) == 0
    assert len(c.stderr_tail) == 50 and c.stderr_tail[0] == "err 450" and c.stderr_tail[-1] == "err 499"


@pytest.mark.parametrize("status", [0, 3, 255])
def test_the_exit_status_is_the_return_value(status):
    assert child(launch_children.exit_with, {"status": status}).start().wait(30) == status


def test_a_return_value_that_is_no_exit_status_is_status_1_with_a_line():
    c = child(launch_children.returns_junk).start()
    assert c.wait(30) == 1
    assert one_error_line(c) == (
        "tests.runtime.apps.launch.launch_children:returns_junk: returned 'not a status', not an exit status (0..255)"
    )


def test_arguments_arrive_with_their_annotated_types():
    c = child(launch_children.typed, {"count": 3, "ratio": 2, "path": Path("/tmp/x"), "names": ("a", "b")}).start()
    assert c.wait(30) == 0
    got = c.wait_for(lambda e: e["event"] == "args", timeout=1)
    assert got["got"] == {"count": 3, "ratio": 2.0, "path": "/tmp/x", "names": ["a", "b"], "flag": False}
    assert got["types"] == {"count": "int", "ratio": "float", "path": "PosixPath", "names": "tuple"}


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"count": "3", "ratio": 1.0, "path": "p"}, "argument count='3' is not int"),
        ({"count": 1.5, "ratio": 1.0, "path": "p"}, "argument count=1.5 is not int"),
        ({"count": True, "ratio": 1.0, "path": "p"}, "argument count=True is not int"),
        ({"count": 1, "ratio": 1.0, "path": "p", "flag": 1}, "argument flag=1 is not bool"),
        ({"count": 1, "ratio": 1.0, "path": "p", "names": ["a", 2]}, "argument names=['a', 2] is not tuple[str, ...]"),
        ({"count": 1, "ratio": 1.0}, "missing a required argument: 'path'"),
        ({"count": 1, "ratio": 1.0, "path": "p", "colour": "red"}, "got an unexpected keyword argument 'colour'"),
    ],
)
def test_arguments_that_fail_validation_exit_2_with_one_line_and_the_function_never_runs(kwargs, message):
    c = child(launch_children.typed, kwargs).start()
    assert c.wait(30) == 2
    assert one_error_line(c) == f"tests.runtime.apps.launch.launch_children:typed: error: {message}"
    assert c.events == [] and c.other_lines == []


def test_the_functions_own_usage_error_exits_2_with_its_line():
    c = child(launch_children.positive, {"value": -1}).start()
    assert c.wait(30) == 2
    assert one_error_line(c) == "tests.runtime.apps.launch.launch_children:positive: error: value must be > 0, got -1"
    assert child(launch_children.positive, {"value": 1}).start().wait(30) == 0


@pytest.mark.parametrize(
    ("target", "message"),
    [
        ("tests.runtime.apps.launch.launch_children:nope", "tests.runtime.apps.launch.launch_children has no nope"),
        (
            "tests.runtime.apps.launch.launch_children:NOT_CALLABLE",
            "NOT_CALLABLE in tests.runtime.apps.launch.launch_children is not callable",
        ),
        ("tests.no_such_module:f", "cannot import tests.no_such_module: No module named 'tests.no_such_module'"),
    ],
)
def test_a_bad_entry_point_exits_2_with_one_line(target, message):
    c = child(target).start()
    assert c.wait(30) == 2
    assert one_error_line(c) == f"{target}: error: {message}"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["not a target", "{}"], "not a target: error: entry point must be 'package.module:function'"),
        (
            ["tests.runtime.apps.launch.launch_children:exit_with", "[3]"],
            "error: the arguments must be a JSON object, got list",
        ),
        (["tests.runtime.apps.launch.launch_children:exit_with", "{status: 3}"], "error: the arguments are not JSON"),
        (["tests.runtime.apps.launch.launch_children:exit_with"], "launch: error: usage: python -m"),
    ],
)
def test_a_malformed_child_command_line_exits_2_with_one_line(argv, message):
    res = subprocess.run(
        [sys.executable, "-m", CHILD_MODULE, *argv],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, **ENV},
    )
    assert res.returncode == 2 and res.stdout == ""
    assert len(res.stderr.splitlines()) == 1 and message in res.stderr, res.stderr


def test_stop_sends_sigint_and_the_child_shuts_down_in_order():
    c = child(launch_children.until_sigint).start()
    c.wait_for(lambda e: e["event"] == "ready", timeout=30)
    assert c.running() and c.returncode is None
    assert c.stop(timeout=15) == 0
    assert c.events[-1] == {"event": "stopped"} and not c.running()


def test_a_child_that_ignores_sigint_is_killed_after_the_timeout():
    c = child(launch_children.ignores_sigint).start()
    c.wait_for(lambda e: e["event"] == "ready", timeout=30)
    t0 = time.monotonic()
    assert c.stop(timeout=0.5) == -signal.SIGKILL
    assert 0.5 <= time.monotonic() - t0 < 10


def test_kill_is_immediate_and_leaving_the_block_stops_a_running_child():
    c = child(launch_children.ignores_sigint).start()
    c.wait_for(lambda e: e["event"] == "ready", timeout=30)
    c.kill()
    assert c.returncode == -signal.SIGKILL
    with child(launch_children.until_sigint) as c:
        c.wait_for(lambda e: e["event"] == "ready", timeout=30)
    assert c.returncode == 0 and c.events[-1] == {"event": "stopped"}


def test_a_sigint_before_the_function_runs_exits_130_with_one_line():
    c = child("tests.runtime.apps.launch.launch_slow_import:never_reached").start()
    deadline = time.monotonic() + 30
    while "importing" not in c.stderr_tail and time.monotonic() < deadline:
        time.sleep(0.01)
    c.proc.send_signal(signal.SIGINT)
    assert c.wait(30) == 130
    assert list(c.stderr_tail) == [
        "importing",
        "tests.runtime.apps.launch.launch_slow_import:never_reached: interrupted",
    ]


@pytest.mark.parametrize("own_session", [False, True])
def test_own_session_puts_the_child_in_a_session_of_its_own(own_session):
    with child(launch_children.until_sigint, own_session=own_session) as c:
        ready = c.wait_for(lambda e: e["event"] == "ready", timeout=30)
    assert (ready["sid"] == ready["pid"]) is own_session
    assert (ready["sid"] == os.getsid(0)) is not own_session


def test_what_cannot_be_launched_is_a_typed_error_here_before_any_process_starts():
    assert entry_point_name(launch_children.typed) == "tests.runtime.apps.launch.launch_children:typed"
    with pytest.raises(ValueError, match="cannot be imported by name"):
        entry_point_name(lambda: 0)
    with pytest.raises(ValueError, match=r"package\.module:function"):
        entry_point_name("no colon")
    with pytest.raises(TypeError, match="object value"):
        encode_arguments({"x": object()})
    with pytest.raises(ValueError, match="not JSON compliant"):
        encode_arguments({"x": math.nan})
    with pytest.raises(TypeError, match="names must be strings"):
        encode_arguments({1: 2})
    assert encode_arguments({"p": Path("/a"), "t": (1, 2)}) == '{"p": "/a", "t": [1, 2]}'
    c = ChildProcess(launch_children.exit_with, {"status": 1})
    assert c.stop() is None and c.returncode is None
    with pytest.raises(RuntimeError, match="not started"):
        c.wait_for(lambda e: True)


def _gone(pid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        # a zombie still answers kill(0): it has exited, only its (dead) parent's reaper is missing
        try:
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                return True
        except OSError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_child_stops_when_its_supervisor_is_killed_outright():
    # supervisor → grandchild; SIGKILL the supervisor: the grandchild gets SIGINT from the kernel and stops
    with child(launch_children.supervises_one) as sup:
        pid = sup.wait_for(lambda e: e.get("event") == "child", timeout=60)["pid"]
        assert not _gone(pid, 0.5)  # running while its supervisor is
        sup.kill()
        assert _gone(pid, 15), f"pid {pid} outlived its SIGKILLed supervisor"


def test_a_child_whose_supervisor_is_already_gone_does_not_start():
    # told a parent pid that is not its parent: as if the supervisor had died before the child armed its signal
    target = entry_point_name(launch_children.until_sigint)
    env = {**os.environ, **ENV, "TELEIMPEDANCE_LAUNCH_PARENT": "1"}
    res = subprocess.run(
        [sys.executable, "-m", CHILD_MODULE, target, "{}"], env=env, capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 130 and res.stdout == ""
    assert res.stderr.strip() == "launch: the supervising process is gone: not starting"
