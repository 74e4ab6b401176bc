"""Invented motors that span the design range: the test worlds of the design's claims.

The thesis motor and six others, from 30 ms to 1 s, first and second order, with and without dead
time, 11 to 1000 encoder slots. The true-loop tests (tests/sim/test_true_loop.py), the network tests
(tests/sim/test_network_robust.py) and the README's table (bench/readme_tables.py) run them.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["CatalogMotor", "RANGE_MOTORS", "config_for"]


class CatalogMotor(NamedTuple):
    """``num/den`` (continuous, PWM counts -> rps), its dead time (s) and encoder slots per revolution."""

    num: tuple
    den: tuple
    dead_time: float
    slots: int
    what: str


RANGE_MOTORS = {
    "thesis": CatalogMotor((4.159,), (1.0, 3.888), 0.0, 20, "the thesis motor, tau 257 ms, 20 slots"),
    "tau150-dead40": CatalogMotor((0.4 / 0.15,), (1.0, 1 / 0.15), 0.04, 100, "tau 150 ms, 40 ms dead time, 100 slots"),
    "second-order-dead40": CatalogMotor((0.4 / (0.6 * 0.04),), (1.0, 1 / 0.6 + 1 / 0.04, 1 / (0.6 * 0.04)), 0.04, 60,
                                        "600 and 40 ms, 40 ms dead time, 60 slots"),
    "tau40-11slots": CatalogMotor((1.07 / 0.04,), (1.0, 25.0), 0.0, 11, "tau 40 ms, 11 slots"),
    "tau80-dead25": CatalogMotor((0.6 / 0.08,), (1.0, 12.5), 0.025, 48, "tau 80 ms, 25 ms dead time, 48 slots"),
    "tau30-500slots": CatalogMotor((0.3 / 0.03,), (1.0, 1 / 0.03), 0.0, 500, "tau 30 ms, 500 slots"),
    "tau1s-1000slots": CatalogMotor((0.3,), (1.0, 1.0), 0.01, 1000, "tau 1 s, 10 ms dead time, 1000 slots"),
}


def config_for(motor: CatalogMotor, cfg: dict) -> dict:
    """``cfg`` (a :func:`wncs.design.config.load_config` result) with the motor as its plant and encoder."""
    cfg["plant"].update(num=list(motor.num), den=list(motor.den), input_delay=motor.dead_time)
    cfg["sensor"]["slots"] = motor.slots
    return cfg
