"""The status costs the loop one small piece per tick: a status job every 1 / status_hz, advanced by one piece
(one window's percentiles, the status dict and message, the JSON text, the write) per tick; on a virtual clock,
against a real zenoh session with no peer."""

from __future__ import annotations

import json
import os
from collections import defaultdict

import pytest

from teleimpedance.runtime.apps.daemons import common
from teleimpedance.runtime.apps.daemons.common import StatusWriter
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.scheduler import Scheduler
from teleimpedance.runtime.transport import wire
from tests.runtime.apps.daemons.conftest import piped_daemon


@pytest.mark.parametrize("role", ["follower", "master"])
@pytest.mark.parametrize("json_status", [True, False], ids=["json", "lines"])
def test_each_tick_does_at_most_one_piece_of_a_status(monkeypatch, role, json_status):
    daemon, transport, r, w = piped_daemon(role, json_status)
    sched = Scheduler(1000, VirtualClock(), gc_policy="normal", name=role)
    daemon.attach(sched)
    pieces: dict[int, list[str]] = defaultdict(list)  # tick → what the status did in it

    def tick():
        return sched.counters.ticks

    real_pct, real_text, real_line = common.Recent.percentiles_ns, StatusWriter.event_text, StatusWriter.line
    monkeypatch.setattr(
        common.Recent, "percentiles_ns", lambda self, *qs: pieces[tick()].append("window") or real_pct(self, *qs)
    )
    monkeypatch.setattr(
        StatusWriter, "event_text", lambda self, kind, f: pieces[tick()].append("json") or real_text(self, kind, f)
    )
    monkeypatch.setattr(
        StatusWriter, "line", lambda self, text: pieces[tick()].append("write") or real_line(self, text)
    )
    sent = []
    real_out = daemon.reporter.outlet

    class SpyOutlet:
        def send(self, msg):
            sent.append((tick(), msg))
            return real_out.send(msg)

    daemon.reporter.outlet = SpyOutlet()
    real_status = daemon.status
    daemon.status = lambda: pieces[tick()].append("dict") or real_status()
    try:
        sched.run(cycles=1000)
        out = b""
        try:
            while chunk := os.read(r, 1 << 16):
                out += chunk
        except BlockingIOError:
            pass
    finally:
        daemon.shutdown()
        transport.close()
        os.close(r), os.close(w)
    n_windows = len(daemon.windows.windows)
    run = {t: p for t, p in pieces.items() if t < 1000}  # the shutdown's events come after the run
    # a job every 200 ticks (5 Hz of 1 kHz): the windows one per tick, then the dict and message, then the
    # text, then the write; no tick does two pieces
    phase = daemon.phases["status"]  # the status job's slot among the slow groups (rate_groups.assign_phases)
    assert [t for t, _ in sent] == [k * 200 + phase + n_windows for k in range(5)]
    assert all(len(p) == 1 for p in run.values()), {t: p for t, p in run.items() if len(p) > 1}
    expected = ["window"] * n_windows + ["dict"] + (["json"] if json_status else []) + ["write"]
    first_job = [run[t][0] for t in sorted(run) if t < 200 + phase]
    assert first_job == expected
    assert n_windows == (4 if role == "follower" else 5)
    assert all(isinstance(m, wire.StatusMsg) and m.role == daemon.status().wire_role for _, m in sent)
    assert daemon.status_skipped == 0
    lines = [line for line in out.decode().splitlines() if line]
    status_lines = lines[:5]  # the shutdown may add events after them
    assert len(status_lines) == 5
    if json_status:
        events = [json.loads(line) for line in status_lines]
        assert all(e["event"] == "status" and e["role"] == role for e in events)
        # the fields the demo and the tests read are all there, beside the base's own
        assert set(real_status().as_dict()) | {"event", "device_problems", "status_skipped"} == set(events[-1])
        assert events[-1]["loop"]["ticks"] >= 800
    else:
        assert all(line.startswith(f"{role} {daemon.t.rig}") for line in status_lines)


def test_a_job_still_running_when_the_next_is_due_skips_that_one():
    daemon, transport, r, w = piped_daemon("follower", True)
    sched = Scheduler(1000, VirtualClock(), gc_policy="normal")
    daemon.attach(sched)
    daemon.reporter.every = 3  # shorter than a job (4 windows + dict + text + write)
    try:
        sched.run(cycles=21)
    finally:
        daemon.shutdown()
        transport.close()
        os.close(r), os.close(w)
    # jobs start at ticks 0, 9, 18 (7 pieces each); the ones due at 3, 6, 12, 15 found a job running
    assert daemon.status_skipped == 4 and daemon.t.outlets[-1].stream == "status"
