"""Latency measurement beside the control traffic: ping/pong RTT, NTP-style clock offset, one-way and end-to-end.

Timestamps of one ping/pong exchange (``t0``, ``t3`` on the pinger's clock, ``t1``, ``t2`` on the responder's)::

    t0 ping send_ns ─────▶ t1 responder takes the ping from its ring
    t3 pinger takes pong ◀─ t2 pong send_ns

    rtt    δ = (t3 − t0) − (t2 − t1)        the responder's hold time does not count
    offset θ = ((t1 − t0) + (t2 − t3)) / 2  responder clock − pinger clock

What must hold:
- :class:`ClockSync` reports θ of the *minimum-RTT* exchange in a sliding window (NTP's clock filter: the
  fastest exchange is the least asymmetric one, so its offset has the smallest error, |error| ≤ δ_min / 2).
- One-way estimates use that θ: forward ``t1 − t0 − θ``, backward ``t3 − t2 + θ``; the age of any received
  message is ``recv − (send − θ_sender)``.
- A responder that names the pinger's own clock domain (``PongMsg.clock_domain``, :mod:`.clock_domain`: the
  same CLOCK_MONOTONIC) has θ = 0 exactly, and :class:`ClockSync` reports 0 (:attr:`ClockSync.shared`) while
  the best exchange's estimate is within its bound of 0, which a genuine one always is. This matters: two loops
  that poll once a tick make the two directions' waits add up to about one period, which the symmetric
  estimate splits in half, so without it every one-way figure on one host reads about half a period.
- Every histogram is a :class:`~teleimpedance.runtime.timing.TimingStat` (constant memory, safe on the loop).
- A pong whose round trip is negative or longer than :data:`PLAUSIBLE_AGE_NS` (forged stamps) is counted in
  :attr:`Pinger.implausible` and changes nothing.
- A pong counts only if it answers a ping this pinger sent (its ``ping_seq`` among the last
  :data:`SENT_PINGS_KEPT`, with that ping's own send time): other pongs are counted in :attr:`Pinger.unsolicited`
  (or :attr:`Pinger.foreign` when they answer another node's ping) and change nothing.
- One responder answers a ping once. A second answer to the same ping from the same responder (one of the two
  is forged: an observer on a plain-TCP link sees every ping) is counted in :attr:`Pinger.duplicate`, and the
  exchange is discarded from the offset's window with it: a forger racing the real responder adds nothing.
- An exchange whose offset disagrees with the responder's history (:meth:`ClockSync.agrees`: further from the
  best exchange than the two half round trips plus :data:`OFFSET_DRIFT` of the time between them plus
  :data:`OFFSET_SLACK_NS`; two genuine exchanges always agree, each being within half its round trip of the
  true offset) is held, not used, and counted (:attr:`ClockSync.inconsistent`). Only a run of
  :data:`OFFSET_CONFIRM` consecutive held exchanges that agree with one another replaces the estimate (a
  genuine step: the peer's monotonic clock stopped while it was suspended), counted in :attr:`ClockSync.steps`.
  So forged pongs move the offset by at most the drift allowance while real pongs keep arriving, and the
  forged pongs are counted.
- Offsets are kept per responder (the pong header's ``source``): a second master, or a master restarted on
  another PC, never moves the offset of the current peer. :meth:`Pinger.offset_for` gives a responder's
  offset only while its newest pong is at most :data:`OFFSET_MAX_AGE_NS` old; after that the offset is
  unknown again (counted in :attr:`Pinger.expired`), so two clocks that drift apart while pongs stop cannot
  make old messages look fresh.

What it cannot do: tell the first exchange of a responder from a forged one (a forger who wins the first race
sets the offset, and the real responder's pongs then look forged). That is what TLS and the access control are
for (docs/transport.md §5).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, NamedTuple

from ..timing import TimingStat
from .wire import Header, PongMsg

#: The bound on a plausible message age or round trip (either way, after the clock offset): one hour.
PLAUSIBLE_AGE_NS = 3600 * 10**9
#: Our own pings a pong may answer (at 10 Hz, the last 3.2 s).
SENT_PINGS_KEPT = 32
#: How far a pong's ``ping_send_ns`` may be from the time we noted when sending that ping (the outlet stamps
#: the header a few µs after we note it).
PING_STAMP_TOLERANCE_NS = 5_000_000
#: A responder's offset is used for at most this long after its newest pong: two quartz clocks 100 ppm apart
#: drift 3 ms in that time, far inside a command timeout (20 ms by default).
OFFSET_MAX_AGE_NS = 30 * 10**9
#: The drift two clocks may show between two exchanges that must agree: 200 ppm (twice a cheap quartz's).
OFFSET_DRIFT = 200e-6
#: What two agreeing exchanges may differ by beyond their half round trips and the drift (integer rounding).
OFFSET_SLACK_NS = 10_000
#: Consecutive, mutually agreeing exchanges that disagree with the estimate and replace it (0.5 s at 10 Hz).
OFFSET_CONFIRM = 5


class _Exchange(NamedTuple):
    rtt: int
    offset: int
    t3: int  # when the pong was taken (our clock): the drift allowance grows with the time between two
    key: int  # the ping it answered (-1: none) (to discard it if the ping turns out to have been answered twice)
    shared: bool = False  # the responder named our clock domain


class ClockSync:
    """Offset of a peer's clock from ours, from the minimum-RTT exchange of the last ``window`` agreeing ones."""

    __slots__ = (
        "_held",
        "_samples",
        "count",
        "inconsistent",
        "offset_ns",
        "rtt_min_ns",
        "shared",
        "steps",
        "taken",
        "window",
    )

    def __init__(self, window: int = 64) -> None:
        if window < 1:
            raise ValueError("window must be >= 1")
        self.window = int(window)
        self._samples: deque[_Exchange] = deque(maxlen=self.window)
        self._held: list[_Exchange] = []  # consecutive exchanges that disagree with the estimate
        self.offset_ns = 0
        self.rtt_min_ns: int | None = None
        self.shared = False  # the offset is 0 because the best exchange's responder reads our clock
        self.count = 0  # exchanges taken into the window
        self.inconsistent = 0  # exchanges held because they disagreed with the estimate
        self.steps = 0  # times a run of held exchanges replaced the estimate
        self.taken = False  # whether the newest exchange was taken (it agreed, or completed a run)

    @property
    def valid(self) -> bool:
        """Whether there is an estimate (its exchanges may all have been discarded since)."""
        return bool(self._samples)

    @staticmethod
    def agrees(a: _Exchange, b: _Exchange) -> bool:
        """Whether two exchanges can both be genuine: each is within half its round trip of the true offset, so
        they differ by at most the sum of those, plus the drift between their times and the rounding slack."""
        allowed = (a.rtt + b.rtt) / 2 + OFFSET_DRIFT * abs(a.t3 - b.t3) + OFFSET_SLACK_NS
        return abs(a.offset - b.offset) <= allowed

    def add(self, t0: int, t1: int, t2: int, t3: int, key: int = -1, shared: bool = False) -> tuple[int, int]:
        """Add one exchange (``key``: the ping it answers; ``shared``: its responder named our clock domain);
        returns its ``(rtt_ns, offset_ns)``. :attr:`taken` says whether it entered the window."""
        rtt = (t3 - t0) - (t2 - t1)
        offset = ((t1 - t0) + (t2 - t3)) // 2
        ex = _Exchange(rtt, offset, t3, key, shared)
        best = min(self._samples) if self._samples else None
        if best is None or self.agrees(ex, best):
            self._held.clear()  # the run of disagreeing exchanges is broken
            self._samples.append(ex)
            self.taken = True
        else:
            self.inconsistent += 1
            held = self._held
            if held and not self.agrees(ex, min(held)):
                held.clear()
            held.append(ex)
            self.taken = len(held) >= OFFSET_CONFIRM
            if self.taken:  # confirmed: the peer's clock really stepped
                self._samples.clear()
                self._samples.extend(held)
                held.clear()
                self.steps += 1
        if self.taken:
            self.count += 1
            self._update()
        return rtt, offset

    def discard(self, key: int) -> bool:
        """Forget the exchange that answered ping ``key`` (window or held run); whether there was one."""
        for store in (self._samples, self._held):
            for ex in store:
                if ex.key == key:
                    store.remove(ex)
                    self._update()
                    return True
        return False

    def _update(self) -> None:
        if self._samples:
            best = min(self._samples)  # smallest rtt (ties: smaller offset, deterministic)
            self.rtt_min_ns, self.offset_ns = best.rtt, best.offset
            # one clock: the true offset is 0, which the estimate's bound contains for a genuine responder
            self.shared = best.shared and abs(best.offset) <= best.rtt / 2 + OFFSET_SLACK_NS
            if self.shared:
                self.offset_ns = 0
        else:  # every exchange discarded: no estimate (offset_ns keeps the last one for reports)
            self.rtt_min_ns = None

    def error_bound_ns(self) -> float:
        """Upper bound of |offset error| from the best exchange (half its RTT)."""
        return math.inf if self.rtt_min_ns is None else self.rtt_min_ns / 2


