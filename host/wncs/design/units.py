"""Speed units: rps is the unit inside wncs; rpm and rad/s are converted at the edges.

One table for every place a speed unit is read (``identify --output-units``,
``plant.json``'s ``units.output``, ``wncs.toml``'s ``plant.output_units``,
``margins --plant``): never guessed silently, never converted twice.
"""

from __future__ import annotations

import math

from wncs.errors import WncsError

__all__ = ["SPEED_UNITS", "per_rps", "to_rps"]

#: unit -> how many of it make one revolution per second.
SPEED_UNITS = {"rps": 1.0, "rpm": 60.0, "rad/s": 2.0 * math.pi}


def per_rps(unit: str, where: str = "speed unit") -> float:
    """Units per rps (60 for rpm, 2 pi for rad/s); a one-line error names the accepted ones."""
    if unit not in SPEED_UNITS:
        raise WncsError(f"{where}: unknown speed unit {unit!r}; use one of {', '.join(SPEED_UNITS)}")
    return SPEED_UNITS[unit]


def to_rps(value: float, unit: str, where: str = "speed unit") -> float:
    """``value`` in ``unit`` expressed in rps."""
    return value / per_rps(unit, where)
