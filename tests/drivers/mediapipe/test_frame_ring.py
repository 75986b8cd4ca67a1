"""The shared-memory frame ring: byte layout, the newest whole frame, torn and lapped slots, two processes."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from teleimpedance.drivers.mediapipe.frame_ring import SLOT_SIZE, FrameRing, HostState
from tests.conftest import REPO_ROOT


def _joints(k: int) -> np.ndarray:
    return np.full((25, 3), float(k)) + np.arange(75).reshape(25, 3) / 100


def test_layout_byte_by_byte():
    ring = FrameRing.create(capacity=4)
    try:
        n = ring.write(111, 222, _joints(1), np.full(25, 2, np.uint8), (3, 4))
        assert n == 1
        raw = bytes(ring.shm.buf[: 256 + 4 * SLOT_SIZE])
        assert raw[0:4] == b"MPSK" and raw[4:6] == b"\x01\x00" and raw[6:8] == b"\x19\x00"
        assert raw[8:12] == (4).to_bytes(4, "little") and raw[16:24] == (1).to_bytes(8, "little")
        slot = raw[256 : 256 + SLOT_SIZE]
        assert slot[0:8] == (2).to_bytes(8, "little")  # seq: written once
        assert slot[8:16] == (1).to_bytes(8, "little") and slot[16:24] == (111).to_bytes(8, "little")
        assert slot[24:32] == (222).to_bytes(8, "little")
        assert slot[32:57] == bytes([2] * 25) and slot[57:59] == bytes([3, 4])
        assert np.frombuffer(slot[64 : 64 + 600], "<f8").reshape(25, 3).tolist() == _joints(1).tolist()
        ring.set_state(HostState.STREAMING)
        ring.set_error("no camera")
        raw = bytes(ring.shm.buf[:256])
        assert raw[12:16] == (2).to_bytes(4, "little") and raw[128:137] == b"no camera" and raw[137] == 0
        assert raw[76:80] == (2).to_bytes(4, "little")  # error_seq
    finally:
        ring.close()


def test_the_reader_gets_the_newest_frame_and_never_a_torn_one():
    ring = FrameRing.create(capacity=4)
    try:
        reader = FrameRing(ring.shm, owner=False)
        assert reader.read_newest() is None
        for k in range(1, 7):  # wraps the 4 slots
            ring.write(k, k, _joints(k), np.full(25, 2, np.uint8), (2, 3))
        slot = reader.read_newest()
        assert int(slot["frame"]) == 6 and slot["joints"].tolist() == _joints(6).tolist()
        i = (6 - 1) % 4
        reader._seqs[i] += 1  # the host is in the middle of rewriting that slot
        assert reader.read_newest(attempts=3) is None and reader.torn == 3
        reader._seqs[i] += 1
        assert int(reader.read_newest()["frame"]) == 6
        del slot, reader
    finally:
        ring.close()


def test_a_slot_lapped_since_the_count_was_read_is_refused():
    ring = FrameRing.create(capacity=2)
    try:
        for k in (1, 2, 3):  # frame 3 overwrites frame 1's slot
            ring.write(k, k, _joints(k), np.zeros(25, np.uint8), (1, 1))
        reader = FrameRing(ring.shm, owner=False)
        reader._write_count = np.array([1], dtype="<u8")  # a count loaded before the lap (a private copy)
        assert reader.read_newest(attempts=1) is None and reader.torn == 1
        reader._write_count = np.array([3], dtype="<u8")
        assert int(reader.read_newest()["frame"]) == 3
        del reader
    finally:
        ring.close()


def test_capacity_must_be_a_power_of_two():
    with pytest.raises(ValueError, match="power of two"):
        FrameRing.create(capacity=6)


PRODUCER = textwrap.dedent("""
    import sys, numpy as np
    from teleimpedance.drivers.mediapipe.frame_ring import FrameRing
    ring = FrameRing.attach(sys.argv[1])
    for k in range(1, int(sys.argv[2]) + 1):
        ring.write(k, k, np.full((25, 3), float(k)), np.full(25, k % 3, np.uint8), (k % 5, (k + 1) % 5))
    ring.close()
""")


def test_two_processes_every_frame_read_is_whole():
    ring = FrameRing.create(capacity=4)
    try:
        proc = subprocess.Popen([sys.executable, "-c", PRODUCER, ring.name, "20000"], cwd=REPO_ROOT)
        seen = 0
        last = 0
        while proc.poll() is None or ring.write_count != last:
            slot = ring.read_newest()
            if slot is None:
                continue
            k = int(slot["frame"])
            assert k >= last
            if k != last:
                seen += 1
                last = k
            assert (slot["joints"] == float(k)).all() and int(slot["stamp_ns"]) == k  # never two writes mixed
            assert (slot["tracking"] == k % 3).all() and slot["hands"].tolist() == [k % 5, (k + 1) % 5]
        assert proc.wait(timeout=30) == 0
        assert last == 20000 and seen > 10
        del slot
    finally:
        ring.close()