class Pinger:
    """Turns pongs that answer our own pings (sent by ``source``) into RTT, offset and one-way samples, per
    responder.

    ``sync`` is the :class:`ClockSync` of the *peer*: the responder set with :meth:`set_peer` (a follower sets
    its current command source, which its watchdog chose) or :meth:`adopt_peer` (a master, the source of the
    follower's states, once it has answered a ping), else the responder of the newest accepted pong.
    """

    def __init__(self, source: int, window: int = 64, keep: int = 0, clock_domain: int = 0) -> None:
        self.source = source
        self.clock_domain = clock_domain  # ours (0: unknown, never shared)
        self.window = window
        self.syncs: dict[int, ClockSync] = {}
        self.last_pong_ns: dict[int, int] = {}
        self.peer: int | None = None
        self._newest_responder: int | None = None
        # our newest pings: seq -> (send_ns, the responders that answered it), oldest first
        self._sent: dict[int, tuple[int, set[int]]] = {}
        self.rtt = TimingStat("rtt")
        self.forward = TimingStat("one_way_forward")
        self.backward = TimingStat("one_way_backward")
        self.pongs = 0
        self.foreign = 0  # pongs answering another node's ping
        self.implausible = 0  # pongs whose stamps give a negative or hour-long round trip
        self.unsolicited = 0  # pongs to our source that answer no ping we sent (or not with its send time)
        self.duplicate = 0  # second answers to one ping from one responder (one of the two is forged)
        self.expired = 0  # times the peer's offset went unknown because its pongs stopped
        # raw (t0, t1, t2, t3) for reports
        self.keep: deque[tuple[int, int, int, int]] | None = deque(maxlen=keep) if keep else None
        self._empty = ClockSync(window)
        self._forgotten = [0, 0]  # inconsistent, steps of responders no longer kept

    def sent(self, seq: int, send_ns: int) -> None:
        """Note one of our pings (its seq and, within a few µs, its header send time)."""
        if seq:
            sent = self._sent
            sent[seq] = (send_ns, set())
            if len(sent) > SENT_PINGS_KEPT:
                del sent[next(iter(sent))]

    def set_peer(self, source: int | None) -> None:
        self.peer = source

    def adopt_peer(self, source: int, now_ns: int) -> bool:
        """Make ``source`` the peer if it has answered our pings (its offset is known); whether it is the peer.

        For streams any node can publish on (the master's view of the follower's states): a forged message from
        a source that never answered a ping must not become the peer, or the offset every age check uses would
        turn unknown and those checks would stop (a forged state did that, then a forged feedback with a
        584-year stamp was taken)."""
        if source == self.peer:
            return True
        if self.offset_for(source, now_ns) is None:
            return False
        self.peer = source
        return True

    @property
    def sync(self) -> ClockSync:
        source = self.peer if self.peer is not None else self._newest_responder
        return self.syncs.get(source, self._empty) if source is not None else self._empty

    @property
    def inconsistent(self) -> int:
        """Exchanges held because their offset disagreed with their responder's history, every responder."""
        return sum(s.inconsistent for s in self.syncs.values()) + self._forgotten[0]

    @property
    def steps(self) -> int:
        """Offsets replaced by a run of agreeing held exchanges, every responder."""
        return sum(s.steps for s in self.syncs.values()) + self._forgotten[1]

    def offset_for(self, source: int, now_ns: int) -> int | None:
        """``source``'s clock minus ours, or ``None`` if it never answered or its newest pong is too old."""
        sync = self.syncs.get(source)
        if sync is None or not sync.valid:
            return None
        if now_ns - self.last_pong_ns[source] > OFFSET_MAX_AGE_NS:
            self._forget(source)
            self.expired += 1
            return None
        return sync.offset_ns

    def peer_offset(self, now_ns: int) -> int | None:
        """The peer's offset (see :attr:`sync`), or ``None`` while unknown or expired."""
        source = self.peer if self.peer is not None else self._newest_responder
        return None if source is None else self.offset_for(source, now_ns)

    def _forget(self, source: int) -> None:
        sync = self.syncs.pop(source)
        self._forgotten[0] += sync.inconsistent
        self._forgotten[1] += sync.steps
        self.last_pong_ns.pop(source, None)

    def on_pong(self, header: Header, pong: PongMsg, t3: int) -> int | None:
        """Record a pong taken at ``t3``; returns its RTT (ns), or ``None`` if it is not a valid answer to one
        of our pings or its offset is held (see the module docstring)."""
        if pong.ping_source != self.source:
            self.foreign += 1
            return None
        t0, t1, t2 = pong.ping_send_ns, pong.ping_recv_ns, header.send_ns
        if not 0 <= (t3 - t0) - (t2 - t1) <= PLAUSIBLE_AGE_NS:
            self.implausible += 1
            return None
        ping = self._sent.get(pong.ping_seq)
        if ping is None or abs(ping[0] - t0) > PING_STAMP_TOLERANCE_NS:
            self.unsolicited += 1
            return None
        responder = header.source
        answered = ping[1]
        sync = self.syncs.get(responder)
        if responder in answered:
            self.duplicate += 1
            if sync is not None:
                sync.discard(pong.ping_seq)
            return None
        answered.add(responder)
        if sync is None:
            if len(self.syncs) >= 8:  # bounded: forget the responder heard from longest ago
                self._forget(min(self.syncs, key=lambda r: self.last_pong_ns.get(r, -1)))
            sync = self.syncs[responder] = ClockSync(self.window)
        shared = self.clock_domain != 0 and pong.clock_domain == self.clock_domain
        rtt, _ = sync.add(t0, t1, t2, t3, key=pong.ping_seq, shared=shared)
        if not sync.taken:
            return None
        self.last_pong_ns[responder] = t3
        self._newest_responder = responder
        theta = sync.offset_ns
        self.pongs += 1
        self.rtt.record(rtt)
        self.forward.record(t1 - t0 - theta)
        self.backward.record(t3 - t2 + theta)
        if self.keep is not None:
            self.keep.append((t0, t1, t2, t3))
        return rtt


