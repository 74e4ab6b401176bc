"""Whether the Smith predictor's delay model holds over the round trips the link really has.

The predictor (thesis 4.7, fig. 4.17) feeds back ``G u + y - G D_tau u``: its model ``G`` undelayed,
plus the measurement, minus the model delayed by the delay model ``D_tau`` at the estimated round
trip ``tau``. With the plant equal to its model the loop is the delay-free one, ``T = C G / (1 + C G)``,
perturbed by ``G (e^{-s tau} - D_tau)``: the small-gain theorem gives robust stability when::

    E = max_{w, tau}  |T(e^{j w Ts})| |e^{-j w tau} - D_tau(e^{j w Ts})|  <  1

over the round trips ``tau`` of ``delay.rtt_range_s``. The exact model (a ring of past samples,
linearly interpolated) has ``E`` near 0 at every ``tau``; a rational model of Table 4.2 is exact
only while ``w tau`` is small, so on the relay's 400 ms it fails for a fast motor whose crossover
is tens of rad/s: a 40 ms motor's adaptive DFR predictor runs at 4.1-5.6 times the IAE bound on
the relay, the exact one at 1.06-1.08 (tests/sim/test_network_robust.py).
"""

from __future__ import annotations

import math

import numpy as np

from wncs.design import delay as delay_mod
from wncs.design.discretize import DiscreteTF
from wncs.design.pi import PIGains

__all__ = ["delay_model_error", "robustness"]

#: Frequencies (per decade of w Ts up to Nyquist) and round trips sampled for the maximum.
_W_POINTS = 400
_TAU_POINTS = 41


def delay_model_error(model: str, tau: float, ts: float, w) -> np.ndarray:
    """``|e^{-j w tau} - D_tau(e^{j w Ts})|`` of a delay model (:func:`wncs.design.delay.discrete`)."""
    num, den = delay_mod.discrete(model, tau, ts)
    w = np.asarray(w, float)
    return np.abs(np.exp(-1j * w * tau) - DiscreteTF(num, den, ts)(np.exp(1j * w * ts)))


def robustness(model: str, gz: DiscreteTF, gains: PIGains, rtt_range) -> tuple[float, float, float]:
    """``(E, tau, w)``: the small-gain figure of the module docstring and where it peaks.

    Parameters
    ----------
    model : DelayModel or str
        The predictor's delay model.
    gz : DiscreteTF
        The predictor's plant model (``plant_discrete``).
    gains : PIGains
    rtt_range : (float, float)
        The round trips (s) the predictor must hold over.
    """
    ts = gains.ts
    nyq = math.pi / ts
    w = np.logspace(math.log10(nyq) - 4, math.log10(nyq), _W_POINTS)
    z = np.exp(1j * w * ts)
    lg = gains.tf()(z) * gz(z)
    t = np.abs(lg / (1.0 + lg))
    lo, hi = float(rtt_range[0]), float(rtt_range[1])
    taus = np.linspace(lo, hi, _TAU_POINTS) if hi > lo else np.array([lo])
    best = (0.0, lo, float(w[0]))
    for tau in taus:
        e = t * delay_model_error(model, float(tau), ts, w)
        i = int(np.argmax(e))
        if e[i] > best[0]:
            best = (float(e[i]), float(tau), float(w[i]))
    return best
