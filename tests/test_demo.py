"""The main job runs headless for a short time and leaves a readable recording, plots and a summary."""
from __future__ import annotations

import json
import subprocess
import sys

from mcap.reader import make_reader

from teleimpedance.runtime.transport import wire


def test_demo_headless_writes_recording_plots_and_summary(tmp_path):
    run = tmp_path / "run"
    out_json = tmp_path / "demo.json"
    res = subprocess.run(
        [sys.executable, "-m", "teleimpedance.runtime.cli", "demo", "--headless", "--duration", "6",
         "--out", str(run), "--json", str(out_json)],
        capture_output=True, text=True, timeout=180,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    summary = json.loads(out_json.read_text())
    assert summary == json.loads((run / "summary.json").read_text())
    assert summary["ok"] is True
    lat = summary["latency_ms"]
    for key in ("one_way_p50", "one_way_p99", "rtt_p50", "rtt_p99", "max"):
        assert isinstance(lat[key], float) and lat[key] > 0, key
    assert lat["one_way_p50"] <= lat["one_way_p99"] <= lat["max"] + 1e-9
    assert lat["rtt_p50"] < 50.0  # loopback: generous bound, the figure itself is in the report
    for side in ("follower", "master"):
        rows = summary["timing"][side]
        assert rows["_loop"]["ticks"] > 1000
        assert "tick" in rows
    assert {"hand", "link"} <= set(summary["timing"]["follower"])
    assert "glove" in summary["timing"]["master"]
    assert "sponge" in summary["grasp"] and summary["grasp"]["sponge"]["peak_n"] > 0.15
    assert summary["follower"]["mode"] in ("active", "safe")
    assert {p.split("/")[-1] for p in summary["plots"]} == {"latency_histogram.png", "force_profiles.png"}
    for p in summary["plots"]:
        assert (run / p.split("/")[-1]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the MCAP file is readable by the standard reader and holds decodable state messages with schemas
    states = 0
    with open(run / "demo.mcap", "rb") as fh:
        reader = make_reader(fh)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        assert {"teleimpedance/demo/master/command", "teleimpedance/demo/follower/state"} <= topics
        for schema, channel, message in reader.iter_messages(topics=["teleimpedance/demo/follower/state"]):
            assert schema is not None and schema.data
            header, msg = wire.decode_any(message.data)
            assert msg.forces.shape == (6,)
            states += 1
    assert states > 200
    assert "latency (ms)" in res.stdout and "grasps" in res.stdout


def test_live_view_rates_come_from_status_stamps_not_refreshes():
    from teleimpedance.runtime.demo.live import LiveView

    view = LiveView()

    def status(t_s, ticks, received):
        return {"t_ns": int(t_s * 1e9), "mode": "active", "reason": "none", "loop": {"ticks": ticks},
                "commands": {"received": received}, "hand": {"forces_n": [0.5] * 6}, "latency": {}}

    view.table(status(1.0, 1000, 200), {"t_ns": 1, "commands_sent": 10}, 1.0)
    line = view.line(status(1.5, 1500, 300), None, 1.5)
    assert "loop 1000 Hz" in line and "cmds 200/s" in line
    line = view.line(status(1.5, 1500, 300), None, 1.75)  # refreshed again before the next status
    assert "loop 1000 Hz" in line and "cmds 200/s" in line
    table = view.table(status(2.0, 1990, 400), None, 2.0)
    assert table.row_count >= 8
    assert view.rates.values["ticks"] == 980.0
