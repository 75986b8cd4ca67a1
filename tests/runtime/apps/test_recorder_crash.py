"""A recording survives a kill (issue #11, item 2), in process on a virtual clock.

Before: the recorder's MCAP writer kept everything in memory until a 1 MiB chunk filled (~13 s of the demo's
streams), so a SIGKILL, an OOM kill or a power loss before that left a 0-byte file, and later kills lost the
open chunk; ``make_reader(...).iter_messages()`` then raised on the truncated file. What must hold now: the
open chunk is written out, flushed and fsynced once its oldest message is ``chunk_s`` (1 s) old, so the bytes on
disk hold every message older than that; :func:`recover_mcap` rewrites a file cut at any byte into a valid
one with every message of the chunks before the cut, in order; ``teleimpedance record --recover FILE`` does
it in place.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.recorder import McapSink, recover_mcap
from teleimpedance.runtime.clock import VirtualClock
from teleimpedance.runtime.transport import wire

MS = 1_000_000
KEY = "teleimpedance/crash/master/command"


def payload(seq: int) -> bytes:
    return wire.encode(wire.HandCommandMsg(np.full(6, seq * 1e-3)), source=9, seq=seq, send_ns=seq * 5 * MS)


def read(path) -> list[int]:
    """The MCAP sequence numbers of every message in a file, read the documented way."""
    with open(path, "rb") as fh:
        return [m.sequence for _, _, m in make_reader(fh).iter_messages()]


def record(path, seconds: float, clock: VirtualClock) -> tuple[McapSink, list[tuple[int, int]]]:
    """200 Hz commands for ``seconds`` of virtual time, the sink left open (as a killed recorder leaves it);
    returns the sink and, for each flush, (the newest seq then on disk, the file size then)."""
    sink = McapSink(path, clock=clock.now_ns, fsync=False)
    flushed = []
    for seq in range(1, int(seconds * 200) + 1):
        clock.advance(5 * MS)
        before = sink.flushes
        sink.write_sample(KEY, payload(seq), log_time_ns=clock.now_ns())
        if sink.flushes != before:
            flushed.append((seq, path.stat().st_size))
    return sink, flushed


def test_the_bytes_on_disk_hold_every_message_older_than_one_second(tmp_path):
    clock = VirtualClock()
    path = tmp_path / "run.mcap"
    sink, flushed = record(path, 5.0, clock)
    # a chunk once its oldest message is 1 s old: the first one at 5 ms, flushed with the one at 1 005 ms
    assert [seq for seq, _ in flushed] == [201, 402, 603, 804]
    copy = tmp_path / "killed.mcap"
    shutil.copyfile(path, copy)  # what a SIGKILL now leaves
    report = recover_mcap(copy, tmp_path / "recovered.mcap")
    assert report.messages == 804 and not report.complete
    assert read(tmp_path / "recovered.mcap") == list(range(1, 805))  # lost: less than the last second
    sink.close()
    assert read(path) == list(range(1, 1001))


def test_an_idle_recorder_flushes_its_last_messages_too(tmp_path):
    clock = VirtualClock()
    path = tmp_path / "run.mcap"
    sink = McapSink(path, clock=clock.now_ns, fsync=False)
    assert path.stat().st_size > 0  # the header is on disk at once
    sink.write_sample(KEY, payload(1), log_time_ns=1)
    clock.advance(999 * MS)
    assert sink.tick() is False
    clock.advance(1 * MS)
    assert sink.tick() is True and sink.flushes == 1
    assert recover_mcap(path, tmp_path / "r.mcap").messages == 1
    sink.close()


@settings(max_examples=60, deadline=None)
@given(cut=st.floats(0.0, 1.0))
def test_a_file_cut_at_any_byte_recovers_every_message_of_the_chunks_before_the_cut(tmp_path_factory, cut):
    tmp = tmp_path_factory.mktemp("cut")
    clock = VirtualClock()
    path = tmp / "run.mcap"
    sink, flushed = record(path, 4.0, clock)
    sink.close()
    data = path.read_bytes()
    at = int(cut * len(data))
    (tmp / "cut.mcap").write_bytes(data[:at])
    if at < 8:  # not even the magic: nothing to recover, said in one line
        with pytest.raises(ValueError, match="not an MCAP file"):
            recover_mcap(tmp / "cut.mcap", tmp / "out.mcap")
        return
    report = recover_mcap(tmp / "cut.mcap", tmp / "out.mcap")
    got = read(tmp / "out.mcap")
    assert got == list(range(1, len(got) + 1))  # a prefix, in order, nothing invented
    on_disk_before_cut = max([seq for seq, size in flushed if size <= at], default=0)
    assert len(got) >= on_disk_before_cut and report.messages == len(got)


def test_record_recover_rewrites_a_truncated_file_in_place(tmp_path, capsys):
    clock = VirtualClock()
    path = tmp_path / "run.mcap"
    sink, _ = record(path, 3.0, clock)
    killed = tmp_path / "killed.mcap"
    shutil.copyfile(path, killed)
    sink.close()
    with pytest.raises(Exception):  # noqa: B017 - what the issue saw: the documented reader fails on it
        read(killed)
    assert main(["record", "--recover", str(killed)]) == 0
    assert "recovered 402 messages" in capsys.readouterr().out
    assert read(killed) == list(range(1, 403))
    assert main(["record", "--recover", str(killed)]) == 0  # a complete file: left as it is
    assert "complete" in capsys.readouterr().out and read(killed) == list(range(1, 403))


@pytest.mark.parametrize("what", ["missing", "directory", "not mcap"])
def test_record_recover_refuses_what_it_cannot_read_with_one_line(tmp_path, capsys, what):
    path = tmp_path / "x.mcap"
    if what == "directory":
        path.mkdir()
    elif what == "not mcap":
        path.write_bytes(b"hello, this is not a recording\n" * 10)
    assert main(["record", "--recover", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0], err
