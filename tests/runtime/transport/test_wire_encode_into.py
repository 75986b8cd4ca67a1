"""``encode_into`` (``Struct.pack_into`` into a reused buffer, the per-tick path) gives the bytes of ``encode`` and of
a reference encoder written from the layout's field list alone, on random messages of every type given as the
daemons give them (numpy arrays, tuples, lists); an outlet's reused buffer never leaks into a sent payload."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleimpedance.runtime.transport import wire
from teleimpedance.runtime.transport.wire_layout import Field, Layout

from .test_transport_session import pair, wait_for  # noqa: F401  (pair is a fixture)

HEADER_ARGS = {"source": 0xA1B2C3D4, "seq": 123456789, "send_ns": 987654321012}


def reference_payload(lay: Layout, msg: wire.Message, source: int, seq: int, send_ns: int) -> bytes:
    """The payload by the layout's field list, one value at a time (the old, generic way)."""
    values: list = []
    for f in lay.header:
        values.append(f.const if f.const is not None else lay.msg_type if f.role == "type" else locals()[f.name])
    for f in lay.fields:
        values += reference_values(lay, f, msg)
    return struct.pack(lay.fmt, *values)


def reference_values(lay: Layout, f: Field, msg: wire.Message) -> list:
    if f.role == "reserved":
        return [b"\0" * int(f.code[:-1])] if f.code.endswith("s") else [0] * f.count
    if f.role == "valid":
        return [sum(g.valid for g in lay.fields if g.valid and getattr(msg, g.name) is not None)]
    x = getattr(msg, f.name)
    if f.count == 1:
        if f.boolean:
            return [1 if x else 0]
        return [int(x) & ((1 << (8 * f.size)) - 1) if f.wraps else x]
    if x is None:
        return [0.0 if f.valid else math.nan] * f.count
    flat = np.asarray(x, dtype=np.float64).reshape(-1).tolist() if f.is_float else [int(v) for v in x]
    if f.wraps:
        flat = [v & ((1 << (8 * struct.calcsize(f.code))) - 1) for v in flat]
    return flat


FLOAT = st.floats(-1e6, 1e6, allow_nan=False, width=32)


@st.composite
def messages(draw, cls: type[wire.Message]) -> tuple[wire.Message, wire.Message]:
    """A random message of ``cls`` twice: float vectors as numpy arrays in one, tuples or lists in the other."""
    as_array, as_plain = {}, {}
    for f in cls.layout.data_fields:
        if f.optional and draw(st.booleans()):
            as_array[f.name] = as_plain[f.name] = None
            continue
        if f.count == 1:
            if f.is_float:
                v = draw(FLOAT)
            elif f.boolean:
                v = draw(st.booleans())
            elif f.rule is not None:
                v = draw(st.sampled_from(sorted(f.rule.values)))  # type: ignore[union-attr]
            else:
                bits = 8 * f.size
                lo = -(1 << (bits - 1)) if f.code == "q" else 0
                hi = (1 << bits) - 1 if f.code != "q" else (1 << (bits - 1)) - 1
                v = draw(st.integers(lo, (1 << (bits + 4)) if f.wraps else hi))
            as_array[f.name] = as_plain[f.name] = v
            continue
        if f.is_float:
            values = draw(st.lists(FLOAT, min_size=f.count, max_size=f.count))
            arr = np.array(values)
            as_array[f.name] = arr.reshape(f.shape) if f.shape is not None else arr
            if f.shape is not None:
                rows, cols = f.shape
                as_plain[f.name] = tuple(tuple(values[r * cols : (r + 1) * cols]) for r in range(rows))
            else:
                as_plain[f.name] = tuple(values) if draw(st.booleans()) else list(values)
        else:
            bits = 8 * struct.calcsize(f.code)
            ints = draw(st.lists(st.integers(0, (1 << bits) - 1), min_size=f.count, max_size=f.count))
            as_array[f.name], as_plain[f.name] = np.array(ints, dtype=np.uint64), tuple(ints)
    return cls(**as_array), cls(**as_plain)


@pytest.mark.parametrize("cls", list(wire.MESSAGE_CLASSES.values()), ids=lambda c: c.layout.name)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_encode_into_gives_the_bytes_of_encode_and_of_the_reference(cls, data):
    from_arrays, from_plain = data.draw(messages(cls))
    expected = reference_payload(cls.layout, from_arrays, **HEADER_ARGS)
    buf = bytearray(b"\xff" * cls.layout.size)  # dirty on purpose: every byte must be written
    for msg in (from_arrays, from_plain):
        assert wire.encode(msg, **HEADER_ARGS) == expected
        wire.encode_into(buf, msg, **HEADER_ARGS)
        assert bytes(buf) == expected


def test_a_tuple_of_the_wrong_length_is_still_the_fields_error():
    buf = wire.HandCommandMsg.layout.buffer()
    with pytest.raises(ValueError, match=r"hand_command\.positions has 5 values"):
        wire.encode_into(buf, wire.HandCommandMsg((0.0,) * 5), **HEADER_ARGS)
    with pytest.raises(ValueError, match=r"hand_command\.max_forces has 7 values"):
        wire.encode_into(buf, wire.HandCommandMsg((0.0,) * 6, max_forces=(1.0,) * 7), **HEADER_ARGS)


def test_an_outlets_reused_buffer_never_changes_a_sent_payload(pair):  # noqa: F811
    f, m = pair
    inlet = f.inlet("command", "master", capacity=64)
    out = m.outlet("command")
    assert wait_for(lambda: out.matched)
    for i in range(20):  # sent back to back: the buffer is rewritten before zenoh has delivered the previous one
        out.send(wire.HandCommandMsg((0.05 * i,) * 6, source_ns=i))
    got = []
    wait_for(lambda: got.extend(inlet.poll()) or len(got) >= 20)
    time.sleep(0.05)
    got += inlet.poll()
    assert got, "nothing arrived"
    for r in got:  # DROP congestion control may lose some under load, but what arrives is what was sent
        assert r.msg.source_ns == r.header.seq - 1
        assert r.msg.positions == pytest.approx((0.05 * r.msg.source_ns,) * 6, abs=1e-6)
