"""A zenoh session for one role of one rig: outlets (publishers) and inlets (ring-channel subscribers).

What must hold in a control process:
- No Python callback is ever registered: every subscriber uses a ``RingChannel`` (oldest sample dropped when
  full) that the loop drains with ``try_recv``, so zenoh runs no Python code on its own threads (a test checks
  that no Python thread appears).
- :meth:`Inlet.poll` drains the whole ring (``transport.ring_capacity`` samples, 1024 by default: 200 ms of a
  5 000/s flood), so junk on a key cannot push real messages out of it during a loop stall shorter than that.
  The ring's own drops are invisible (zenoh counts none): a drain that finds the ring full, after which it may
  have dropped some, is counted in :attr:`Inlet.full`.
- :meth:`Outlet.send` never raises and never blocks longer than ``drop_wait_us``: high-rate publishers use
  ``CongestionControl.DROP``; a zenoh error is counted in ``Outlet.failed``.
- :meth:`Inlet.poll` never raises: every payload is decoded by a :class:`~.wire.Decoder`, bad ones are counted
  and dropped; sequence gaps, reordering and restarts of the sender are counted by a
  :class:`~.sequence.SequenceTracker`; the age of every message (receive time minus send time, corrected by
  the sender's clock offset) goes into a histogram and travels with it (:attr:`Received.age_ns`).
- An inlet with ``max_age_ns`` set drops, once its clock offset is known (:meth:`Inlet.set_offset`), every
  message whose age is beyond ``max_age_ns`` either way, counted as reason ``age``: a ``send_ns`` that far off
  is not a clock the sender can have, and must not reach the loop's figures or its watchdog.
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

from ..timing import TimingStat
from . import keys, wire
from .config import EndpointConfig, TransportConfig, zenoh_config
from .sequence import Order, SequenceTracker

if TYPE_CHECKING:
    import zenoh

    from .presence import Presence


class TransportError(RuntimeError):
    """The zenoh session could not be opened or an entity not declared; the message says what to check."""


class Received(NamedTuple):
    header: wire.Header
    msg: wire.Message
    recv_ns: int
    order: Order
    age_ns: int = 0  # recv_ns − (send_ns − sender's clock offset): our clock's view of how old the message is


class _Declared(Protocol):
    """A zenoh entity the transport declared and undeclares when it closes (publisher, subscriber, token)."""

    def undeclare(self) -> None: ...


def new_source_id() -> int:
    """A random non-zero u32 naming this process's streams."""
    return secrets.randbits(32) or 1


class Outlet:
    """A publisher of one stream that numbers and stamps what it sends."""

    __slots__ = ("_clock", "_pub", "failed", "key", "last_error", "last_send_ns", "sent", "seq", "source", "stream")

    def __init__(
        self, publisher: zenoh.Publisher, key: str, stream: str, source: int, clock: Callable[[], int]
    ) -> None:
        self._pub = publisher
        self.key = key
        self.stream = stream
        self.source = source
        self.seq = 0
        self.last_send_ns = 0  # the header stamp of the newest message (e.g. a ping, to match its pong)
        self._clock = clock
        self.sent = 0
        self.failed = 0
        self.last_error = ""

    @property
    def matched(self) -> bool:
        """Whether zenoh knows of a subscriber for this key (a put before that is not delivered anywhere)."""
        # zenoh 1.10's stub types matching_status as bool; at run time it is a MatchingStatus (.matching: bool)
        return bool(self._pub.matching_status.matching)  # type: ignore[attr-defined]

    def send(self, msg: wire.Message) -> int:
        """Publish ``msg``; returns its seq (0 if zenoh refused it, which is counted)."""
        self.seq += 1
        self.last_send_ns = self._clock()
        payload = wire.encode(msg, source=self.source, seq=self.seq, send_ns=self.last_send_ns)
        try:
            self._pub.put(payload)
        except Exception as exc:  # session closing, link gone: counted, never raised into the loop
            self.failed += 1
            self.last_error = repr(exc)
            return 0
        self.sent += 1
        return self.seq

    def send_raw(self, payload: bytes) -> None:
        """Publish bytes as they are (tests and tools that forge payloads)."""
        self._pub.put(payload)


