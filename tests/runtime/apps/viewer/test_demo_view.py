"""``teleimpedance demo --view``: the viewer runs beside the daemons, below them, and keeps up with them.

The lag target (follower state → viewer ≤ 100 ms p99 on loopback) is asserted here, without a browser: the
browser's own cost is measured in benchmarks/bench_viewer.py."""

from __future__ import annotations

import socket

import pytest

from teleimpedance.runtime.apps.demo.supervisor import run_demo
from tests.conftest import free_port
from tests.runtime.apps.viewer.conftest import loopback_rig

LAG_P99_MS = 100.0


@pytest.mark.timeout(150)
def test_the_demo_with_the_viewer_keeps_the_lag_under_100_ms(tmp_path, capsys):
    ports = (free_port(), free_port())
    summary = run_demo(str(loopback_rig(tmp_path)), tmp_path / "run", 8.0, headless=True, view=True, view_ports=ports)
    assert summary["ok"], summary["error"]
    viewer = summary["viewer"]
    assert viewer["device"] == "hand" and viewer["invalid"] == 0 and viewer["stopped_by"] == "SIGINT"
    states = next(v for k, v in viewer["keys"].items() if k.endswith("/follower/state"))["messages"]
    assert states > 1000  # 200 Hz for 8 s, less the start
    assert viewer["lag_ms"]["count"] == states
    assert viewer["lag_ms"]["p99"] <= LAG_P99_MS, viewer["lag_ms"]
    assert viewer["poses"] >= 100  # 30 Hz
    assert viewer["priority"].endswith("10") and summary["recording"]["priority"].endswith("10")
    assert "viewer" in summary["pids"]
    text = capsys.readouterr().out  # the demo prints to stdout when it is not on a terminal
    assert "viewer: open http://127.0.0.1:" in text and "state → viewer lag p50" in text


@pytest.mark.timeout(120)
def test_a_viewer_that_cannot_start_leaves_the_demo_running(tmp_path, capsys):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        ports = (held.getsockname()[1], free_port())
        summary = run_demo(
            str(loopback_rig(tmp_path)), tmp_path / "run", 2.0, headless=True, view=True, view_ports=ports
        )
    assert summary["ok"], summary["error"]
    assert "already in use" in summary["viewer"]["error"]
    assert "the demo goes on without it" in capsys.readouterr().out
