"""Faults of the motor's own sensor and shaft, injected into the emulated motor.

A fault is a spec ``KIND@START[-END][:RATE]`` (``SimConfig.motor_fault``, ``wncs simulate --motor-fault``),
from START to END (s; the end of the run without one: a wire mended, a rotor freed):

=================  ====================================================  =====================
kind               what the plant node's encoder input sees from START   the motor
=================  ====================================================  =====================
``cut``            no edge: the encoder wire is cut                      turns on
``stuck-high``     no edge: the encoder output stuck at 1                turns on
``stuck-low``      no edge: the encoder output stuck at 0                turns on
``stall``          no edge: the rotor is blocked                         speed 0
``emi``            the motor's edges plus noise edges at RATE per s      turns on
=================  ====================================================  =====================

The host emulator hands the node whole counts per sample, so ``emi`` counts the noise edges the
boards' glitch filter lets through: at most one per ``guard_edge_us`` (the filter rejects an edge
closer than that to the last one counted). Bounce and the edge-level filter run on simavr, which
raises every edge of the real firmware's encoder pin (:mod:`wncs.sim.simavr`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wncs.errors import WncsError

__all__ = ["KINDS", "SensorFault", "parse_fault", "FaultyMotor", "stop_time"]

#: kind -> what it is.
KINDS = {
    "cut": "the encoder wire is cut: no edge",
    "stuck-high": "the encoder output is stuck high: no edge",
    "stuck-low": "the encoder output is stuck low: no edge",
    "stall": "the rotor is blocked: speed 0, no edge",
    "emi": "noise edges at RATE per second on the encoder line, on top of the motor's",
}


@dataclass(frozen=True)
class SensorFault:
    """One fault: its kind, when it starts and ends (s; inf: never) and, for ``emi``, the noise edges per second."""

    kind: str
    start_s: float
    rate: float = 0.0
    end_s: float = math.inf

    @property
    def spec(self) -> str:
        end = f"-{self.end_s:g}" if math.isfinite(self.end_s) else ""
        return f"{self.kind}@{self.start_s:g}{end}" + (f":{self.rate:g}" if self.kind == "emi" else "")


def parse_fault(spec: str) -> SensorFault:
    """A :class:`SensorFault` from ``KIND@START[-END][:RATE]``; one line naming what is wrong otherwise."""
    s = str(spec).strip()
    kind, at, rest = s.partition("@")
    if kind not in KINDS or not at:
        raise WncsError(f"motor fault {spec!r}: write KIND@START_S[-END_S][:RATE], KIND one of {', '.join(KINDS)} "
                        "(e.g. cut@2, cut@2-4 or emi@2:20000)")
    when, _, rate = rest.partition(":")
    start, dash, end = when.partition("-")
    try:
        t = float(start)
        e = float(end) if dash else math.inf
        r = float(rate) if rate else 0.0
    except ValueError:
        raise WncsError(f"motor fault {spec!r}: START_S, END_S and RATE must be numbers (e.g. cut@2-4)") from None
    if not (math.isfinite(t) and t >= 0):
        raise WncsError(f"motor fault {spec!r}: START_S must be a time >= 0 s")
    if not e > t:
        raise WncsError(f"motor fault {spec!r}: END_S must come after START_S")
    if kind == "emi":
        if not (math.isfinite(r) and 0 < r <= 1e7):
            raise WncsError(f"motor fault {spec!r}: emi needs RATE, noise edges per second in (0, 1e7]")
    elif rate:
        raise WncsError(f"motor fault {spec!r}: only emi takes a RATE")
    return SensorFault(kind, t, r, e)


class FaultyMotor:
    """A motor (:class:`wncs.sim.motor.Motor` or its dead-time wrapper) with a :class:`SensorFault`.

    ``edge_min_s`` is the boards' glitch filter (the design's ``guard_edge_us``); ``seed`` draws the
    noise edges.
    """

    def __init__(self, motor, fault: SensorFault, edge_min_s: float, seed: int = 0):
        self._m = motor
        self.fault = fault
        self._t = 0.0
        self._edge_min = float(edge_min_s)
        self._rng = np.random.default_rng(seed)
        self._last_read = 0.0

    @property
    def active(self) -> bool:
        return self.fault.start_s <= self._t < self.fault.end_s

    def advance(self, dt: float) -> None:
        self._m.advance(dt)
        self._t += dt
        if self.fault.kind == "stall" and self.active:
            self._m.block()

    def read_encoder(self) -> int:
        n = self._m.read_encoder()
        t0, self._last_read = self._last_read, self._t
        if not self.active:
            return n
        kind = self.fault.kind
        start = self.fault.start_s
        before = (start - t0) / (self._t - t0) if self._t > t0 and t0 < start else 0.0  # the sample's part before the fault
        if kind == "emi":
            dt = self._t - max(t0, self.fault.start_s)
            noise = int(self._rng.poisson(self.fault.rate * dt)) if dt > 0 else 0
            cap = int((self._t - t0) / self._edge_min) if self._edge_min > 0 else n + noise
            return min(n + noise, max(cap, n))
        return int(n * before)  # the edges before the fault were counted; none after it

    def __getattr__(self, name):
        return getattr(self._m, name)


def stop_time(pwm_writes, start_s: float, until_s: float = math.inf) -> float:
    """Seconds from ``start_s`` to the PWM write of 0 after which the plant wrote no other duty before ``until_s``.

    ``pwm_writes``: ``(t_s, duty_q12)`` of every PWM write, in time order; ``until_s``: the end of the window
    (a reset of the node). ``inf`` if the motor is still driven at the window's end.
    """
    w = [(t, q) for t, q in pwm_writes if t < until_s]
    last_nonzero = max((t for t, q in w if q != 0), default=None)
    zero_after = [t for t, q in w if q == 0 and t >= start_s and (last_nonzero is None or t > last_nonzero)]
    if not zero_after or w[-1][1] != 0:
        return math.inf
    return max(0.0, zero_after[0] - start_s)