class Inlet:
    """A ring-channel subscriber of one key and message type, drained by the loop."""

    __slots__ = (
        "_clock",
        "_sub",
        "adopt_new_source",
        "age",
        "capacity",
        "decoder",
        "full",
        "key",
        "max_age_ns",
        "msg_type",
        "offset_known",
        "offset_ns",
        "seq",
    )

    def __init__(
        self,
        subscriber: zenoh.Subscriber[zenoh.Handler[zenoh.Sample]],
        key: str,
        msg_type: int,
        clock: Callable[[], int],
        capacity: int = 1024,
    ) -> None:
        self._sub = subscriber
        self.capacity = capacity  # of the ring: what one poll drains at most
        self.full = 0  # drains that found the ring full (it may have dropped samples before, uncounted)
        self.key = key
        self.msg_type = msg_type
        self.decoder = wire.Decoder(msg_type)
        self.seq = SequenceTracker()
        self.age = TimingStat(f"{key}.age")
        self.offset_ns = 0  # the sender's clock minus ours; set by whoever runs the ClockSync
        self.offset_known = False
        self.max_age_ns: int | None = None  # set: drop messages older or newer than this once the offset is known
        self._clock = clock
        self.adopt_new_source = True

    def clear_offset(self) -> None:
        """The sender's offset is unknown again (its pongs stopped): no age-based drops until it is re-measured."""
        self.offset_ns = 0
        self.offset_known = False

    def set_offset(self, offset_ns: int) -> None:
        """The sender's clock minus ours, from a ping exchange: ages are meaningful from now on."""
        self.offset_ns = offset_ns
        self.offset_known = True

    def poll(self, limit: int | None = None) -> list[Received]:
        """Every valid message waiting in the ring (oldest first), at most ``limit`` (default: the whole ring)."""
        out: list[Received] = []
        sub = self._sub
        capacity = self.capacity
        taken = 0
        for _ in range(capacity if limit is None else limit):
            try:
                sample = sub.try_recv()
            except Exception:  # the session is closing
                break
            if sample is None:
                break
            taken += 1
            now = self._clock()
            try:
                payload = sample.payload.to_bytes()
            except Exception as exc:
                self.decoder._drop("size", f"payload unreadable: {exc!r}")
                continue
            got = self.decoder.decode(payload)
            if got is None:
                continue
            header, msg = got
            age = now - (header.send_ns - self.offset_ns)
            max_age = self.max_age_ns
            if max_age is not None and self.offset_known and not -max_age <= age <= max_age:
                self.decoder.reject("age", f"send_ns {header.send_ns} is {age / 1e9:.3g} s from our clock")
                continue
            order = self.seq.classify(header.source, header.seq, self.adopt_new_source)
            self.age.record(age)
            out.append(Received(header, msg, now, order, age))
        if taken >= capacity:
            self.full += 1
        return out

    def latest(self) -> Received | None:
        """The newest in-order or gap message waiting, draining the ring (older ones are discarded)."""
        best = None
        for r in self.poll():
            if r.order.accepted:
                best = r
        return best

    @property
    def dropped(self) -> int:
        return self.decoder.dropped_total

    def snapshot(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "decoded": self.decoder.decoded,
            "dropped": dict(self.decoder.dropped),
            "ring_full": self.full,
            **self.seq.snapshot(),
        }


