"""``teleimpedance latency`` against a running follower process: RTT, one-way and clock offset on one host."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import textwrap

from teleimpedance.runtime.daemons.process import DaemonProcess


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_latency_cli_measures_a_running_follower(tmp_path):
    port = free_port()
    rig = tmp_path / "rig.toml"
    rig.write_text(textwrap.dedent(f"""
        [rig]
        name = "lat{port}"
        [follower]
        listen = ["tcp/127.0.0.1:{port}"]
        [devices.hand]
        kind = "hand"
        driver = "memory"
    """))
    with DaemonProcess("follower", str(rig)) as follower:
        follower.wait_for(lambda e: e.get("event") == "started", timeout=30)
        out = subprocess.run(
            [sys.executable, "-m", "teleimpedance.runtime.cli", "latency", "--connect", f"tcp/127.0.0.1:{port}",
             "--count", "200", "--rate", "500", "--json"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    assert r["rig"] == f"lat{port}" and r["target"] == "follower"  # discovered from the liveliness token
    assert r["sent"] == 200 and r["received"] + r["lost"] == 200 and r["received"] >= 150
    rtt, fwd, back, hold = r["rtt_ms"], r["one_way_forward_ms"], r["one_way_backward_ms"], r["responder_hold_ms"]
    assert 0 < rtt["min"] <= rtt["p50"] <= rtt["p99"] <= rtt["max"]
    # one host, one clock: the true offset is 0, so the estimate must be within its own error bound
    assert abs(r["clock_offset_ns"]) <= r["offset_error_bound_ns"]
    # the two one-way estimates of the best exchange add up to its RTT; medians are below the RTT median
    assert fwd["p50"] < rtt["p50"] and back["p50"] < rtt["p50"]
    assert hold["p50"] < 1.0  # the daemon answers within the tick it took the ping
    assert r["paper"] == {"mean_ms": 4.56, "max_ms": 8.58, "mean_ratio": r["paper"]["mean_ratio"],
                          "max_ratio": r["paper"]["max_ratio"]}


def test_latency_cli_says_what_to_check_when_nobody_answers():
    port = free_port()
    out = subprocess.run(
        [sys.executable, "-m", "teleimpedance.runtime.cli", "latency", "--connect", f"tcp/127.0.0.1:{port}",
         "--timeout", "1", "--rig-name", "nobody"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert "is the daemon running" in out.stderr
