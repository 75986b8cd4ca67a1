"""Junk on a control key cannot crowd real messages out of the ring (issue #11, item 5), two zenoh sessions on
loopback.

At 5 000 junk payloads/s the follower's command ring (8 samples, drained at most 64 a tick) overflowed at each
of the loop's hiccups: real commands were lost with the junk, and the ring's own drops were counted nowhere.
What must hold now: a control inlet's ring holds ``transport.ring_capacity`` samples (1024 by default: 200 ms
of a 5 000/s flood) and a poll drains all of it, so a loop stall shorter than that loses nothing and every
payload is either taken or counted by reason; a drain that finds the ring full (it may have dropped samples
uncounted before) is itself counted (``Inlet.full``).
"""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.config import EndpointConfig, TransportConfig
from teleimpedance.runtime.transport.session import Transport


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def pair():
    port = free_port()
    tc = TransportConfig()
    f = Transport(tc, "flood", "follower", EndpointConfig(listen=[f"tcp/127.0.0.1:{port}"])).open()
    m = Transport(tc, "flood", "master", EndpointConfig(connect=[f"tcp/127.0.0.1:{port}"])).open()
    end = time.monotonic() + 10
    while not (f.peers() and m.peers()) and time.monotonic() < end:
        time.sleep(0.01)
    yield f, m
    m.close()
    f.close()


def lossless_publisher(m: Transport, key: str):
    """A publisher that blocks instead of dropping: what is sent arrives (the test judges the receiving ring)."""
    import zenoh

    pub = m.require_session().declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    end = time.monotonic() + 5
    while not pub.matching_status.matching and time.monotonic() < end:
        time.sleep(0.01)
    return pub


def test_a_stalled_loop_finds_every_real_command_and_counts_every_junk_payload(pair):
    f, m = pair
    inlet = f.inlet("command", "master")  # the rig's default capacity, as the follower declares it
    pub = lossless_publisher(m, inlet.key)
    junk = b"\x00junk\xff" * 20
    seq = 0
    for i in range(1000):  # the loop is stalled: nothing is polled while 1 000 junk and 20 real arrive
        pub.put(junk)
        if i % 50 == 49:
            seq += 1
            pub.put(
                wire.encode(wire.HandCommandMsg(np.zeros(6)), source=m.source, seq=seq, send_ns=time.monotonic_ns())
            )
    time.sleep(0.5)  # zenoh delivers in the background
    got = inlet.poll()  # one drain after the stall
    assert [r.header.seq for r in got] == list(range(1, 21))
    assert inlet.decoder.dropped == {"magic": 1000}
    assert inlet.full == 0


def test_a_drain_that_finds_the_ring_full_is_counted(pair):
    f, m = pair
    inlet = f.inlet("command", "master", capacity=16)
    pub = lossless_publisher(m, inlet.key)
    for _ in range(40):
        pub.put(b"junk")
    time.sleep(0.5)
    assert len(inlet.poll()) == 0 and inlet.decoder.dropped == {"size": 16} and inlet.full == 1
    assert len(inlet.poll()) == 0 and inlet.full == 1  # an empty ring is not full
