"""Time series batched into columns: one ``send_columns`` call per series and flush instead of one log per sample.

What must hold: every sample added is sent exactly once, at its own time on the ``time`` timeline (a timestamp,
ns since the epoch), in the order added; a series' names and colours are sent once (static) before its first
samples; a sample with fewer or more values than the series has names is a ``ValueError`` when it is added,
never a bad column later. NaN values are sent as they are (Rerun leaves a gap in the line).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

TIMELINE = "time"


class Series:
    """One entity of ``len(names)`` scalar lines (``Scalars`` with a ``SeriesLines`` style)."""

    __slots__ = ("_rows", "_styled", "_times", "colors", "entity", "names", "sent", "width")

    def __init__(
        self, entity: str, names: Sequence[str], colors: Sequence[Sequence[int]], width: float | None = None
    ) -> None:
        if len(colors) != len(names):
            raise ValueError(f"{entity}: {len(names)} names but {len(colors)} colours")
        self.entity = entity
        self.names = tuple(names)
        self.colors = [tuple(int(c) for c in color) for color in colors]
        self.width = width
        self._times: list[int] = []
        self._rows: list[Sequence[float]] = []
        self._styled = False
        self.sent = 0

    def add(self, t_ns: int, values: Sequence[float]) -> None:
        if len(values) != len(self.names):
            raise ValueError(f"{self.entity}: {len(values)} values for {len(self.names)} series")
        self._times.append(t_ns)
        self._rows.append(values)

    def pending(self) -> int:
        return len(self._times)

    def flush(self, rec: rr.RecordingStream) -> int:
        """Send what was added since the last flush; returns how many samples."""
        n = len(self._times)
        if not self._styled:
            widths = None if self.width is None else [self.width] * len(self.names)
            rec.log(self.entity, rr.SeriesLines(names=self.names, colors=self.colors, widths=widths), static=True)
            self._styled = True
        if n == 0:
            return 0
        times = np.array(self._times, dtype="datetime64[ns]")
        rows = np.array(self._rows, dtype=np.float64).reshape(n, len(self.names))
        rec.send_columns(
            self.entity, indexes=[rr.TimeColumn(TIMELINE, timestamp=times)], columns=rr.Scalars.columns(scalars=rows)
        )
        self._times.clear()
        self._rows.clear()
        self.sent += n
        return n


@dataclass(frozen=True)
class Spec:
    """What a series is: its entity path, one name and colour per line, a line width (``None``: Rerun's)."""

    entity: str
    names: tuple[str, ...]
    colors: tuple[tuple[int, int, int], ...]
    width: float | None = None


class SeriesSet:
    """The series of one view, created on first use and flushed together."""

    def __init__(self) -> None:
        self.series: dict[str, Series] = {}

    def add(self, spec: Spec, t_ns: int, values: Sequence[float]) -> None:
        s = self.series.get(spec.entity)
        if s is None:
            s = self.series[spec.entity] = Series(spec.entity, spec.names, spec.colors, spec.width)
        s.add(t_ns, values)

    def pending(self) -> int:
        return sum(s.pending() for s in self.series.values())

    def flush(self, rec: rr.RecordingStream) -> int:
        return sum(s.flush(rec) for s in self.series.values())