def respond(ping_header: Header, recv_ns: int, clock_domain: int = 0) -> PongMsg:
    """The pong answering a ping taken from the ring at ``recv_ns`` (t1), naming our ``clock_domain``; its
    header send_ns will be t2."""
    return PongMsg(
        ping_source=ping_header.source,
        ping_seq=ping_header.seq,
        ping_send_ns=ping_header.send_ns,
        ping_recv_ns=recv_ns,
        clock_domain=clock_domain,
    )


def age_ns(recv_ns: int, send_ns: int, sender_offset_ns: int) -> int:
    """Age on receive of a message sent at ``send_ns`` on a clock ``sender_offset_ns`` ahead of ours."""
    return recv_ns - (send_ns - sender_offset_ns)


def summary_ms(stat: TimingStat) -> dict[str, Any]:
    """Count, p50, p99, max, mean (ms), negatives and the histogram (``[[lo_ms, hi_ms, count], ...]``) of a
    latency histogram; only the count and ``None`` figures without samples."""
    snap = stat.snapshot()
    if snap.count == 0:
        return {"count": 0, "p50": None, "p99": None, "max": None, "mean": None}
    f = 1e-6
    return {
        "count": snap.count,
        "p50": snap.p50 * f,
        "p99": snap.p99 * f,
        "max": snap.max * f,
        "mean": snap.mean * f,
        "negative": snap.negative,
        "histogram_ms": [[lo * f, hi * f, c] for lo, hi, c in stat.histogram()],
    }


