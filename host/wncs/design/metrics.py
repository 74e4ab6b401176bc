"""Step-response metrics and the sample-by-sample closed loop (thesis 2.6.3, 2.7, fig. 2.24).

Definitions (all times relative to the start of the step, ``t[0]`` of the
segment; ``y0 = y[0]``, ``r_f`` the final setpoint, ``step = r_f - y0``):

* rise time: 10 % to 90 % of ``step`` (measured towards the *setpoint*, not
  the final output, so a loop with steady-state error that never reaches
  90 % has a rise time of nan); crossings are linearly interpolated between
  samples.
* settling time: the first sample after which ``|y - r_f|`` stays within
  ``settle_band * |step|`` (sample resolution; nan if the last sample is
  outside the band).
* overshoot: the largest excursion beyond ``r_f`` in the direction of the
  step, in % of ``|step|`` (0 if none).
* IAE = int |r - y| dt and ISE = int (r - y)^2 dt by the trapezoidal rule on
  each sample interval, with ``r`` held at its value at the start of the
  interval (a setpoint step at sample ``k`` is not smeared back over
  ``[t_k-1, t_k]``); identical to :func:`scipy.integrate.trapezoid` when
  ``r`` is constant.
* steady-state error: ``r_f`` minus the mean of ``y`` over the last 10 % of the
  segment's samples (at least one), so an output that dithers between
  encoder counts is averaged.
* control effort: ``int u^2 dt`` (PWM counts^2 s) with ``u`` held between
  samples (zero-order hold, exact for a sampled actuator: ``sum u_k^2 dt_k``
  over the intervals), plus the peak ``max |u|`` and the total variation
  ``sum |u_k - u_{k-1}|`` (actuator activity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wncs.design.discretize import as_discrete
from wncs.errors import WncsError

__all__ = ["StepMetrics", "ProfileMetrics", "LoopResult", "step_metrics", "profile_metrics", "simulate_loop",
           "loop_verdict"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step (see the module docstring for the definitions).

    Attributes
    ----------
    t0, y0, setpoint, step : float
    rise_time, settling_time : float
        s (nan when not reached).
    overshoot_pct, peak : float
    iae, ise, steady_state_error : float
    control_effort, u_peak, u_variation : float
        nan when ``u`` was not given.
    """

    t0: float
    y0: float
    setpoint: float
    step: float
    rise_time: float
    settling_time: float
    overshoot_pct: float
    peak: float
    iae: float
    ise: float
    steady_state_error: float
    control_effort: float = math.nan
    u_peak: float = math.nan
    u_variation: float = math.nan


def _array(v, n, what):
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.ndim != 1 or a.size != n:
        raise WncsError(f"{what} must be a number or have one value per time sample ({n}); got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise WncsError(f"{what} contains non-finite values; remove or fill them")
    return a


def _check_inputs(t, y, r, u, settle_band):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise WncsError(f"t must be a 1-D array of at least 2 sample times (got shape {t.shape})")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise WncsError("t must be finite and strictly increasing; sort the samples and drop duplicates")
    y = _array(y, t.size, "y")
    r = _array(r, t.size, "r")
    u = None if u is None else _array(u, t.size, "u")
    if isinstance(settle_band, bool) or not isinstance(settle_band, (int, float)) or not 0 < settle_band < 1:
        raise WncsError(f"settle_band must be a fraction between 0 and 1, e.g. 0.02 (got {settle_band!r})")
    return t, y, r, u


def _crossing(t, y, level, sign):
    """First time ``sign*(y - level) >= 0``, linearly interpolated; nan if never."""
    d = sign * (y - level)
    idx = np.flatnonzero(d >= 0)
    if idx.size == 0:
        return math.nan
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    # d[i-1] < 0 <= d[i]
    f = -d[i - 1] / (d[i] - d[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1]))


