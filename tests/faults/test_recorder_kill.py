"""MCAP recovery after SIGKILL at random times (issue #11, item 2): the recorder as a process, killed while
recording, its file recovered with ``teleimpedance record --recover``.

Before: a recorder killed before its first 1 MiB chunk filled (~13 s of the demo's streams) left a 0-byte file,
and later kills lost the open chunk (4 780 of ~8 081 messages recovered at 15 s). What must hold: the recovered
file is valid (the documented ``make_reader(...).iter_messages()`` reads it), holds a gap-free run of what was
published, and loses at most the last second before the kill. The bound asserted is 1.5 s of the publisher's
wall clock: the recorder's own 1 s plus what a stalled machine adds (the exact 1 s rule is tested on a virtual
clock in ``tests/runtime/apps/test_recorder_crash.py``).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from mcap.reader import make_reader

from teleimpedance.runtime.apps.launch import ChildProcess
from teleimpedance.runtime.apps.recorder import recover_in_place, run_recorder
from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import TransportConfig
from teleimpedance.runtime.transport.session import Transport

from .harness import free_port, lossless_publisher, record, rng

RATE_HZ = 500.0


class Publisher(threading.Thread):
    """Valid commands at RATE_HZ on a listening session, each one's wall-clock send time kept."""

    def __init__(self, rig: str, port: int) -> None:
        super().__init__(daemon=True)
        self.t = Transport(TransportConfig(), rig, "master", listen=[f"tcp/127.0.0.1:{port}"], connect=[]).open()
        self.key = self.t.key("command")
        self.sent: list[int] = []  # wall time of seq i + 1
        self.stop = threading.Event()

    def run(self) -> None:
        pub = lossless_publisher(self.t, self.key, timeout_s=30)
        start = time.monotonic()
        seq = 0
        while not self.stop.is_set():
            seq += 1
            payload = wire.encode(wire.HandCommandMsg(np.zeros(6)), source=7, seq=seq, send_ns=time.monotonic_ns())
            pub.put(payload)
            self.sent.append(time.time_ns())
            delay = start + seq / RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self) -> None:
        self.stop.set()
        self.join(5)
        self.t.close()


def test_a_recording_killed_at_random_times_recovers_all_but_its_last_second(tmp_path):
    random, seed = rng("recorder-kill")
    rows = []
    for k, (low, high) in enumerate([(0.2, 1.0), (1.0, 2.5), (2.5, 4.0)]):  # before the first flush, and after
        port = free_port()
        rig = f"kill{port}"
        publisher = Publisher(rig, port)
        out = tmp_path / f"run{k}.mcap"
        recorder = ChildProcess(
            run_recorder, {"connect": [f"tcp/127.0.0.1:{port}"], "out": str(out), "rig_name": rig}, name="recorder"
        )
        try:
            recorder.start()
            publisher.start()
            end = time.monotonic() + 30
            while len(publisher.sent) < 10 and time.monotonic() < end:  # it publishes once the recorder subscribed
                time.sleep(0.01)
            recording = random.uniform(low, high)
            time.sleep(recording)
            recorder.proc.kill()  # SIGKILL: nothing of the recorder's own shutdown runs
            killed_at = time.time_ns()
            recorder.proc.wait()
        finally:
            recorder.kill()
            publisher.close()
        found = recover_in_place(out)
        with open(out, "rb") as fh:
            got = [(m.sequence, m.log_time) for _, _, m in make_reader(fh).iter_messages()]
        seqs = [s for s, _ in got]
        assert not found.complete and found.messages == len(got), (seed, k)
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) if seqs else True, (seed, k)  # no gap, no dupe
        first = seqs[0] if seqs else 1  # what was published before the recorder's subscription reached it is not its
        older = [i + 1 for i, t in enumerate(publisher.sent) if t <= killed_at - 1_500_000_000 and i + 1 >= first]
        missing = [s for s in older if s not in set(seqs)]
        assert not missing, (seed, k, len(missing), found)
        lost_s = (killed_at - got[-1][1]) / 1e9 if got else float("nan")
        rows.append((recording, len(got), len(older), lost_s))
    record(
        "recorder SIGKILL at random times, then record --recover",
        "the file recovers (make_reader reads it); at most the last second is lost",
        "; ".join(
            f"killed {t:.1f} s in: {n} recovered, all {old} published > 1.5 s before the kill among them"
            + (f", the newest {lost:.2f} s before it" if n else " (nothing yet 1 s old: a valid, empty file)")
            for t, n, old, lost in rows
        ),
        seed=seed,
    )