class EndToEnd:
    """End-to-end figures on the master: glove reading → hand command applied; contact onset → vibration.

    ``offset_ns`` is the follower's clock minus the master's (from :class:`ClockSync`); both figures are
    master-clock durations. A figure beyond :data:`PLAUSIBLE_AGE_NS` either way (forged stamps) is not
    recorded: it is counted in :attr:`implausible` and ``None`` is returned.
    """

    def __init__(self) -> None:
        self.glove_to_applied = TimingStat("glove_to_applied")
        self.contact_to_vibration = TimingStat("contact_to_vibration")
        self.implausible = 0
        self._last_cmd_seq = 0

    def _plausible(self, value: int) -> bool:
        if -PLAUSIBLE_AGE_NS <= value <= PLAUSIBLE_AGE_NS:
            return True
        self.implausible += 1
        return False

    def on_state(self, cmd_seq: int, cmd_source_ns: int, cmd_applied_ns: int, offset_ns: int) -> int | None:
        """Record the figure for a newly applied command (each command once); returns it in ns."""
        if cmd_seq == 0 or cmd_applied_ns == 0 or cmd_seq == self._last_cmd_seq or cmd_source_ns == 0:
            return None
        self._last_cmd_seq = cmd_seq
        value = (cmd_applied_ns - offset_ns) - cmd_source_ns
        if not self._plausible(value):
            return None
        self.glove_to_applied.record(value)
        return value

    def on_vibration(self, onset_ns: int, applied_ns: int, offset_ns: int) -> int | None:
        """Record contact onset → vibration for an event caused at ``onset_ns``; returns it in ns (or ``None``)."""
        value = applied_ns - (onset_ns - offset_ns)
        if not self._plausible(value):
            return None
        self.contact_to_vibration.record(value)
        return value
