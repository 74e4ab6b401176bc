"""The default PI design: a phase-margin target at a crossover chosen from the plant and Ts.

In the spirit of MATLAB ``pidtune`` (which the thesis used, 2.6.3.1): the user
states the robustness (a phase margin, default 60 deg) and the tool picks the
speed. The gains for a (phase margin, crossover) pair are the closed form of
:func:`wncs.design.pi.design_tuner` on the exact ZOH model of the plant with
its dead time (:func:`wncs.design.discretize.c2d`); this module chooses the
crossover ``w_c``:

1. ``w_c = 2 / tau_slow``, twice the open-loop bandwidth (``tau_slow`` the
   slowest plant time constant). For the thesis motor it is 7.77 rad/s, close
   to the 7.48 rad/s of the thesis's own tuned gains.
2. ``w_c`` is kept below the upper end of the interval in which the closed
   form gives positive gains (:func:`wncs.design.pi.tuner_crossover_range`),
   which falls with the plant's phase lag (second order, dead time). If that
   end is below the open-loop pole, the phase margin is lowered in 1 deg steps
   down to :data:`MIN_PHASE_MARGIN_DEG` (a PI adds no phase lead, so margin is
   the only thing to trade for speed), and the design says so.
3. The loop must stay stable with the link's round trip: if the exact sampled
   delay margin (:func:`wncs.design.stability.sampled_delay_margin`) is below
   ``min_delay_margin_s`` (default 1.25 x ``delay.tau``, the p2p round trip),
   ``w_c`` is lowered until it is met (:func:`scipy.optimize.brentq`; the
   delay margin ~ PM / w_c falls with ``w_c``).

The crossover is therefore never slower than needed: it is slower than the
open-loop pole ``1 / tau_slow`` only when the delay requirement forces it, and
the design then says so (``notes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.optimize

from wncs.design.discretize import DiscreteTF
from wncs.design.pi import PIGains, TunerDesign, design_tuner, tuner_crossover_range
from wncs.design.stability import SENSORS, sampled_delay_margin
from wncs.errors import WncsError

__all__ = ["TunedPI", "slowest_time_constant", "tune_pi", "DEFAULT_BANDWIDTH_RATIO", "MIN_PHASE_MARGIN_DEG"]

#: ``w_c = DEFAULT_BANDWIDTH_RATIO / tau_slow`` before the limits of rules 2 and 3.
DEFAULT_BANDWIDTH_RATIO = 2.0
#: Rule 2 may lower the phase margin to this (1 deg steps) to keep ``w_c >= 1 / tau_slow``.
MIN_PHASE_MARGIN_DEG = 50.0


@dataclass(frozen=True)
class TunedPI:
    """Result of :func:`tune_pi`.

    Attributes
    ----------
    design : TunerDesign
        Gains and the linear-loop analysis at the chosen crossover.
    crossover_rule : str
        How ``w_c`` was chosen.
    delay_margin_s : float
        Exact sampled-data delay margin beyond the plant's dead time, s.
    open_loop_pole_rad_s : float
        ``1 / tau_slow``.
    notes : list of str
        Targets that could not be met, one line each.
    """

    design: TunerDesign
    crossover_rule: str
    delay_margin_s: float
    open_loop_pole_rad_s: float
    notes: list = field(default_factory=list)

    @property
    def gains(self) -> PIGains:
        return self.design.gains


def slowest_time_constant(num, den) -> float:
    """``-1 / Re(p)`` of the slowest pole of ``num/den`` (s); raises for an unstable or pole-free plant."""
    poles = np.roots(np.trim_zeros(np.asarray(den, float), "f"))
    if poles.size == 0:
        raise WncsError("the plant has no poles (a pure gain); give controller.crossover_rad_s explicitly")
    if np.any(poles.real >= 0):
        raise WncsError("the plant has a pole at or right of s = 0 (not open-loop stable); wncs designs for stable plants")
    return float(1.0 / np.min(-poles.real))


def tune_pi(num, den, gz: DiscreteTF, ts: float, phase_margin_deg: float = 60.0,
            crossover_rad_s: float | None = None, input_delay: float = 0.0,
            min_delay_margin_s: float = 0.0, sensor: str = SENSORS[0]) -> TunedPI:
    """PI gains for a phase margin, at a crossover chosen from the plant, Ts and the link (module docstring).

    Parameters
    ----------
    num, den : sequence of float
        Continuous plant ``G(s)`` (PWM counts -> rps), without the dead time.
    gz : DiscreteTF
        Its exact ZOH model with the dead time as the controller measures it
        (:func:`wncs.design.discretize.c2d` with ``sensor``).
    ts : float
        Sampling time, s.
    phase_margin_deg : float
        Target phase margin, deg.
    crossover_rad_s : float or None
        A given crossover (rule ``given``); None chooses it.
    input_delay : float
        The plant's dead time, s.
    min_delay_margin_s : float
        Delay margin (beyond the dead time) the chosen crossover must keep, s.
    sensor : {"sample", "average"}
        What the controller measures (:data:`wncs.design.stability.SENSORS`; ``gz`` must be that model).
    """
    plant_c = control.tf(list(num), list(den))
    tau = slowest_time_constant(num, den)
    w_pole = 1.0 / tau

    def dm(g: PIGains) -> float:
        return sampled_delay_margin(plant_c, g.tf(), ts, dead_time=input_delay, xtol=1e-6, sensor=sensor)

    notes = []
    if crossover_rad_s is not None:
        td = design_tuner(gz, ts, phase_margin_deg, crossover_rad_s)
        m = dm(td.gains)
        if m < min_delay_margin_s:
            notes.append(f"delay margin {m * 1000:.0f} ms is below the {min_delay_margin_s * 1000:.0f} ms asked; "
                         "lower controller.crossover_rad_s")
        return TunedPI(td, "given", m, w_pole, notes)
    pm_asked = phase_margin_deg
    while True:
        w_lo, w_hi = tuner_crossover_range(gz, ts, phase_margin_deg)
        # stay a little inside the feasible interval: at its ends one gain is 0
        lo, hi = w_lo + 0.02 * (w_hi - w_lo), w_hi - 0.02 * (w_hi - w_lo)
        if hi >= w_pole or phase_margin_deg - 1.0 < min(MIN_PHASE_MARGIN_DEG, pm_asked):
            break
        phase_margin_deg -= 1.0  # a PI adds no phase lead: trade margin for the speed of the open-loop pole
    if phase_margin_deg != pm_asked:
        notes.append(f"phase margin lowered from {pm_asked:g} to {phase_margin_deg:g} deg so that the crossover is "
                     f"no slower than the open-loop pole {w_pole:.3g} rad/s (the plant's phase lag)")
    w = min(max(DEFAULT_BANDWIDTH_RATIO * w_pole, lo), hi)
    rule = f"{DEFAULT_BANDWIDTH_RATIO:g}/tau_slow" if w == DEFAULT_BANDWIDTH_RATIO * w_pole else "positive-gain limit"
    td = design_tuner(gz, ts, phase_margin_deg, w)
    m = dm(td.gains)
    if m < min_delay_margin_s:
        def f(x):
            return dm(design_tuner(gz, ts, phase_margin_deg, x).gains) - min_delay_margin_s

        if f(lo) < 0:
            w = lo
            notes.append(f"no crossover keeps a delay margin of {min_delay_margin_s * 1000:.0f} ms at "
                         f"{phase_margin_deg:g} deg phase margin; the slowest ({lo:.3g} rad/s) is used")
        else:
            w = scipy.optimize.brentq(f, lo, w, xtol=1e-3 * w)
        rule = f"delay margin >= {min_delay_margin_s * 1000:.0f} ms"
        td = design_tuner(gz, ts, phase_margin_deg, w)
        m = dm(td.gains)
    if td.crossover_rad_s < w_pole * (1 - 1e-6):
        notes.append(f"crossover {td.crossover_rad_s:.3g} rad/s is slower than the open-loop pole "
                     f"{w_pole:.3g} rad/s (limited by: {rule})")
    if not math.isfinite(td.phase_margin_deg):
        raise WncsError("the tuned loop has no gain crossover; give controller.crossover_rad_s")
    return TunedPI(td, rule, m, w_pole, notes)
