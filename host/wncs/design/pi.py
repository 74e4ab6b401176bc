"""Discrete PI controller: gains, the position algorithm, and two designs (thesis 2.6.2-2.7).

Conventions (docs/formats.md, "Units"): ``kp`` in PWM counts per rps, ``ki``
the *continuous* integral gain (1/s), ``ki_ts = ki * Ts`` the per-sample gain
of eq. 2.70. The controller is the parallel form with a backward-Euler
(right-hand rectangle) integrator, eq. 2.55/2.58::

    Gc(z) = kp + ki_ts / (1 - z^-1) = K (z - kp/K) / (z - 1),   K = kp + ki_ts   (eq. 2.56-2.57)

Thesis disagreements (tests in ``tests/design/test_pi.py``):

* one symbol ``K_I`` for two quantities: eq. 2.54/2.55/2.66 use the per-sample
  gain (root locus "Ki = 9.13" is ``ki_ts``), eq. 2.68-2.70 the continuous one
  (tuner "Ki = 7.44" 1/s, multiplied by Ts = 0.1488 per sample).
* eq. 2.60 prints ``exp(-sqrt(2 pi zeta/(1 - zeta^2)) wd/ws)``; the 0.177 it
  reports comes from the correct ``exp(-2 pi zeta/sqrt(1 - zeta^2) wd/ws)``
  (the printed formula gives 0.490).
* the angle deficiency ``-173.5 - 173 + 180 = -166.5`` deg uses rounded-off
  angles; from P = 0.177/36 deg the poles at 1 and 0.92 are at 173.08 and
  172.38 deg, so the zero must contribute 165.46 deg, which is what puts it
  at 0.54 (166.5 deg would put it at 0.576).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.optimize

from wncs.design.discretize import DiscreteTF, as_discrete
from wncs.design.metrics import StepMetrics, step_metrics
from wncs.errors import WncsError
from wncs.registry import AntiWindup

__all__ = [
    "PIGains",
    "IdealPI",
    "PIController",
    "Margins",
    "LoopAnalysis",
    "RootLocusDesign",
    "TunerDesign",
    "round_half_away_from_zero",
    "loop_margins",
    "closed_loop",
    "analyse_gains",
    "dominant_pole",
    "design_root_locus",
    "design_tuner",
    "tuner_crossover_range",
    "plant_time_constant",
]

def _finite(v, what: str, lo: float | None = None, lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise WncsError(f"{what} must be a finite number (got {v!r})")
    v = float(v)
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise WncsError(f"{what} must be {'>' if lo_open else '>='} {lo} (got {v!r})")
    return v


# --------------------------------------------------------------------------- gains


@dataclass(frozen=True)
class PIGains:
    """Parallel discrete PI gains (thesis eq. 2.55/2.58, 2.70).

    Parameters
    ----------
    kp : float
        Proportional gain, PWM counts per rps (>= 0).
    ki : float
        Continuous integral gain, 1/s (>= 0); the per-sample gain is ``ki_ts``.
    ts : float
        Sampling time, s.
    """

    kp: float
    ki: float
    ts: float

    def __post_init__(self):
        object.__setattr__(self, "kp", _finite(self.kp, "kp", 0.0))
        object.__setattr__(self, "ki", _finite(self.ki, "ki", 0.0))
        object.__setattr__(self, "ts", _finite(self.ts, "ts", 0.0, lo_open=True))
        if self.kp == 0 and self.ki == 0:
            raise WncsError("kp and ki are both 0; give at least one positive gain")

    @classmethod
    def from_ki_ts(cls, kp: float, ki_ts: float, ts: float) -> "PIGains":
        """Gains from the per-sample integral gain of eq. 2.55/2.66 (``ki = ki_ts / ts``)."""
        ts = _finite(ts, "ts", 0.0, lo_open=True)
        return cls(kp, _finite(ki_ts, "ki_ts", 0.0) / ts, ts)

    @property
    def ki_ts(self) -> float:
        """Per-sample integral gain ``ki * ts`` (thesis eq. 2.70: 7.44 * 0.02 = 0.1488)."""
        return self.ki * self.ts

    @property
    def K(self) -> float:
        """``K = kp + ki_ts``, the root-locus gain of eq. 2.57."""
        return self.kp + self.ki_ts

    @property
    def zero(self) -> float:
        """The controller zero ``kp / (kp + ki_ts)`` (eq. 2.56-2.57)."""
        return self.kp / self.K

    def tf(self) -> control.TransferFunction:
        """``Gc(z) = kp + ki_ts/(1 - z^-1) = (K z - kp)/(z - 1)`` with ``dt = ts`` (eq. 2.55-2.57)."""
        return control.tf([self.K, -self.kp], [1.0, -1.0], self.ts)

    def to_ideal(self) -> "IdealPI":
        """The ideal (trapezoidal) form with the same ``Gc(z)``, inverting eq. 2.54.

        ``KI = Kc T/Ti`` and ``Kp = Kc - KI/2`` give ``Kc = kp + ki_ts/2`` and
        ``Ti = Kc T / ki_ts``.
        """
        if self.ki == 0:
            raise WncsError("a P-only controller (ki = 0) has no ideal-form integral time Ti")
        kc = self.kp + self.ki_ts / 2.0
        return IdealPI(kc, kc * self.ts / self.ki_ts, self.ts)

    def to_dict(self) -> dict:
        """``kp``, ``ki``, ``ki_ts`` for the ``controller`` block of ``design.json``."""
        return {"kp": self.kp, "ki": self.ki, "ki_ts": self.ki_ts}


@dataclass(frozen=True)
class IdealPI:
    """Ideal-form PI ``u = Kc (e + 1/Ti int e)`` with trapezoidal integration (thesis eq. 2.45-2.51).

    Parameters
    ----------
    kc : float
        Proportional gain ``Kc`` (> 0).
    ti : float
        Integral (reset) time ``Ti``, s (> 0).
    ts : float
        Sampling time ``T``, s.
    """

    kc: float
    ti: float
    ts: float

    def __post_init__(self):
        object.__setattr__(self, "kc", _finite(self.kc, "kc", 0.0, lo_open=True))
        object.__setattr__(self, "ti", _finite(self.ti, "ti", 0.0, lo_open=True))
        object.__setattr__(self, "ts", _finite(self.ts, "ts", 0.0, lo_open=True))

    def tf(self) -> control.TransferFunction:
        """``Kc [1 + T/(2 Ti) (1 + z^-1)/(1 - z^-1)]`` (eq. 2.51), with ``dt = ts``."""
        h = self.ts / (2.0 * self.ti)
        return control.tf([self.kc * (1.0 + h), self.kc * (h - 1.0)], [1.0, -1.0], self.ts)

    def to_parallel(self) -> PIGains:
        """Eq. 2.54: ``Kp = Kc - Kc T/(2 Ti)``, per-sample ``KI = Kc T/Ti``.

        Raises :class:`WncsError` if ``Ti < T/2`` (the parallel ``Kp`` would be negative).
        """
        kp = self.kc - self.kc * self.ts / (2.0 * self.ti)
        if kp < 0:
            raise WncsError(f"Ti = {self.ti} s is below Ts/2 = {self.ts / 2} s, which makes Kp negative; increase Ti")
        return PIGains.from_ki_ts(kp, self.kc * self.ts / self.ti, self.ts)


# --------------------------------------------------------------------------- the position algorithm


def round_half_away_from_zero(x: float) -> float:
    """Round to the nearest integer, halves away from zero (C ``lround``), as docs/formats.md fixes."""
    return math.copysign(math.floor(abs(x) + 0.5), x)


class PIController:
    """The PI position algorithm of docs/formats.md (thesis eq. 2.70, section 2.7 steps 1-9).

    This is the floating-point reference that the fixed-point C controller is
    compared with, so :meth:`step` is a literal transcription of the
    contract. The integral is kept as its contribution ``I`` (PWM counts) to
    the output, ``I = ki_ts * integral_sum`` of the thesis.

    Parameters
    ----------
    gains : PIGains
    u_min, u_max : float
        Actuator limits, PWM counts (``u_min < u_max``; infinite limits are
        allowed for a linear reference loop).
    anti_windup : AntiWindup or str
        One of :class:`wncs.registry.AntiWindup`:
        ``thesis``: step 8 (on saturation high, ``I = integral_threshold``)
        plus its mirror at ``u_min`` (not in the thesis); ``clamp``:
        conditional integration; ``backcalc``: back-calculation with
        ``backcalc_gain`` per sample; ``none``: output clamp only.
    integral_threshold : float or None
        Value ``I`` is reset to on high saturation (mode ``thesis``), PWM
        counts; default ``u_max``. Note: the thesis resets the raw error sum,
        here it is the integral's output contribution (docs/formats.md).
    backcalc_gain : float
        Tracking gain of mode ``backcalc`` (>= 0).
    """

    def __init__(
        self,
        gains: PIGains,
        u_min: float,
        u_max: float,
        anti_windup: str = AntiWindup.THESIS,
        integral_threshold: float | None = None,
        backcalc_gain: float = 1.0,
    ):
        if not isinstance(gains, PIGains):
            raise WncsError("PIController needs PIGains(kp, ki, ts)")
        for name, v in (("u_min", u_min), ("u_max", u_max)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or math.isnan(v):
                raise WncsError(f"actuator limit {name} must be a number (got {v!r})")
        if not u_min < u_max:
            raise WncsError(f"actuator limits must satisfy u_min < u_max (got {u_min}, {u_max})")
        if anti_windup not in AntiWindup.values():
            raise WncsError(f"anti_windup must be one of {', '.join(AntiWindup)} (got {anti_windup!r})")
        anti_windup = AntiWindup(anti_windup)
        if integral_threshold is None:
            integral_threshold = u_max
        elif isinstance(integral_threshold, bool) or not isinstance(integral_threshold, (int, float, np.floating, np.integer)) or math.isnan(integral_threshold):
            raise WncsError(f"integral_threshold must be a number of PWM counts (got {integral_threshold!r})")
        self.gains = gains
        self.kp = gains.kp
        self.ki_ts = gains.ki_ts
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.anti_windup = anti_windup
        self.integral_threshold = float(integral_threshold)
        self.backcalc_gain = _finite(backcalc_gain, "backcalc_gain", 0.0)
        self.I = 0.0

    def reset(self, integral: float = 0.0) -> None:
        """Clear the integral (thesis step 2, ``integral_sum = 0``)."""
        self.I = float(integral)

    def _clamp(self, u: float) -> float:
        return min(max(u, self.u_min), self.u_max)

    def step(self, r: float, y: float) -> tuple[float, float]:
        """One sample: setpoint ``r`` and feedback ``y`` (rps) -> ``(u, duty)`` in PWM counts.

        ``u`` is the clamped float output, ``duty`` the rounded value sent to
        the PWM (an integer value held in a float; the thesis truncates).
        """
        e = r - y
        I_new = self.I + self.ki_ts * e
        u_raw = self.kp * e + I_new
        mode = self.anti_windup
        if mode is AntiWindup.NONE:
            self.I = I_new
            u = self._clamp(u_raw)
        elif mode is AntiWindup.THESIS:
            self.I = I_new
            if u_raw > self.u_max:
                u = self.u_max
                self.I = self.integral_threshold
            elif u_raw < self.u_min:
                u = self.u_min
                self.I = self.u_min
            else:
                u = u_raw
        elif mode is AntiWindup.CLAMP:
            if (u_raw > self.u_max and e > 0) or (u_raw < self.u_min and e < 0):
                u = self._clamp(self.kp * e + self.I)
            else:
                self.I = I_new
                u = self._clamp(u_raw)
        else:  # backcalc
            self.I = I_new + self.backcalc_gain * (self._clamp(u_raw) - u_raw)
            u = self._clamp(u_raw)
        duty = self._clamp(round_half_away_from_zero(u))
        return u, duty


# --------------------------------------------------------------------------- loop analysis


@dataclass(frozen=True)
class Margins:
    """Stability margins of the discrete loop ``L(z) = Gc(z) G(z)``.

    Attributes
    ----------
    phase_margin_deg, crossover_rad_s : float
        Smallest phase margin and the gain crossover where it occurs (nan if |L| never crosses 1).
    gain_margin, phase_crossover_rad_s : float
        Smallest gain margin (ratio, inf if the phase never crosses -180 deg) and where.
    gain_margin_db : float
    """

    phase_margin_deg: float
    crossover_rad_s: float
    gain_margin: float
    phase_crossover_rad_s: float

    @property
    def gain_margin_db(self) -> float:
        return 20.0 * math.log10(self.gain_margin) if self.gain_margin > 0 else -math.inf


def loop_margins(loop: control.TransferFunction) -> Margins:
    """Margins of a discrete open loop with :func:`control.stability_margins`.

    Two python-control 0.10.2 limitations are worked around (both visible on
    the thesis loop, ``tests/design/test_pi.py``): a spurious phase crossover at
    ``w = 0`` with gain margin ~1e-13 when the loop has the integrator pole at
    ``z = 1`` (python-control issue #784), and no phase crossover reported
    at the Nyquist frequency ``pi/Ts``, where ``L(-1)`` is real and a
    first-order ZOH loop reaches -180 deg. Crossovers at ``w = 0`` are dropped
    and the Nyquist point is added when ``L(-1)`` is real and negative.
    """
    ts = float(loop.dt)
    nyq = math.pi / ts
    with warnings.catch_warnings():
        # |L(1)| = inf at the integrator pole; the 'frd' fallback python-control announces is fine here
        warnings.filterwarnings("ignore", message="stability_margins: Falling back", category=UserWarning)
        warnings.filterwarnings("ignore", message="(divide by zero|invalid value) encountered", category=RuntimeWarning)
        warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")  # dead-time poles at 0
        gm, pm, _sm, wpc, wgc, _ws = control.stability_margins(loop, returnall=True)
    gm, pm, wpc, wgc = map(np.atleast_1d, (gm, pm, wpc, wgc))
    keep = np.isfinite(wpc) & (wpc > 1e-9 * nyq) & np.isfinite(gm)
    gms, wpcs = list(gm[keep]), list(wpc[keep])
    lm1 = complex(loop(-1.0))
    if math.isfinite(abs(lm1)) and abs(lm1.imag) <= 1e-9 * max(abs(lm1), 1e-300) and lm1.real < 0:
        if not any(abs(w - nyq) < 1e-6 * nyq for w in wpcs):
            gms.append(1.0 / abs(lm1))
            wpcs.append(nyq)
    if gms:
        i = int(np.argmin(np.abs(np.log(np.asarray(gms, float)))))
        gain_margin, w_pc = float(gms[i]), float(wpcs[i])
    else:
        gain_margin, w_pc = math.inf, math.nan
    ok = np.isfinite(pm) & np.isfinite(wgc) & (wgc > 0)
    if np.any(ok):
        j = int(np.argmin(np.where(ok, pm, np.inf)))
        phase_margin, w_gc = float(pm[j]), float(wgc[j])
    else:
        phase_margin, w_gc = math.inf, math.nan
    return Margins(phase_margin, w_gc, gain_margin, w_pc)


def closed_loop(plant_dz, gains: PIGains) -> control.TransferFunction:
    """The linear unity-feedback loop ``Gc G / (1 + Gc G)`` of eq. 2.37 (no saturation, no rounding)."""
    g = as_discrete(plant_dz, gains.ts)
    return control.feedback(gains.tf() * g.as_control(), 1)


@dataclass(frozen=True)
class LoopAnalysis:
    """Margins, closed-loop poles and unit-step metrics of a linear PI loop."""

    margins: Margins
    closed_loop_poles: np.ndarray
    step: StepMetrics


def _horizon(cl: control.TransferFunction, ts: float) -> int:
    """Samples for a step to settle: 10 slowest closed-loop time constants, at least 2 s, at most 5000 samples."""
    p = np.abs(control.poles(cl))
    pmax = float(np.max(p)) if p.size else 0.0
    if pmax >= 1.0:
        return int(math.ceil(2.0 / ts)) + 1
    tau = -ts / math.log(pmax) if pmax > 0 else ts
    return int(min(max(math.ceil(10 * tau / ts), math.ceil(2.0 / ts)), 5000)) + 1


def analyse_gains(plant_dz, gains: PIGains) -> LoopAnalysis:
    """Margins (:func:`loop_margins`) and linear unit-step metrics of ``gains`` on ``plant_dz``.

    The step response is :func:`control.forced_response` of the linear closed
    loop (no actuator limits); use :func:`wncs.design.metrics.simulate_loop` for the
    saturated, rounded loop.
    """
    g = as_discrete(plant_dz, gains.ts)
    L = gains.tf() * g.as_control()
    with warnings.catch_warnings():
        # a dead time's poles at z = 0 leave round-off coefficients scipy warns about; the poles are exact
        warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")
        cl = control.feedback(L, 1)
        n = _horizon(cl, gains.ts)
        t = np.arange(n) * gains.ts
        resp = control.forced_response(cl, t, np.ones(n))
        poles = control.poles(cl)
    return LoopAnalysis(loop_margins(L), poles, step_metrics(t, np.asarray(resp.outputs).ravel(), 1.0))


# --------------------------------------------------------------------------- root locus (2.6.3.2)


def dominant_pole(zeta: float, wd_ws: float) -> complex:
    """Closed-loop pole P from damping ``zeta`` and ``wd/ws`` (thesis eq. 2.60-2.62, corrected).

    ``z = exp(s Ts)`` with ``s = -zeta wn + j wd``, ``wd = wn sqrt(1 - zeta^2)``
    and ``ws Ts = 2 pi`` give ``|z| = exp(-2 pi zeta/sqrt(1 - zeta^2) wd/ws)``
    and ``angle z = 2 pi wd/ws``. (Eq. 2.60 as printed puts the square root
    around ``2 pi zeta/(1 - zeta^2)``, which gives 0.490, not its 0.177.)
    """
    zeta = _finite(zeta, "zeta", 0.0, lo_open=True)
    wd_ws = _finite(wd_ws, "wd_ws", 0.0, lo_open=True)
    if zeta >= 1:
        raise WncsError(f"zeta must be < 1 for a complex dominant pole (got {zeta}); choose 0 < zeta < 1")
    if wd_ws >= 0.5:
        raise WncsError(f"wd_ws must be < 0.5 (below the Nyquist frequency; got {wd_ws}); choose e.g. 0.1")
    mag = math.exp(-2.0 * math.pi * zeta / math.sqrt(1.0 - zeta**2) * wd_ws)
    return complex(mag * np.exp(1j * 2.0 * math.pi * wd_ws))


class _GainsView:
    """``kp``, ``ki`` (continuous, 1/s) and ``ki_ts`` (per sample, eq. 2.66/2.70) of a design's ``gains``."""

    @property
    def kp(self) -> float:
        return self.gains.kp

    @property
    def ki(self) -> float:
        return self.gains.ki

    @property
    def ki_ts(self) -> float:
        return self.gains.ki_ts


@dataclass(frozen=True)
class RootLocusDesign(_GainsView):
    """Result of :func:`design_root_locus`.

    Attributes
    ----------
    gains : PIGains
    pole : complex
        The dominant closed-loop pole P.
    K, zero : float
        ``K = kp + ki_ts`` and the PI zero ``kp/K``.
    pole_angles_deg : tuple of float
        Angle of the vector from each open-loop pole (PI pole at 1 first, then the plant's) to P.
    zero_angles_deg : tuple of float
        Same for the plant's finite zeros.
    zero_angle_deg : float
        Angle the PI zero must contribute (angle criterion).
    closed_loop_poles : ndarray
        Poles of the designed linear loop (contain P and its conjugate).
    pole_error : float
        ``min |closed_loop_poles - P|``.
    """

    gains: PIGains
    pole: complex
    K: float
    zero: float
    pole_angles_deg: tuple
    zero_angles_deg: tuple
    zero_angle_deg: float
    closed_loop_poles: np.ndarray
    pole_error: float



def design_root_locus(plant_dz, zeta: float, wd_ws: float, ts: float) -> RootLocusDesign:
    """Root-locus PI design placing a closed-loop pole at P (thesis eq. 2.59-2.66).

    1. P from ``zeta`` and ``wd/ws`` (:func:`dominant_pole`, eq. 2.60-2.62).
    2. Angle criterion ``angle[(P - z0)/(P - 1) G(P)] = -180 deg`` gives the
       angle the PI zero ``z0`` contributes, hence
       ``z0 = Re P - Im P / tan(angle)`` (eq. 2.63).
    3. Magnitude criterion ``K |(P - z0)/(P - 1) G(P)| = 1`` (eq. 2.64-2.65).
    4. ``kp = K z0``, ``ki_ts = K - kp`` (eq. 2.66; the thesis's "Ki" there
       is this per-sample gain).

    Parameters
    ----------
    plant_dz : DiscreteTF or discrete control system
    zeta : float
        Damping ratio of P, 0 < zeta < 1.
    wd_ws : float
        Damped frequency over sampling frequency, 0 < wd_ws < 0.5.
    ts : float
        Sampling time, s (must equal the plant's).

    Raises
    ------
    WncsError
        If no real zero in [0, 1] satisfies the angle criterion.
    """
    g = as_discrete(plant_dz, ts)
    P = dominant_pole(zeta, wd_ws)
    gp = complex(g(P))
    if not np.isfinite(gp) or gp == 0:
        raise WncsError("the dominant pole lands on a plant pole or zero; change zeta or wd_ws")
    # angle criterion: angle(P - z0) = -180 + angle(P - 1) - angle G(P)   (mod 360)
    theta = (math.degrees(-math.pi + np.angle(P - 1.0) - np.angle(gp))) % 360.0
    if not 0.0 < theta < 180.0:
        raise WncsError(
            f"no real PI zero can place a closed-loop pole at P = {P:.4f} (needed zero angle {theta:.1f} deg); "
            "change zeta or wd_ws"
        )
    z0 = P.real - P.imag / math.tan(math.radians(theta))
    K = 1.0 / abs((P - z0) / (P - 1.0) * gp)
    kp = K * z0
    ki_ts = K - kp
    if kp < 0 or ki_ts < 0:
        raise WncsError(
            f"the root-locus zero {z0:.4f} lies outside [0, 1] (kp = {kp:.4g}, ki_ts = {ki_ts:.4g}); "
            "change zeta or wd_ws"
        )
    gains = PIGains.from_ki_ts(kp, ki_ts, g.ts)
    cl = control.feedback(gains.tf() * g.as_control(), 1)
    clp = control.poles(cl)
    sysg = g.as_control()
    poles = [1.0 + 0j, *control.poles(sysg)]
    zeros = list(control.zeros(sysg))
    return RootLocusDesign(
        gains=gains,
        pole=P,
        K=K,
        zero=z0,
        pole_angles_deg=tuple(float(np.degrees(np.angle(P - p))) for p in poles),
        zero_angles_deg=tuple(float(np.degrees(np.angle(P - z))) for z in zeros),
        zero_angle_deg=theta,
        closed_loop_poles=clp,
        pole_error=float(np.min(np.abs(clp - P))),
    )


# --------------------------------------------------------------------------- frequency-domain tuner (2.6.3.1)


def _plant_phase(g: DiscreteTF, w: float) -> float:
    """Unwrapped phase (rad) of ``G(e^{jwTs})``, continuous from ``w -> 0+``."""
    nyq = math.pi / g.ts
    grid = np.linspace(1e-6 * nyq, w, 4001)
    return float(np.unwrap(np.angle(g(np.exp(1j * grid * g.ts))))[-1])


def _tuner_conditions(g: DiscreteTF, w: float, pm: float) -> tuple[float, float]:
    """``(a, b)`` with ``ki_ts > 0 <=> a < 0`` and ``kp > 0 <=> b > 0``.

    With ``psi = -pi + PM - phase G`` the phase ``C`` must have at the
    crossover, ``ki_ts = -2 |c| sin(psi) tan(wT/2)`` and
    ``kp = |c| cos(psi - wT/2) / cos(wT/2)``; ``a = sin(psi)``,
    ``b = cos(psi - wT/2)``.
    """
    psi = -math.pi + pm - _plant_phase(g, w)
    return math.sin(psi), math.cos(psi - w * g.ts / 2.0)


def tuner_crossover_range(plant_dz, ts: float, phase_margin_deg: float = 60.0) -> tuple[float, float]:
    """Crossover frequencies (rad/s) for which :func:`design_tuner` gives positive gains.

    Returns the (lowest, highest) ends of the first feasible interval, located
    on a frequency grid and refined with :func:`scipy.optimize.brentq` on the
    two conditions of :func:`_tuner_conditions`; raises :class:`WncsError` if
    there is none.
    """
    g = as_discrete(plant_dz, ts)
    pm = math.radians(_finite(phase_margin_deg, "phase_margin_deg", 0.0, lo_open=True))
    nyq = math.pi / g.ts
    ws = np.linspace(1e-4 * nyq, 0.999 * nyq, 2000)
    phase = np.unwrap(np.angle(g(np.exp(1j * ws * g.ts))))
    psi = -math.pi + pm - phase
    ab = np.column_stack([np.sin(psi), np.cos(psi - ws * g.ts / 2.0)])
    ok = (ab[:, 0] < 0) & (ab[:, 1] > 0)
    if not np.any(ok):
        raise WncsError(
            f"no crossover below the Nyquist frequency {nyq:.1f} rad/s gives positive PI gains with "
            f"{phase_margin_deg} deg phase margin; reduce the phase margin"
        )
    i0 = int(np.argmax(ok))
    i1 = i0 + int(np.argmax(~ok[i0:])) if not np.all(ok[i0:]) else len(ws)

    def edge(lo, hi, which):
        f = (lambda w: _tuner_conditions(g, w, pm)[which])
        return scipy.optimize.brentq(f, lo, hi, xtol=1e-10 * nyq)

    if i0 == 0:
        w_lo = float(ws[0])
    else:
        lo, hi = ws[i0 - 1], ws[i0]
        which = 1 if ab[i0 - 1, 1] <= 0 else 0
        w_lo = edge(lo, hi, which)
    if i1 >= len(ws):
        w_hi = float(ws[-1])
    else:
        lo, hi = ws[i1 - 1], ws[i1]
        which = 0 if ab[i1, 0] >= 0 else 1
        w_hi = edge(lo, hi, which)
    return w_lo, w_hi


@dataclass(frozen=True)
class TunerDesign(_GainsView):
    """Result of :func:`design_tuner`.

    Attributes
    ----------
    gains : PIGains
    kp, ki, ki_ts : float
    crossover_target_rad_s : float
        The crossover asked for (or the default rule's).
    crossover_rule : str
        How the target was chosen.
    phase_margin_deg, gain_margin, crossover_rad_s : float
        Achieved, measured with :func:`loop_margins` on the discrete loop.
    analysis : LoopAnalysis
        Including the linear closed-loop unit-step metrics.
    """

    gains: PIGains
    crossover_target_rad_s: float
    crossover_rule: str
    analysis: LoopAnalysis = field(repr=False)


    @property
    def phase_margin_deg(self) -> float:
        return self.analysis.margins.phase_margin_deg

    @property
    def gain_margin(self) -> float:
        return self.analysis.margins.gain_margin

    @property
    def crossover_rad_s(self) -> float:
        return self.analysis.margins.crossover_rad_s

    @property
    def step(self) -> StepMetrics:
        return self.analysis.step

    def achieved(self) -> dict:
        """The ``controller.achieved`` block of ``design.json``."""
        return {
            "phase_margin_deg": self.phase_margin_deg,
            "gain_margin": self.gain_margin,
            "crossover_rad_s": self.crossover_rad_s,
            "rise_time_s": self.step.rise_time,
            "settling_time_s": self.step.settling_time,
            "overshoot_pct": self.step.overshoot_pct,
        }


def plant_time_constant(g: DiscreteTF) -> float:
    """Time constant of the slowest plant pole, ``-Ts / ln|p|`` (0.2573 s for the thesis ZOH model)."""
    p = np.abs(g.poles)
    if p.size == 0:
        raise WncsError("the plant has no poles; give crossover_rad_s explicitly")
    pmax = float(np.max(p))
    if pmax >= 1.0:
        raise WncsError("the plant has a pole on or outside the unit circle; give crossover_rad_s explicitly")
    if pmax == 0:
        return g.ts
    return -g.ts / math.log(pmax)


def design_tuner(plant_dz, ts: float, phase_margin_deg: float = 60.0, crossover_rad_s: float | None = None) -> TunerDesign:
    """Frequency-domain PI tuning for a phase margin at a crossover (like MATLAB ``pidtune``, thesis 2.6.3.1).

    The controller is eq. 2.58 with the backward-Euler integrator,
    ``C(e^{jwT}) = kp + ki_ts e^{jwT}/(e^{jwT} - 1)``, whose real part is
    ``kp + ki_ts/2`` and imaginary part ``-ki_ts/2 cot(wT/2)``. Requiring
    ``C G = exp(j(-180 deg + PM))`` at the crossover ``w`` gives, with
    ``c = exp(j(-pi + PM)) / G(e^{jwT})``, the closed form
    ``ki_ts = -2 Im(c) tan(wT/2)``, ``kp = Re(c) - ki_ts/2``.

    Parameters
    ----------
    plant_dz : DiscreteTF or discrete control system
    ts : float
        Sampling time, s.
    phase_margin_deg : float
        Target phase margin, deg.
    crossover_rad_s : float or None
        Target gain crossover. Default: ``2 / tau`` with ``tau`` the plant's
        slowest time constant (:func:`plant_time_constant`) -- 7.77 rad/s on
        the thesis ZOH model, close to the 7.48 rad/s the thesis gains 1.69 /
        7.44 have.

    Raises
    ------
    WncsError
        If the target needs a negative gain or lies above the Nyquist
        frequency, naming the crossover range or phase margin that works.
    """
    g = as_discrete(plant_dz, ts)
    pm_deg = _finite(phase_margin_deg, "phase_margin_deg", 0.0, lo_open=True)
    if pm_deg >= 90.0:
        raise WncsError(f"phase_margin_deg = {pm_deg} cannot be reached by a PI controller with positive gains; use < 90")
    pm = math.radians(pm_deg)
    nyq = math.pi / g.ts
    if crossover_rad_s is None:
        w = 2.0 / plant_time_constant(g)
        rule = "2/tau_plant"
    else:
        w = _finite(crossover_rad_s, "crossover_rad_s", 0.0, lo_open=True)
        rule = "given"
    if w >= nyq:
        raise WncsError(f"crossover {w:.4g} rad/s is not below the Nyquist frequency pi/Ts = {nyq:.4g} rad/s; lower it")
    a, b = _tuner_conditions(g, w, pm)
    if not (a < 0 and b > 0):
        try:
            w_lo, w_hi = tuner_crossover_range(g, g.ts, pm_deg)
            where = f"choose a crossover between {w_lo:.4g} and {w_hi:.4g} rad/s"
        except WncsError:
            where = "no crossover works at this phase margin"
        phase = _plant_phase(g, w)
        if a >= 0:
            pm_ok = math.degrees(math.pi + phase)
            raise WncsError(
                f"crossover {w:.4g} rad/s with {pm_deg} deg phase margin needs a negative integral gain; "
                f"lower the crossover ({where}) or reduce the phase margin below {pm_ok:.3g} deg"
            )
        pm_ok = math.degrees(phase + w * g.ts / 2.0 + math.pi / 2.0)
        raise WncsError(
            f"crossover {w:.4g} rad/s with {pm_deg} deg phase margin needs a negative kp; "
            f"raise the crossover ({where}) or increase the phase margin above {pm_ok:.3g} deg"
        )
    c = np.exp(1j * (-math.pi + pm)) / complex(g(np.exp(1j * w * g.ts)))
    ki_ts = -2.0 * c.imag * math.tan(w * g.ts / 2.0)
    kp = c.real - ki_ts / 2.0
    gains = PIGains.from_ki_ts(kp, ki_ts, g.ts)
    return TunerDesign(gains, w, rule, analyse_gains(g, gains))
