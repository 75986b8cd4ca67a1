"""``teleimpedance view``: its help, and bad input refused with status 2 and one line before anything starts;
a recording written to a Rerun file; the priority of the processes that watch the rig."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.recorder import McapSink
from teleimpedance.runtime.transport import wire
from tests.conftest import free_port
from tests.runtime.apps.viewer.conftest import read_rrd


def test_view_has_help_with_examples(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["view", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "examples:" in out and "teleimpedance view runs/" in out and "--save" in out


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["view", "--web-port", "0"], "web_port must be a TCP port"),
        (["view", "--web-port", "9999", "--grpc-port", "9999"], "must differ"),
        (["view", "--connect", "tcp/127.0.0.1:1", "--rig-name", "no spaces"], "rig name"),
        (["view", "--duration", "-1"], "duration"),
        (["view", "missing.mcap"], "no recording at missing.mcap"),
        (["view", "--rig", "nonexistent.toml"], "nonexistent.toml"),
        # before: "port 9090 on garbage (--web-port) is already in use", whatever the port's state
        (["view", "--connect", "tcp/127.0.0.1:1", "--bind", "garbage"], "bind must be an IP address"),
        (["view", "missing.mcap", "--bind", "300.1.1.1"], "bind must be an IP address"),
        (["view", "missing.mcap", "--web-port", "0"], "web_port must be a TCP port"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, says, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1


def test_a_port_in_use_is_named_with_the_option_that_sets_it(capsys):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        assert (
            main(["view", "--connect", "tcp/127.0.0.1:1", "--web-port", str(port), "--grpc-port", str(free_port())])
            == 2
        )
    err = capsys.readouterr().err
    assert f"port {port} on 127.0.0.1 (--web-port) is already in use" in err


def test_a_recording_is_written_to_a_rerun_file_without_serving(tmp_path, capsys):
    sink = McapSink(tmp_path / "run.mcap")
    for i in range(50):
        msg = wire.HandStateMsg((0.2,) * 6, (0.0,) * 6, (0.3,) * 6)
        payload = wire.encode(msg, source=1, seq=i + 1, send_ns=i)
        sink.write_sample("teleimpedance/demo/follower/state", payload, 1_790_000_000_000_000_000 + i * 5_000_000)
    sink.close()
    out = tmp_path / "run.rrd"
    assert main(["view", str(tmp_path / "run.mcap"), "--save", str(out), "--no-serve"]) == 0
    assert "50 messages (0 invalid), follower hand" in capsys.readouterr().out
    assert len([r for r in read_rrd(out)["/forces/fingertip"] if r.get("time")]) == 50
    assert main(["view", str(tmp_path / "run.mcap"), "--no-serve"]) == 2  # nothing to do


def _nice_after(nice: int) -> subprocess.CompletedProcess:
    code = (
        "import os; from teleimpedance.runtime.apps.background import lower_priority; "
        f"print(lower_priority({nice})); print(os.getpriority(os.PRIO_PROCESS, 0))"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)


def test_a_watching_process_raises_its_nice_value_and_never_lowers_it():
    raised = _nice_after(10)
    assert raised.stdout.splitlines()[-1] == "10" and "→ 10" in raised.stdout
    kept = subprocess.run(
        [
            "nice",
            "-n",
            "15",
            sys.executable,
            "-c",
            "import os; from teleimpedance.runtime.apps.background import lower_priority; "
            "print(lower_priority(10)); print(os.getpriority(os.PRIO_PROCESS, 0))",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert kept.stdout.splitlines()[-1] == "15"  # already nicer: kept
    assert "UsageError" in _nice_after(20).stderr


def test_the_recorder_refuses_a_nice_value_out_of_range(tmp_path, capsys):
    assert main(["record", "--connect", "tcp/127.0.0.1:1", "--out", str(tmp_path / "x.mcap"), "--nice", "25"]) == 2
    assert "nice must be an integer 0..19" in capsys.readouterr().err


@pytest.mark.timeout(120)
def test_the_web_server_does_not_outlive_a_killed_viewer(tmp_path):
    """The supervisor SIGKILLs a viewer that does not stop in time; its ``rerun`` server child must go with it
    (seen before the fix: servers left listening on loopback after a killed ``demo --view``)."""
    import time

    from teleimpedance.runtime.apps.launch import ChildProcess
    from teleimpedance.runtime.apps.viewer.live import run_viewer
    from teleimpedance.runtime.apps.viewer.server import port_free

    web, grpc = free_port(), free_port()
    kwargs = {"connect": ["tcp/127.0.0.1:1"], "web_port": web, "grpc_port": grpc, "json_events": True}
    viewer = ChildProcess(run_viewer, kwargs, name="viewer").start()
    try:
        viewer.wait_for(lambda e: e.get("event") == "serving", timeout=60)
        assert not port_free("127.0.0.1", web)
    finally:
        viewer.kill()  # SIGKILL: none of the viewer's own shutdown runs
    end = time.monotonic() + 10
    while not (port_free("127.0.0.1", web) and port_free("127.0.0.1", grpc)) and time.monotonic() < end:
        time.sleep(0.1)
    assert port_free("127.0.0.1", web) and port_free("127.0.0.1", grpc), "the rerun server outlived its viewer"
