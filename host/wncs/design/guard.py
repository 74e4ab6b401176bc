"""The motor interlock's limits: when a motor node must stop the motor on its own sensor's word.

A motor node (plant, wired) drives the PWM from a duty and reads the encoder. The link's faults
are the failsafe's (``link.failsafe_s``); the motor's own are the interlock's (C ``wncs_guard``,
MicroPython ``wncs_guard``), which latches a fault (:class:`wncs.registry.MotorFault`) and holds
the PWM at 0 until the node is reset:

* **stall**: the duty in use has been at least :attr:`Guard.duty_min` for :attr:`Guard.still_s`
  without one encoder edge. A cut encoder wire, an encoder stuck high or stuck low and a blocked
  rotor all look so: the controller sees no speed and winds the duty up, forever.
* **overspeed**: more than :attr:`Guard.over_counts` counts in each of :attr:`Guard.over_samples`
  samples in a row, far above what the motor can do at full duty: noise on the encoder line.

The limits come from the identified model ``P(s) e^{-theta s}`` (rps per model PWM count) and the
encoder, not from the thesis's motor:

* ``t_first(d)``: the model's time, from rest at duty ``d``, to turn one slot pitch (the angle
  ``int_0^t y dt`` of the step response reaches ``1/slots``; the dead time included). At any duty
  ``>= d`` a turning motor gives its next edge sooner than that: from rest it is the worst case,
  and in steady state at ``K d`` the edges come every ``1/(K d slots)`` < ``t_first(d)``.
* ``still_s = TIME_MARGIN x t_first(duty_min)``, rounded up to samples. The margin covers a model
  gain 4x too high in the acceleration phase (the angle grows as ``t^2``) or a friction dead zone
  of half ``duty_min``.
* ``duty_min``: the smallest duty of at least :data:`MIN_DUTY_FRACTION` of full scale (below it a
  real motor may stand still in its static friction) for which a stall trips within
  :data:`STOP_BUDGET_S` of the fault: ``still_s + 2 Ts`` (the fault can fall just after a sample's
  first edge, and the trip is seen at a sample tick).
* ``top_rps``: the model's steady speed at full duty; ``over_counts = floor(OVERSPEED_FACTOR x
  top_rps x slots x Ts) + 2`` (2 counts of quantisation and edge jitter).
* ``edge_min_s``: the boards' encoder glitch filter (an edge closer than this to the last one
  counted is rejected and counted as a glitch): half the edge interval at ``top_rps``, so the
  motor's own edges always pass and a noise burst counts at most twice the top speed, which the
  overspeed check then sees.

A design cannot switch the interlock off: the generator derives these limits itself from the
design's model (it never reads them from a shared file), and the firmware's ranges forbid 0.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from wncs.errors import WncsError
from wncs.registry import MODEL_FULL_SCALE

__all__ = [
    "STOP_BUDGET_S",
    "TIME_MARGIN",
    "MIN_DUTY_FRACTION",
    "OVERSPEED_FACTOR",
    "OVERSPEED_SAMPLES",
    "Guard",
    "first_edge_time",
    "derive_guard",
    "guard_of_design",
]

#: A sensor fault stops the motor within this (s) wherever the encoder and the model allow it.
STOP_BUDGET_S = 0.5
#: still_s over the model's time to the first edge at duty_min.
TIME_MARGIN = 2.0
#: The lowest duty_min, a fraction of full scale: below it a motor may stand in its static friction.
MIN_DUTY_FRACTION = 0.10
#: Counts per sample above this factor of the top speed's are not the motor's.
OVERSPEED_FACTOR = 1.5
#: Samples in a row over the overspeed limit that latch the fault (one noisy sample does not).
OVERSPEED_SAMPLES = 3


@dataclass(frozen=True)
class Guard:
    """The interlock's limits of one design (engineering units; see the module docstring).

    Attributes
    ----------
    duty_min : float
        Duty (model PWM counts, 0..255) at or above which the motor must turn.
    still_s : float
        Seconds at duty_min or more without an edge that latch a stall (whole samples).
    over_counts : int
        Counts per sample above which a sample is an overspeed sample.
    over_samples : int
        Overspeed samples in a row that latch the fault.
    edge_min_s : float
        The encoder glitch filter's shortest edge interval.
    top_rps : float
        The model's steady speed at full duty.
    stop_s : float
        The longest time from a stall to PWM 0: ``still_s + 2 Ts``.
    slowest_rps : float
        The slowest non-zero speed the design's setpoints ask for.
    slowest_duty : float
        The model's steady duty at slowest_rps: at or above duty_min, a stall at any speed the design
        asks for trips within stop_s; below it, only once the controller has wound the duty up.
    ts : float
        The sampling period.
    """

    duty_min: float
    still_s: float
    over_counts: int
    over_samples: int
    edge_min_s: float
    top_rps: float
    stop_s: float
    slowest_rps: float
    slowest_duty: float
    ts: float

    @property
    def within_budget(self) -> bool:
        """Whether a stall stops the motor within :data:`STOP_BUDGET_S`."""
        return self.stop_s <= STOP_BUDGET_S + 1e-9

    @property
    def covers_slowest(self) -> bool:
        """Whether a stall at the slowest speed asked for trips without waiting for the controller's wind-up."""
        return self.slowest_duty >= self.duty_min

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        """One line for the design's report."""
        s = (f"motor interlock: stall if duty >= {self.duty_min:.1f}/{MODEL_FULL_SCALE} with no encoder edge for "
             f"{self.still_s * 1000:.0f} ms (PWM 0 within {self.stop_s * 1000:.0f} ms); overspeed if > "
             f"{self.over_counts} counts/sample for {self.over_samples} samples (top {self.top_rps:.4g} rps); "
             f"encoder edges closer than {self.edge_min_s * 1e6:.0f} us rejected")
        if not self.within_budget:
            s += (f"; NOTE: {self.stop_s * 1000:.0f} ms is above the {STOP_BUDGET_S * 1000:.0f} ms goal: the encoder "
                  "has too few slots for this motor's top speed (more slots shorten it)")
        if not self.covers_slowest:
            s += (f"; below {self.duty_min:.1f} counts (the slowest setpoint, {self.slowest_rps:.4g} rps, needs "
                  f"{self.slowest_duty:.1f}) a stall trips once the PI has wound the duty up")
        return s


