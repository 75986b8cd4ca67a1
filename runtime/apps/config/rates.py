"""Task rates against the loop's base rate: the one rule a rig file and a daemon both apply.

What must hold: a task runs every ``base_hz / rate_hz`` ticks, so that ratio must be an integer ≥ 1
(``config check`` refuses a rig file whose rates break it, and :func:`~..daemons.common.every` refuses it at start
with the same message).
"""

from __future__ import annotations

import math


def rate_problem(base_hz: float, rate_hz: float) -> str | None:
    """Why ``rate_hz`` cannot run on a ``base_hz`` loop (naming the rates to use instead), or ``None``."""
    if rate_hz > 0:
        d = base_hz / rate_hz
        if math.isfinite(d) and abs(d - round(d)) <= 1e-9 and round(d) >= 1:
            return None
    divisors = [base_hz / k for k in range(1, 51) if abs(base_hz / k - round(base_hz / k)) < 1e-9][:12]
    return (
        f"{rate_hz:g} Hz does not divide the loop rate {base_hz:g} Hz by an integer; "
        f"use one of {', '.join(f'{x:g}' for x in divisors)}"
    )
