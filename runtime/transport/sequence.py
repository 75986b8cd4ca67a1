"""Sequence bookkeeping for one received stream: gaps, reordering, duplicates, implausible jumps, new sources.

What must hold:
- A message with ``seq`` one above the newest is in order; up to ``max_jump`` above is accepted and counts the
  missing ones as a gap; equal or below is *old* (duplicate or reordered), counted, and not accepted.
- More than ``max_jump`` above the newest is a *jump*: counted, not accepted, and the newest does not move. No
  single message can capture the tracker: a forged ``seq = 2^64 − 1`` used to make every real message after it
  "old" for good.
- A run of :data:`RESYNC_RUN` consecutive seqs (each one above the previous) that the newest cannot explain
  (old ones, or jumps) re-bases the stream on the run's last seq (``RESYNC``, counted in ``resyncs``; no gap is
  counted). So a forged jump inside the bound costs at most ``RESYNC_RUN − 1`` real messages, and a sender
  whose seq really moved far (a long outage) is followed again after that many. An accepted message breaks the
  run; duplicates never form one.
- A message from a different ``source`` (a restarted sender) starts a new sequence when
  :meth:`SequenceTracker.classify` is told to adopt it.

The trade-off of the bound: a genuine outage of more than ``max_jump`` messages is not counted as a gap (it is
counted as a resync); 1000 is 5 s of 200 Hz commands, far beyond any watchdog timeout.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

#: The largest forward step of ``seq`` taken as a gap (1000 = 5 s of 200 Hz commands).
MAX_JUMP = 1000
#: Consecutive seqs the newest cannot explain after which the stream is re-based on them (3 commands: 15 ms
#: at 200 Hz, inside the default 20 ms watchdog timeout).
RESYNC_RUN = 3


class Order(IntEnum):
    IN_ORDER = 0  # seq == newest + 1 (or the first message of a source)
    GAP = 1  # newest + 1 < seq <= newest + max_jump: newer, some missing
    OLD = 2  # seq <= newest: duplicate or reordered, must not be applied
    FOREIGN = 3  # another source while the current one is kept
    JUMP = 4  # seq > newest + max_jump: implausible, must not be applied
    RESYNC = 5  # the last of a run of RESYNC_RUN unexplained consecutive seqs: the stream re-based on it

    @property
    def accepted(self) -> bool:
        """Whether the message is the new newest of its stream (may be applied)."""
        return self in (Order.IN_ORDER, Order.GAP, Order.RESYNC)


class SequenceTracker:
    __slots__ = (
        "_run_len",
        "_run_next",
        "foreign",
        "gaps",
        "jumps",
        "max_jump",
        "newest",
        "old",
        "received",
        "resyncs",
        "source",
        "sources",
    )

    def __init__(self, max_jump: int = MAX_JUMP) -> None:
        if max_jump < 1:
            raise ValueError("max_jump must be >= 1")
        self.max_jump = int(max_jump)
        self.source: int | None = None
        self.newest = 0
        self.received = 0
        self.gaps = 0  # messages missing between accepted ones
        self.old = 0  # duplicates and reordered messages
        self.jumps = 0  # messages implausibly far ahead of the newest
        self.resyncs = 0  # times a run of unexplained messages re-based the stream
        self.foreign = 0  # messages from a source that was not adopted
        self.sources = 0  # sources adopted so far (1 + restarts)
        self._run_next = -1  # the seq that would continue the current run of unexplained messages
        self._run_len = 0

    def classify(self, source: int, seq: int, adopt_new_source: bool = True) -> Order:
        """Classify and count ``(source, seq)``; the newest seq moves for IN_ORDER, GAP and RESYNC."""
        self.received += 1
        if source != self.source:
            if self.source is not None and not adopt_new_source:
                self.foreign += 1
                return Order.FOREIGN
            self.source = source
            self.sources += 1
            self.newest = seq
            self._run_len = 0
            return Order.IN_ORDER
        d = seq - self.newest
        if 0 < d <= self.max_jump:
            self.newest = seq
            self._run_len = 0
            if d == 1:
                return Order.IN_ORDER
            self.gaps += d - 1
            return Order.GAP
        # unexplained by the newest: old (d <= 0) or a jump (d > max_jump); a consecutive run of them re-bases
        self._run_len = self._run_len + 1 if seq == self._run_next else 1
        self._run_next = seq + 1
        if self._run_len >= RESYNC_RUN:
            self.newest = seq
            self._run_len = 0
            self.resyncs += 1
            return Order.RESYNC
        if d <= 0:
            self.old += 1
            return Order.OLD
        self.jumps += 1
        return Order.JUMP

    def snapshot(self) -> dict[str, Any]:
        return {
            "received": self.received,
            "gaps": self.gaps,
            "old": self.old,
            "jumps": self.jumps,
            "resyncs": self.resyncs,
            "foreign": self.foreign,
            "sources": self.sources,
        }