class Transport:
    """The zenoh session of ``role`` in rig ``rig`` and everything declared on it.

    ``endpoints`` is the role's rig-file section (``[follower]``/``[master]``); tools pass ``listen``/``connect``.
    """

    def __init__(
        self,
        config: TransportConfig,
        rig: str,
        role: str,
        endpoints: EndpointConfig | None = None,
        *,
        base_dir: str | Path = ".",
        clock: Callable[[], int] = time.monotonic_ns,
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        zenoh_file: str | None = None,
        source: int | None = None,
    ) -> None:
        self.config = config
        self.rig = keys.check_name("rig name", rig)
        self.role = keys.check_name("role", role)
        self.clock = clock
        self.source = source if source is not None else new_source_id()
        self._zcfg = zenoh_config(
            config, endpoints, base_dir=base_dir, listen=listen, connect=connect, zenoh_file=zenoh_file, section=role
        )
        self.session: zenoh.Session | None = None
        self.outlets: list[Outlet] = []
        self.inlets: list[Inlet] = []
        self._token: zenoh.LivelinessToken | None = None
        self._declared: list[_Declared] = []

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> Transport:
        import zenoh

        try:
            self.session = zenoh.open(self._zcfg)
        except Exception as exc:
            raise TransportError(
                f"{self.role}: could not open the zenoh session: {exc}. Check the [{self.role}] listen/connect "
                "endpoints (is the port free? is the peer reachable?) and its zenoh_config file (TLS paths)."
            ) from exc
        return self

    def close(self) -> None:
        if self.session is None:
            return
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:
                pass
        self._declared.clear()
        try:
            self.session.close()
        except Exception:
            pass
        self.session = None

    def __enter__(self) -> Transport:
        return self.open() if self.session is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def require_session(self) -> zenoh.Session:
        """The open zenoh session; :class:`TransportError` if the transport is not open."""
        if self.session is None:
            raise TransportError("transport is not open; call open() first")
        return self.session

    # ------------------------------------------------------------------ declaring
    def key(self, stream: str, role: str | None = None) -> str:
        return keys.key(self.rig, role or self.role, stream)

    def outlet(self, stream: str, *, key: str | None = None) -> Outlet:
        """A publisher of ``stream`` under this role's key (QoS per :data:`keys.STREAMS`)."""
        import zenoh

        session = self.require_session()
        spec = keys.STREAMS[stream]
        k = key or self.key(stream)
        high = spec.high_rate
        pub = session.declare_publisher(
            k,
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME if high else zenoh.Priority.DATA,
            express=bool(spec.express and self.config.express),
        )
        self._declared.append(pub)
        out = Outlet(pub, k, stream, self.source, self.clock)
        self.outlets.append(out)
        return out

    def inlet(self, stream: str, role: str, *, capacity: int | None = None, key: str | None = None) -> Inlet:
        """A ring-channel subscriber of ``stream`` as published by ``role`` (or of an explicit ``key``)."""
        import zenoh

        session = self.require_session()
        spec = keys.STREAMS[stream]
        k = key or keys.key(self.rig, role, stream)
        capacity = capacity or self.config.ring_capacity
        sub = session.declare_subscriber(k, zenoh.handlers.RingChannel(capacity))
        self._declared.append(sub)
        inlet = Inlet(sub, k, spec.msg_type, self.clock, capacity)
        self.inlets.append(inlet)
        return inlet

    def announce(self) -> None:
        """Declare this role's liveliness token (``teleimpedance/<rig>/<role>/alive``)."""
        session = self.require_session()
        self._token = session.liveliness().declare_token(keys.alive_key(self.rig, self.role))
        self._declared.append(self._token)

    def presence(self, capacity: int = 64) -> Presence:
        from .presence import Presence

        p = Presence(self.require_session(), self.rig, self.role, capacity)
        self._declared.append(p.subscriber)
        return p

    # ------------------------------------------------------------------ reading
    def bad_payloads(self) -> int:
        return sum(i.dropped for i in self.inlets)

    def peers(self) -> list[str]:
        if self.session is None:
            return []
        try:
            return [str(z) for z in self.session.info.peers_zid()]
        except Exception:
            return []
