"""The world in its own process (``physics = "process"``, issue #15): the shared-memory exchange never hands out a
mixed record and never waits, a dead or stalled physics process is a counted device error, ``configure()``
starts a new one, and the physics side's report reaches the loop side."""

from __future__ import annotations

import multiprocessing
import os
import signal
import struct
import time

import numpy as np
import pytest

from teleimpedance.hal_sim.hand import SimHand
from teleimpedance.hal_sim.world.exchange import SLOTS, Exchange
from teleimpedance.runtime.hal import DeviceFault, HandCommand, InvalidSettings, create

RECORD = struct.Struct("<16Q")


def test_records_round_trip_and_nothing_before_the_first():
    buf = bytearray(Exchange.size(RECORD))
    writer, reader = Exchange(buf, 0, RECORD), Exchange(buf, 0, RECORD)
    assert reader.read() is None and reader.published == 0
    for n in range(1, 8):
        assert writer.write(*([n * 10] * 16)) == n
        assert reader.read() == (n, (n * 10,) * 16)


def test_a_lapped_slot_is_given_up_after_two_looks_and_counted():
    buf = bytearray(Exchange.size(RECORD))
    writer, reader = Exchange(buf, 0, RECORD), Exchange(buf, 0, RECORD)
    for n in range(1, 5):
        writer.write(*([n] * 16))
    at = reader._slot(4)
    struct.pack_into("<Q", buf, at, 4 + SLOTS)  # the writer has begun record 4 + SLOTS in that slot
    t0 = time.perf_counter()
    assert reader.read() is None
    assert time.perf_counter() - t0 < 0.01  # no waiting (generous: a shared machine)
    assert reader.torn == 1
    writer.write(*([5] * 16))  # the next record, in another slot
    assert reader.read() == (5, (5,) * 16)


def _write_forever(name: str, seconds: float) -> None:
    from multiprocessing import shared_memory

    shm = shared_memory.SharedMemory(name=name)
    writer = Exchange(shm.buf, 0, RECORD)
    end = time.monotonic() + seconds
    n = 0
    while time.monotonic() < end:
        n += 1
        writer.write(*([n] * 16))
    writer.release()
    shm.close()


def test_a_reader_beside_a_writer_in_another_process_never_sees_a_mixed_record():
    from multiprocessing import shared_memory

    shm = shared_memory.SharedMemory(create=True, size=Exchange.size(RECORD))
    try:
        reader = Exchange(shm.buf, 0, RECORD)
        proc = multiprocessing.get_context("spawn").Process(target=_write_forever, args=(shm.name, 1.5))
        proc.start()
        reads = consistent = 0
        end = time.monotonic() + 10
        while reader.published == 0 and time.monotonic() < end:
            time.sleep(0.001)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            got = reader.read()
            reads += 1
            if got is not None:
                n, values = got
                assert values == (n,) * 16, (n, values)
                consistent += 1
        proc.join(5)
        assert reads > 1000 and consistent > 0.5 * reads  # torn reads happen (counted) but are the exception
        assert reader.torn == reads - consistent
        reader.release()
    finally:
        shm.close()
        shm.unlink()


@pytest.fixture
def process_hand():
    hand = SimHand(SimHand.Settings(object="soft_bottle", realtime=True, physics="process", physics_stall_s=0.3))
    hand.configure()
    hand.activate()
    yield hand
    hand.finalize()


def test_a_killed_physics_process_is_a_counted_device_error_and_configure_restarts_it(process_hand):
    hand = process_hand
    hand.read()
    os.kill(hand.physics.proc.pid, signal.SIGKILL)
    hand.physics.proc.wait(5)
    t0 = time.monotonic()
    with pytest.raises(DeviceFault, match="physics process exited"):
        while time.monotonic() - t0 < 1.0:
            hand.read()
            time.sleep(0.001)
    assert time.monotonic() - t0 < 0.5  # seen within check_after_s (20 ms) of the last state, give or take load
    assert hand.faults["physics_gone"] == 1
    hand.fail("physics gone")
    hand.configure()  # a new physics process
    hand.activate()
    assert hand.physics.alive
    hand.write(HandCommand(hand.limits.upper.copy()))
    time.sleep(0.3)
    assert hand.read().positions[3] > 0.3  # it closes again


def test_a_stopped_physics_process_is_a_stall_after_physics_stall_s(process_hand):
    hand = process_hand
    os.kill(hand.physics.proc.pid, signal.SIGSTOP)
    try:
        t0 = time.monotonic()
        with pytest.raises(DeviceFault, match="published nothing"):
            while time.monotonic() - t0 < 3.0:
                hand.read()
                time.sleep(0.002)
        assert 0.25 < time.monotonic() - t0 < 2.0
        assert hand.faults["physics_gone"] == 1
    finally:
        os.kill(hand.physics.proc.pid, signal.SIGCONT)


def test_the_world_steps_on_its_own_clock_and_its_report_reaches_the_loop_side():
    hand = SimHand(SimHand.Settings(objects=["sponge", "hard_bottle"], realtime=True, physics="process"))
    hand.configure()
    try:
        steps0 = hand.physics.state()[0]
        time.sleep(0.5)
        hand.read()
        steps = hand.physics.state()[0] - steps0
        assert 300 < steps <= 520  # 1 ms steps on its own clock, nobody reading in between
        assert hand.world is None
        assert list(hand.report()) == ["object_sequence"]
    finally:
        hand.finalize()
    assert not hand.physics.alive
    assert list(hand.report()) == ["object_sequence"]  # the last one, kept


def test_a_process_world_needs_realtime_and_its_own_world():
    with pytest.raises(InvalidSettings, match="set realtime = true"):
        create("hand", "sim", {"physics": "process"})
    from teleimpedance.hal_sim.world import SimWorld

    with pytest.raises(InvalidSettings, match="shared world"):
        create("hand", "sim", {"physics": "process", "realtime": True}, world=SimWorld())


def test_the_loop_side_read_is_cheap(process_hand):
    hand = process_hand
    times = []
    for _ in range(300):
        t0 = time.perf_counter_ns()
        hand.read()
        times.append(time.perf_counter_ns() - t0)
        time.sleep(0.001)
    assert np.median(times) < 500_000  # µs-scale; generous bound for a loaded 2-core machine
