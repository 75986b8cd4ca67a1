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


def _write_until_stopped(name: str, stop) -> None:
    from multiprocessing import shared_memory

    shm = shared_memory.SharedMemory(name=name)
    writer = Exchange(shm.buf, 0, RECORD)
    n = 0
    while not stop.is_set():
        for _ in range(1000):
            n += 1
            writer.write(*([n] * 16))
    writer.release()
    shm.close()


def test_a_reader_beside_a_writer_in_another_process_never_sees_a_mixed_record():
    from multiprocessing import shared_memory

    ctx = multiprocessing.get_context("spawn")
    shm = shared_memory.SharedMemory(create=True, size=Exchange.size(RECORD))
    reader = Exchange(shm.buf, 0, RECORD)
    stop = ctx.Event()
    proc = ctx.Process(target=_write_until_stopped, args=(shm.name, stop))
    try:
        proc.start()
        end = time.monotonic() + 60  # the writer's start (a spawned interpreter) can take seconds under load
        while reader.published == 0 and time.monotonic() < end:
            time.sleep(0.001)
        reads = consistent = 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            got = reader.read()
            reads += 1
            if got is not None:
                n, values = got
                assert values == (n,) * 16, (n, values)
                consistent += 1
        assert reads > 1000 and consistent > 0.5 * reads  # torn reads happen (counted) but are the exception
        assert reader.torn == reads - consistent
    finally:
        stop.set()
        proc.join(10)
        reader.release()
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
        first = hand.physics.state()
        t0 = time.monotonic()
        time.sleep(0.5)
        hand.read()
        last = hand.physics.state()
        elapsed_steps = (time.monotonic() - t0) * 1000 + 1  # 1 ms steps
        stepped = last[0] - first[0]
        assert stepped > 50  # it stepped with nobody reading (a loaded machine may slip steps: counted in [2])
        assert stepped + last[2] - first[2] <= elapsed_steps + 2  # never ahead of its clock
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


def test_a_physics_process_that_fails_at_start_says_why():
    from teleimpedance.hal_sim.world.physics_process import PhysicsGone, PhysicsProcess

    physics = PhysicsProcess({"object": "no_such_object"})
    with pytest.raises(PhysicsGone, match=r"(?s)exited at start \(code 1\).*no_such_object"):
        physics.start()
    physics.stop()
    assert not physics.alive
