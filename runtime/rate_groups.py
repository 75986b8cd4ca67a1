"""Phases for a loop's slow rate groups, so that no two of them land on one tick where their divisors allow it.

A *rate group* is work that runs every ``divisor`` ticks for ``span`` consecutive ticks from its phase (a
scheduler task at ``base / divisor`` has span 1; a status job advanced one piece per tick spans its pieces).
Two groups *collide* on a tick both occupy. On this VM code runs cold after every sleep, so a tick that carries
two slow groups costs their sum and overruns far more often than a tick that carries one (issue #15: ticks with
state + feedback overran 10–15 % of the time, plain ones 1–2 %).

What must hold:
- :func:`assign_phases` gives each group a phase in ``[0, divisor)``, greedily: the most frequent group first,
  at phase 0 (a daemon's command or state group keeps the slot it had before phases existed), then the groups
  spanning the most ticks (a contiguous window is the hardest to fit), then the most frequent, each at the
  phase that collides least with the groups already placed, and among those the one farthest from them (room
  for the groups still to come; then the smallest phase):
  deterministic for a given list of groups. Greedy, so not always optimal: the tests compare it with a brute
  force on small cases and with :func:`unavoidable` on the daemons' default rates.
- :func:`collisions` counts, per pair of groups, the ticks of one hyperperiod (the divisors' least common
  multiple, at most :data:`MAX_HYPERPERIOD` ticks: beyond that the count is over that many ticks) both occupy;
  :func:`unavoidable` is, per pair, the least that pair can collide at any relative phase: a lower bound of
  the total, so a total equal to it is the minimum.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

#: The longest cycle of ticks the counts enumerate (a longer least common multiple is cut to this).
MAX_HYPERPERIOD = 200_000


@dataclass(frozen=True)
class RateGroup:
    """Work every ``divisor`` ticks, occupying ``span`` consecutive ticks from its phase."""

    name: str
    divisor: int
    span: int = 1

    def __post_init__(self) -> None:
        if self.divisor < 1 or self.span < 1:
            raise ValueError(
                f"rate group {self.name!r}: divisor and span must be >= 1, got {self.divisor}, {self.span}"
            )


def hyperperiod(groups: Iterable[RateGroup]) -> int:
    """The ticks after which every group's pattern repeats (capped at :data:`MAX_HYPERPERIOD`)."""
    h = 1
    for g in groups:
        h = math.lcm(h, g.divisor)
        if h >= MAX_HYPERPERIOD:
            return MAX_HYPERPERIOD
    return h


def occupied(group: RateGroup, phase: int, horizon: int) -> list[int]:
    """The ticks in ``[0, horizon)`` that ``group`` at ``phase`` occupies (a span wraps around the horizon)."""
    ticks = set()
    for start in range(phase, horizon, group.divisor):
        for k in range(min(group.span, group.divisor)):
            ticks.add((start + k) % horizon)
    return sorted(ticks)


def assign_phases(groups: Sequence[RateGroup]) -> dict[str, int]:
    """A phase per group name (see the module docstring); names must be unique."""
    names = [g.name for g in groups]
    if len(set(names)) != len(names):
        raise ValueError(f"rate group names must be unique, got {names}")
    horizon = hyperperiod(groups)
    load = [0] * horizon  # how many placed groups occupy each tick
    phases: dict[str, int] = {}
    by_rate = sorted(groups, key=lambda g: (g.divisor, names.index(g.name)))
    order = by_rate[:1] + sorted(by_rate[1:], key=lambda g: (-g.span, g.divisor, names.index(g.name)))
    for g in order:
        gap = _distance_to_load(load)
        best_phase, best = 0, (math.inf, 0)
        for phase in range(g.divisor):
            ticks = occupied(g, phase, horizon)
            # fewest collisions; then the farthest from the placed groups, to leave room for those still to come
            score = (sum(load[t] for t in ticks), -min(gap[t] for t in ticks))
            if score < best:
                best_phase, best = phase, score
        phases[g.name] = best_phase
        for t in occupied(g, best_phase, horizon):
            load[t] += 1
    return {name: phases[name] for name in names}


def _distance_to_load(load: list[int]) -> list[int]:
    """Per tick, the circular distance to the nearest occupied tick (the horizon's length if none is)."""
    n = len(load)
    if not any(load):
        return [n] * n
    dist = [n] * n
    for _ in range(2):  # two sweeps each way cover the wrap-around
        for i in range(n):
            dist[i] = 0 if load[i] else min(dist[i], dist[i - 1] + 1)
        for i in range(n - 1, -1, -1):
            dist[i] = min(dist[i], dist[(i + 1) % n] + 1)
    return dist


def collisions(groups: Sequence[RateGroup], phases: dict[str, int]) -> dict[tuple[str, str], int]:
    """Per pair of groups (in list order), the ticks of one hyperperiod both occupy (pairs that never meet are
    left out)."""
    horizon = hyperperiod(groups)
    sets = {g.name: set(occupied(g, phases[g.name], horizon)) for g in groups}
    out = {}
    for i, a in enumerate(groups):
        for b in groups[i + 1 :]:
            n = len(sets[a.name] & sets[b.name])
            if n:
                out[(a.name, b.name)] = n
    return out


def unavoidable(groups: Sequence[RateGroup]) -> dict[tuple[str, str], int]:
    """Per pair of groups, the fewest ticks of one hyperperiod they share at any relative phase (pairs that can
    avoid each other are left out)."""
    horizon = hyperperiod(groups)
    out = {}
    for i, a in enumerate(groups):
        sa = set(occupied(a, 0, horizon))
        for b in groups[i + 1 :]:
            least = min(len(sa & set(occupied(b, p, horizon))) for p in range(b.divisor))
            if least:
                out[(a.name, b.name)] = least
    return out


def describe(groups: Sequence[RateGroup], phases: dict[str, int]) -> str:
    """One line: each group's divisor, span and phase, and the collisions per hyperperiod."""
    parts = [f"{g.name} 1/{g.divisor}" + (f"×{g.span}" if g.span > 1 else "") + f"@{phases[g.name]}" for g in groups]
    hit = collisions(groups, phases)
    clash = ", ".join(f"{a}+{b} {n}" for (a, b), n in hit.items()) or "none"
    return f"rate groups {' '.join(parts)}; collisions per {hyperperiod(groups)} ticks: {clash}"