def _metrics(t, y, r, u, settle_band) -> StepMetrics:
    t0, y0, rf = float(t[0]), float(y[0]), float(r[-1])
    step = rf - y0
    # r is held over [t_k, t_k+1) (a setpoint changes at a sample and stays), y is piecewise linear:
    # the trapezoid on each interval uses r_k at both ends, so a setpoint jump is not smeared.
    dt = np.diff(t)
    e0, e1 = r[:-1] - y[:-1], r[:-1] - y[1:]
    iae = float(np.sum((np.abs(e0) + np.abs(e1)) / 2 * dt))
    ise = float(np.sum((e0**2 + e1**2) / 2 * dt))
    ntail = max(1, int(math.ceil(0.1 * t.size)))
    sse = float(rf - np.mean(y[-ntail:]))
    if step == 0:
        rise = settle = overshoot = math.nan
        peak = float(y[np.argmax(np.abs(y - rf))])
    else:
        sgn = 1.0 if step > 0 else -1.0
        t10 = _crossing(t, y, y0 + 0.1 * step, sgn)
        t90 = _crossing(t, y, y0 + 0.9 * step, sgn)
        rise = t90 - t10 if math.isfinite(t10) and math.isfinite(t90) else math.nan
        outside = np.flatnonzero(np.abs(y - rf) > settle_band * abs(step))
        if outside.size == 0:
            settle = 0.0
        elif outside[-1] == t.size - 1:
            settle = math.nan
        else:
            settle = float(t[outside[-1] + 1] - t0)
        excursion = float(np.max(sgn * (y - rf)))
        overshoot = max(0.0, excursion) / abs(step) * 100.0
        peak = float(y[np.argmax(sgn * y)])
    if u is None:
        effort = upeak = uvar = math.nan
    else:
        effort = float(np.sum(u[:-1] ** 2 * np.diff(t)))
        upeak = float(np.max(np.abs(u)))
        uvar = float(np.sum(np.abs(np.diff(u))))
    return StepMetrics(t0, y0, rf, step, rise, settle, overshoot, peak, iae, ise, sse, effort, upeak, uvar)


def step_metrics(t, y, r, u=None, settle_band: float = 0.02) -> StepMetrics:
    """Metrics of a single step response (definitions in the module docstring).

    Parameters
    ----------
    t : array_like
        Sample times, s, strictly increasing.
    y : array_like
        Output (rps).
    r : float or array_like
        Setpoint: a number, or one value per sample (the last is the target).
    u : array_like, optional
        Controller output (PWM counts), for the control-effort figures.
    settle_band : float
        Settling band as a fraction of the step size (2 % default, like
        MATLAB ``stepinfo``).

    Returns
    -------
    StepMetrics
    """
    t, y, r, u = _check_inputs(t, y, r, u, settle_band)
    return _metrics(t, y, r, u, settle_band)


@dataclass(frozen=True)
class ProfileMetrics:
    """Metrics of a multi-step setpoint profile.

    Attributes
    ----------
    segments : list of StepMetrics
        One per constant-setpoint segment, each from its first sample to the
        last sample before the next setpoint change.
    iae, ise, control_effort : float
        Over the whole record (not the sum of the segments, which would miss
        the interval between segments).
    rise_time_max, settling_time_max, overshoot_pct_max, steady_state_error_max_abs : float
        Worst segment (nan-aware; nan only if every segment is nan).
    """

    segments: list = field(default_factory=list)
    iae: float = math.nan
    ise: float = math.nan
    control_effort: float = math.nan
    rise_time_max: float = math.nan
    settling_time_max: float = math.nan
    overshoot_pct_max: float = math.nan
    steady_state_error_max_abs: float = math.nan


def _nanmax(v):
    a = np.asarray(v, dtype=float)
    return float(np.nanmax(a)) if np.any(np.isfinite(a)) else math.nan