def _angle_response(num, den, theta: float, t_end: float, dt: float):
    """Times and the angle (revolutions) of the model's response to a unit duty from rest.

    The ZOH model of ``P(s)/s`` at ``dt`` is exact for a step, so its difference equation
    (:func:`scipy.signal.lfilter`) gives the angle at every ``dt`` without a continuous solver."""
    import scipy.signal

    from wncs.design.discretize import c2d

    g = c2d([float(x) for x in num], np.polymul([float(x) for x in den], [1.0, 0.0]), dt)
    t = np.arange(0.0, t_end + dt / 2, dt)
    ang = scipy.signal.lfilter(g.num, g.den, np.ones(t.size))
    # the dead time shifts the response
    return t + theta, ang


def first_edge_time(num, den, theta: float, slots: int, duty: float, t_end: float = 20.0, response=None) -> float:
    """The model's time (s) from a step of ``duty`` at rest to one slot pitch of angle, the dead time included.

    ``inf`` if the model never turns that far within ``t_end``. ``response``: the ``(t, angle)`` of
    :func:`_angle_response` for a unit duty, computed once for many duties (the angle is linear in it).
    """
    if duty <= 0:
        return math.inf
    t, ang = response if response is not None else _angle_response(num, den, theta, t_end, 1e-3)
    target = 1.0 / slots / duty
    i = int(np.argmax(ang >= target))
    if ang[i] < target:
        return math.inf
    if i == 0:
        return float(t[0])
    # linear interpolation between the two samples around the crossing
    f = (target - ang[i - 1]) / (ang[i] - ang[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def derive_guard(num, den, theta: float, slots: int, ts: float, setpoints) -> Guard:
    """The interlock's limits for a motor ``P(s) = num/den`` (rps per model PWM count) with dead time ``theta``.

    Parameters
    ----------
    num, den : sequence of float
        The continuous model (design ``plant``).
    theta : float
        Its dead time (s).
    slots : int
        Encoder slots per revolution.
    ts : float
        Sampling period (s).
    setpoints : iterable of float
        The speeds the design asks for (rps); the slowest non-zero one is reported against duty_min.

    Raises
    ------
    WncsError
        A model whose steady speed is not positive (the interlock needs a motor that turns forward).
    """
    den = [float(x) for x in den]
    num = [float(x) for x in num]
    if not den or abs(den[-1]) < 1e-15:
        raise WncsError("the plant model has a pole at s = 0; the motor interlock needs a finite steady speed")
    k = num[-1] / den[-1]
    if not (math.isfinite(k) and k > 0):
        raise WncsError(f"the plant model's steady gain is {k:.4g} rps per PWM count; the motor interlock needs a "
                        "motor that turns forward (gain > 0): check the identification data's sign")
    top = k * MODEL_FULL_SCALE
    n_ts = lambda s: math.ceil(s / ts - 1e-9)  # noqa: E731
    resp = _angle_response(num, den, theta, 20.0, 1e-3)

    def still_of(d):
        return n_ts(TIME_MARGIN * first_edge_time(num, den, theta, slots, d, response=resp)) * ts

    lo = MIN_DUTY_FRACTION * MODEL_FULL_SCALE
    budget = STOP_BUDGET_S - 2 * ts
    d = lo
    if still_of(lo) > budget:
        # the smallest duty that trips within the budget, by bisection (still_of falls as the duty rises)
        hi = float(MODEL_FULL_SCALE)
        if still_of(hi) > budget:
            d = hi
        else:
            a, b = lo, hi
            for _ in range(40):
                m = 0.5 * (a + b)
                if still_of(m) > budget:
                    a = m
                else:
                    b = m
            d = math.ceil(b * 10) / 10  # tenths of a count: the report's resolution, never below the bound
    still = max(still_of(d), 2 * ts)
    sp = [float(r) for r in setpoints if float(r) > 0]
    slowest = min(sp) if sp else top
    over = int(math.floor(OVERSPEED_FACTOR * top * slots * ts)) + 2
    return Guard(duty_min=float(d), still_s=float(still), over_counts=over, over_samples=OVERSPEED_SAMPLES,
                 edge_min_s=0.5 / (top * slots), top_rps=float(top), stop_s=float(still + 2 * ts),
                 slowest_rps=float(slowest), slowest_duty=float(slowest / k), ts=float(ts))


def guard_of_design(d: dict) -> Guard:
    """:func:`derive_guard` of a design dict (``design.json``): its model, encoder, Ts and setpoints."""
    plant = d["plant"]
    sps = [r for _, r in d.get("setpoint", {}).get("profile", [])]
    pot = d.get("setpoint", {}).get("pot_full_rps")
    if pot:
        sps.append(0.1 * float(pot))  # a potentiometer or serial setpoint: 10 % of its full scale
    return derive_guard(plant["num"], plant["den"], float(plant.get("input_delay", 0.0) or 0.0),
                        int(d["sensor"]["slots"]), float(d["ts"]), sps)
