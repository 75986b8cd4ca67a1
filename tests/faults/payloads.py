"""Fuzzed payloads for one message type, and what a receiver must make of each (the wire decoder's verdict).

:func:`fuzzed` draws from a seeded generator: random bytes of any length; valid messages with random header
fields (source, seq, send time) and random bytes written over their bodies (NaN, infinities, huge numbers,
enum values that do not exist); wrong magic, version or type; truncated and extended payloads. About half
decode. :func:`verdicts` runs each through a fresh :class:`~teleimpedance.runtime.transport.wire.Decoder`: the
payloads it decodes, and the drops by reason a daemon (which judges ages only once it knows its peer's clock
offset, which a fuzzer never gives it) must count.
"""

from __future__ import annotations

import random
import struct
from collections import Counter

import numpy as np

from teleimpedance.runtime.transport import wire

SAMPLES = {
    wire.MsgType.HAND_COMMAND: lambda: wire.HandCommandMsg(np.full(6, 0.5), max_forces=np.full(6, 2.0)),
    wire.MsgType.HAND_STATE: lambda: wire.HandStateMsg(np.zeros(6), np.zeros(6), np.full(6, 0.5)),
    wire.MsgType.FEEDBACK: lambda: wire.FeedbackMsg(np.full(5, 0.5), vib_count=(1,) * 8),
    wire.MsgType.PING: wire.PingMsg,
    wire.MsgType.PONG: lambda: wire.PongMsg(1, 1, 1, 1),
}


def fuzzed(msg_type: int, n: int, rnd: random.Random, now_ns: int) -> list[bytes]:
    size = wire.layout(msg_type).size
    good = SAMPLES[msg_type]()
    out = []
    for _ in range(n):
        kind = rnd.random()
        source = rnd.choice([rnd.getrandbits(32), 1, 0xFFFFFFFF])
        seq = rnd.choice([rnd.getrandbits(64), rnd.randint(1, 2000), 0, (1 << 64) - 1])
        send = rnd.choice([now_ns + rnd.randint(-(10**9), 10**9), rnd.getrandbits(64), 0])
        payload = bytearray(wire.encode(good, source=source, seq=seq, send_ns=send))
        if kind < 0.2:  # random bytes
            payload = bytearray(rnd.getrandbits(8) for _ in range(rnd.randint(0, 2 * size)))
        elif kind < 0.65 and size < wire.HEADER_SIZE + 8:  # no body to write over (a ping): the header instead
            at = rnd.randrange(0, wire.HEADER_SIZE)
            payload[at] = rnd.getrandbits(8)
        elif kind < 0.55:  # random bytes over the body
            for _ in range(rnd.randint(1, 8)):
                payload[rnd.randrange(wire.HEADER_SIZE, size)] = rnd.getrandbits(8)
        elif kind < 0.65:  # a float of the body set to NaN, an infinity or a huge value
            at = rnd.randrange(wire.HEADER_SIZE, size - 7)
            payload[at : at + 8] = struct.pack("<d", rnd.choice([float("nan"), float("inf"), -1e308, 1e300]))
        elif kind < 0.75:  # the header's magic, version or type
            at = rnd.choice([0, 1, 2, 3])
            payload[at] = (payload[at] + rnd.randint(1, 255)) % 256
        elif kind < 0.85:  # truncated or extended
            if rnd.random() < 0.5:
                payload = payload[: rnd.randrange(0, size)]
            else:
                payload += bytes(rnd.getrandbits(8) for _ in range(rnd.randint(1, 64)))
        out.append(bytes(payload))  # else (15 %): valid, with random header fields
    return out


def verdicts(msg_type: int, payloads: list[bytes]) -> tuple[int, Counter[str]]:
    """How many decode, and the drops by reason."""
    decoder = wire.Decoder(msg_type)
    decoded = sum(decoder.decode(p) is not None for p in payloads)
    return decoded, Counter(decoder.dropped)