def profile_metrics(t, y, r, u=None, settle_band: float = 0.02) -> ProfileMetrics:
    """:func:`step_metrics` for each segment of a piecewise-constant setpoint ``r``, aggregated.

    Segments start at every sample where ``r`` changes (and at ``t[0]``). A
    segment of a single sample is skipped (no response to measure).
    """
    t, y, r, u = _check_inputs(t, y, r, u, settle_band)
    starts = [0, *map(int, np.flatnonzero(np.diff(r) != 0) + 1)]
    ends = [*starts[1:], t.size]
    segs = []
    for a, b in zip(starts, ends):
        if b - a < 2:
            continue
        segs.append(_metrics(t[a:b], y[a:b], r[a:b], None if u is None else u[a:b], settle_band))
    whole = _metrics(t, y, r, u, settle_band)
    return ProfileMetrics(
        segments=segs,
        iae=whole.iae,
        ise=whole.ise,
        control_effort=whole.control_effort,
        rise_time_max=_nanmax([s.rise_time for s in segs]),
        settling_time_max=_nanmax([s.settling_time for s in segs]),
        overshoot_pct_max=_nanmax([s.overshoot_pct for s in segs]),
        steady_state_error_max_abs=_nanmax([abs(s.steady_state_error) for s in segs]),
    )


@dataclass(frozen=True)
class LoopResult:
    """Signals of :func:`simulate_loop`, one value per sample ``k`` (time ``k Ts``).

    ``y`` is the plant output, ``y_meas`` what the controller saw, ``u`` the
    controller's float output, ``duty`` the rounded command, ``applied`` the
    plant input (``duty``, or ``u`` with ``rounding=False``).
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    y_meas: np.ndarray
    u: np.ndarray
    duty: np.ndarray
    applied: np.ndarray

    def metrics(self, settle_band: float = 0.02) -> ProfileMetrics:
        """:func:`profile_metrics` of this run, control effort from ``applied``."""
        return profile_metrics(self.t, self.y, self.r, self.applied, settle_band)


def simulate_loop(plant_dz, controller, r, n: int, rounding: bool = True, sensor_resolution: float | None = None,
                  reset: bool = True) -> LoopResult:
    """Run the sampled loop of fig. 2.19 sample by sample, with the nonlinear controller.

    At sample ``k``: the plant output ``y[k]`` (which depends on inputs up to
    ``k - 1`` only) is measured, ``(u, duty) = controller.step(r[k], y_meas[k])``
    and the command is held until ``k + 1``. The plant is the difference
    equation of ``G(z)``: ``y[k] = sum_{i>=1} b_i v[k-i] - sum_{i>=1} a_i y[k-i]``,
    starting at rest.

    Parameters
    ----------
    plant_dz : DiscreteTF or discrete control system
        Must be strictly proper (``b0 = 0``): a sampled loop measures before it acts.
    controller : PIController or any object with ``step(r, y) -> (u, duty)`` and ``reset()``
    r : float or array_like
        Setpoint, rps: a number or ``n`` values.
    n : int
        Number of samples.
    rounding : bool
        Apply ``duty`` (True, the hardware) or the unrounded ``u`` (False).
    sensor_resolution : float or None
        Quantise the measurement to this step (rps; 2.5 for the thesis encoder),
        rounding half away from zero. None: exact measurement.
    reset : bool
        Call ``controller.reset()`` first.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise WncsError(f"n must be a positive number of samples (got {n!r})")
    g = as_discrete(plant_dz)
    if not g.strictly_proper:
        raise WncsError(
            "the discrete plant has a direct feedthrough term b0 != 0, which a sampled loop cannot have; "
            "discretise with zoh, euler or matched"
        )
    if sensor_resolution is not None and (not isinstance(sensor_resolution, (int, float)) or not sensor_resolution > 0):
        raise WncsError(f"sensor_resolution must be a positive number of rps (got {sensor_resolution!r})")
    n = int(n)
    r = _array(r, n, "setpoint r")
    b = np.asarray(g.num, dtype=float)
    a = np.asarray(g.den, dtype=float)
    order = g.order
    if reset:
        controller.reset()
    y = np.zeros(n)
    ym = np.zeros(n)
    u = np.zeros(n)
    duty = np.zeros(n)
    v = np.zeros(n)
    for k in range(n):
        acc = 0.0
        for i in range(1, order + 1):
            if k - i < 0:
                break
            acc += b[i] * v[k - i] - a[i] * y[k - i]
        y[k] = acc
        if sensor_resolution is None:
            ym[k] = acc
        else:
            ym[k] = math.copysign(math.floor(abs(acc) / sensor_resolution + 0.5), acc) * sensor_resolution
        u[k], duty[k] = controller.step(r[k], ym[k])
        v[k] = duty[k] if rounding else u[k]
    return LoopResult(np.arange(n) * g.ts, r, y, ym, u, duty, v)



