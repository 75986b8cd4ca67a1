"""Measure latency against a running daemon from a separate process (``teleimpedance latency``).

The probe publishes pings on ``teleimpedance/<rig>/probe/ping`` at a fixed rate (absolute schedule) and takes
the target's pongs from ``teleimpedance/<rig>/<target>/pong``, busy-polling so that its own receive time is
exact. The daemon answers from its control loop, so ``t1`` is the tick at which the loop took the ping: the
RTT therefore includes the time the ping waited in the daemon's ring for the next tick (up to one control
period) — the same wait a command has — while the daemon's own hold time (t2 − t1) is excluded.

What must hold: exactly ``count`` pings are measured after ``warmup`` unmeasured ones; pongs that do not
arrive within ``timeout_s`` of the last ping count as lost (a late pong is not lost: it is measured, its RTT
says how late); percentiles are exact (computed from every sample, not from a histogram). The probe never
sends faster than ``rate_hz``: send slots it slept through (the probe descheduled for a period or more) are
skipped and counted (``skipped_slots``), not sent in a burst when it runs again. A burst would overflow the
responder's ring (``transport.ring_capacity`` samples, oldest dropped) and the tool would report its own
catch-up as lost pings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import keys
from .clock_domain import clock_domain
from .latency import ClockSync
from .session import Inlet, Transport
from .wire import PingMsg, PongMsg

PAPER_MEAN_MS = 4.56  # Hu et al. 2025, TCP/IP, "optimal network conditions"
PAPER_MAX_MS = 8.58

#: One measured ping: (t0 ping sent, t1 taken by the target, t2 pong sent, t3 pong received), ns.
PongTimes = tuple[int, int, int, int, bool]  # t0, t1, t2, t3, and whether the responder shares our clock


class ProbeError(RuntimeError):
    """The target did not show up or did not answer; the message says what to check."""


def discover_rigs(transport: Transport, timeout_s: float = 2.0) -> dict[str, set[str]]:
    """Rigs whose daemons announce liveliness tokens (``{rig: {roles}}``; tools are not counted)."""
    import zenoh

    found: dict[str, set[str]] = {}
    replies = transport.require_session().liveliness().get(keys.alive_pattern("*"), timeout=timeout_s)
    for reply in replies:
        try:
            ok = reply.ok
        except Exception:
            ok = None
        if ok is None or ok.kind != zenoh.SampleKind.PUT:
            continue
        parsed = keys.parse(str(ok.key_expr))
        if parsed and parsed[1] in ("master", "follower"):  # tools (recorder, probe) do not make a rig
            found.setdefault(parsed[0], set()).add(parsed[1])
    return found


def open_tool_transport(
    role: str, connect: list[str], rig: str | None = None, zenoh_file: str | None = None, discover_s: float = 3.0
) -> Transport:
    """An open transport for a tool (``probe``, ``recorder``) connected to ``connect``.

    Without ``rig``, the rig name is taken from the liveliness tokens seen within ``discover_s``: exactly one
    rig must be announcing, otherwise :class:`ProbeError` lists what was found.
    """
    from .config import TransportConfig

    t = Transport(
        TransportConfig(), rig or "unknown", role, listen=[], connect=list(connect), zenoh_file=zenoh_file or ""
    ).open()
    if rig is None:
        deadline = time.monotonic() + discover_s
        found: dict[str, set[str]] = {}
        while time.monotonic() < deadline and not found:
            found = discover_rigs(t, timeout_s=min(1.0, discover_s))
            if not found:
                time.sleep(0.1)
        if len(found) != 1:
            t.close()
            seen = ", ".join(f"{r} ({'/'.join(sorted(x))})" for r, x in sorted(found.items())) or "none"
            raise ProbeError(
                f"cannot tell which rig to use: rigs announcing at {', '.join(connect)}: {seen}. "
                "Start a daemon there or pass --rig-name NAME."
            )
        t.rig = next(iter(found))
    return t


def stats_ms(values_ns: Sequence[int]) -> dict[str, float | int | None]:
    a = np.asarray(values_ns, dtype=np.float64) * 1e-6
    if a.size == 0:
        return {"count": 0, "p50": None, "p99": None, "max": None, "mean": None, "min": None}
    return {
        "count": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "mean": float(a.mean()),
        "min": float(a.min()),
    }


class SendSlots:
    """Absolute send times ``start + k·period``; a slot the sender slept through is skipped, never sent late.

    :meth:`take` is called once the time of :attr:`next_ns` has come: it returns how many slots were skipped
    (0 normally), counts them in :attr:`skipped`, and moves :attr:`next_ns` to the first slot after ``now``. The
    caller sends once per call, so a stall of several periods gives one send at once and then the grid again.
    """

    __slots__ = ("next_ns", "period_ns", "skipped")

    def __init__(self, start_ns: int, period_ns: int) -> None:
        if period_ns <= 0:
            raise ValueError("period_ns must be > 0")
        self.next_ns = int(start_ns)
        self.period_ns = int(period_ns)
        self.skipped = 0

    def take(self, now_ns: int) -> int:
        if now_ns < self.next_ns:
            raise ValueError(f"slot at {self.next_ns} taken early, at {now_ns}")
        missed = (now_ns - self.next_ns) // self.period_ns  # slots whose time had fully passed before this one
        self.skipped += missed
        self.next_ns += (missed + 1) * self.period_ns
        return missed


def run_probe(
    transport: Transport,
    target: str = "follower",
    *,
    count: int = 1000,
    rate_hz: float = 200.0,
    warmup: int = 20,
    timeout_s: float = 1.0,
    wait_s: float = 10.0,
    progress: Callable[[int, int], None] | None = None,
    clock: Callable[[], int] = time.monotonic_ns,
) -> dict[str, Any]:
    """Ping ``target`` ``count`` times at ``rate_hz``; RTT, offset and one-way figures (ms) as a dict.

    ``clock`` paces the pings and bounds the waits (the transport's own clock stamps the messages)."""
    if count < 1 or rate_hz <= 0:
        raise ValueError("count must be >= 1 and rate_hz > 0")
    presence = transport.presence()
    ping_out = transport.outlet("ping")
    pong_in = transport.inlet("pong", target, capacity=max(1024, 4 * count))
    deadline = clock() + int(wait_s * 1e9)
    while not presence.present(target):
        presence.poll()
        if clock() > deadline:
            raise ProbeError(
                f"no {target} of rig {transport.rig!r} announced itself within {wait_s:g} s: is the daemon "
                "running, is --connect its listening endpoint, and is --rig its rig name?"
            )
        time.sleep(0.01)
    time.sleep(0.05)  # let the subscriber declarations reach the target

    period = int(1e9 / rate_hz)
    total = warmup + count
    measured_seqs: list[int] = []
    samples: dict[int, PongTimes] = {}
    slots = SendSlots(clock() + period, period)
    for i in range(total):
        while (now := clock()) < slots.next_ns:  # absolute schedule; poll pongs while waiting
            _take(pong_in, transport.source, samples)
            if slots.next_ns - now > 300_000:
                time.sleep(0.0001)
        slots.take(now)
        seq = ping_out.send(PingMsg())
        if i >= warmup and seq:
            measured_seqs.append(seq)
        if progress is not None and i >= warmup:
            progress(i - warmup + 1, count)
    end = clock() + int(timeout_s * 1e9)
    while clock() < end and not all(s in samples for s in measured_seqs):
        _take(pong_in, transport.source, samples)
    measured = [samples[s] for s in measured_seqs if s in samples]
    out = _report(measured, len(measured_seqs), target, transport, rate_hz, warmup)
    out["skipped_slots"] = slots.skipped
    return out


def _take(inlet: Inlet, source: int, samples: dict[int, PongTimes]) -> None:
    for r in inlet.poll(limit=256):
        pong = r.msg
        if isinstance(pong, PongMsg) and pong.ping_source == source:  # the pong inlet decodes nothing else
            shared = pong.clock_domain != 0 and pong.clock_domain == clock_domain()
            samples[pong.ping_seq] = (pong.ping_send_ns, pong.ping_recv_ns, r.header.send_ns, r.recv_ns, shared)


def _report(
    measured: list[PongTimes], sent: int, target: str, transport: Transport, rate_hz: float, warmup: int
) -> dict[str, Any]:
    sync = ClockSync(window=max(1, len(measured)))
    rtts = []
    for t0, t1, t2, t3, shared in measured:
        rtt, _ = sync.add(t0, t1, t2, t3, shared=shared)
        rtts.append(rtt)
    theta = sync.offset_ns
    forward = [t1 - t0 - theta for t0, t1, _, _, _ in measured]
    backward = [t3 - t2 + theta for _, _, t2, t3, _ in measured]
    hold = [t2 - t1 for _, t1, t2, _, _ in measured]
    one_way = stats_ms(forward)
    paper: dict[str, float] = {"mean_ms": PAPER_MEAN_MS, "max_ms": PAPER_MAX_MS}
    out = {
        "target": target,
        "rig": transport.rig,
        "rate_hz": rate_hz,
        "warmup": warmup,
        "sent": sent,
        "received": len(measured),
        "lost": sent - len(measured),
        "rtt_ms": stats_ms(rtts),
        "one_way_forward_ms": one_way,
        "one_way_backward_ms": stats_ms(backward),
        "responder_hold_ms": stats_ms(hold),
        "clock_offset_ns": int(theta),
        "clock_shared": sync.shared,  # the target reads our CLOCK_MONOTONIC: the offset is 0, not estimated
        "offset_error_bound_ns": None if not measured else sync.error_bound_ns(),
        "paper": paper,
    }
    mean, peak = one_way["mean"], one_way["max"]
    if mean:
        paper["mean_ratio"] = PAPER_MEAN_MS / mean if mean > 0 else math.inf
        paper["max_ratio"] = PAPER_MAX_MS / peak if peak and peak > 0 else math.inf
    return out