def loop_verdict(t, y, r, settle_band=0.02, quantum=0.0):
    """Whether a closed-loop run ended well: ``{"settled", "limit_cycle", "diverging"}`` (bools).

    ``settled``: every setpoint segment ends inside its band, so its settling time (:func:`step_metrics`)
    exists; a last segment shorter than a quarter of the longest (the run stopped just after a step) is
    left out of every test. The other two look at the last segment, with ``band`` the settling band of
    that segment (``settle_band`` of its step, or of its setpoint when it has no step). No band is narrower
    than ``quantum``, the speed of one encoder count per sample: a loop closed on whole counts holds its
    speed to about a count, so a narrower band would call every such loop unsettled.

    * the error's half-cycles in the last segment: its runs of one sign outside the band, each with its
      peak; the first is the step's own transient;
    * ``diverging``: at least three half-cycles, the last peak more than 1.5 times the largest of the first
      half of those after the transient and above 5 bands, or the output past twice the largest setpoint;
    * ``limit_cycle``: not settled, not diverging, and at least three half-cycles whose last peak is at
      least half that reference (a swing that does not die out, not a slow approach).
    """
    t, y, r, _ = _check_inputs(t, y, r, None, settle_band)
    starts = [0] + [int(i) + 1 for i in np.flatnonzero(np.diff(r) != 0)]
    ends = starts[1:] + [t.size]
    spans = [float(t[b - 1] - t[a]) for a, b in zip(starts, ends)]
    if len(starts) > 1 and spans[-1] < 0.25 * max(spans[:-1]):   # the run stopped just after a step: not judged
        t, y, r = t[:starts[-1]], y[:starts[-1]], r[:starts[-1]]
        starts, ends = starts[:-1], ends[:-1]
    settled = True
    for a, b in zip(starts, ends):   # each segment ends inside its band (a settling time exists)
        seg_step = float(r[b - 1]) - float(y[a])
        seg_band = max(settle_band * (abs(seg_step) if seg_step != 0 else max(abs(float(r[b - 1])), 1e-12)), quantum)
        settled = settled and abs(float(y[b - 1]) - float(r[b - 1])) <= seg_band
    start = starts[-1]
    rf = float(r[-1])
    step = rf - float(y[start])
    band = max(settle_band * (abs(step) if step != 0 else max(abs(rf), 1e-12)), quantum)
    # the half-cycles of the last segment's error: runs of one sign among the samples outside the band
    e = rf - y[start:]
    out = np.abs(e) > band
    peaks, sign = [], 0.0
    for ek, o in zip(e, out):
        if not o:
            continue
        sk = 1.0 if ek > 0 else -1.0
        if sk != sign:
            peaks.append(0.0)
            sign = sk
        peaks[-1] = max(peaks[-1], abs(float(ek)))
    runaway = float(np.max(np.abs(y))) > 2.0 * max(float(np.max(np.abs(r))), 1e-12)
    # peaks[0] is the step's own transient: the swings after it decide, the last against the largest of the
    # first half of them (one swing cut short by the band would be a poor reference)
    early = max(peaks[1:1 + max(1, (len(peaks) - 1) // 2)]) if len(peaks) >= 3 else 0.0
    grows = len(peaks) >= 3 and peaks[-1] > 1.5 * early and peaks[-1] > 5 * band
    diverging = bool(runaway or grows)
    limit_cycle = bool(not diverging and len(peaks) >= 3 and peaks[-1] >= 0.5 * early and not settled)
    return {"settled": bool(settled), "limit_cycle": limit_cycle, "diverging": diverging}
