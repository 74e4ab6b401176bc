"""Stability of the speed loop against network delay (thesis chapter 5).

The thesis analyses the open loop ``G(s)H(s) = 4.159/(s + 3.888)`` (eq. 5.14)
with a pure delay ``e^{-s tau}`` by Nyquist/polar plots (fig. 5.1-5.11) and the
delayed phase margin (eq. 5.15-5.16)::

    PM(tau) = 180 deg + angle L(j w_gc) - w_gc tau                (eq. 5.16)

A delay has unit magnitude, so it leaves every gain crossover ``w_gc``
(``|L(j w_gc)| = 1``) where it is and only turns the phase there by
``-w_gc tau``. The closed loop therefore first becomes marginally stable at the
smallest delay that turns one crossover onto -1+j0::

    tau_m = min_i  (PM_i mod 360 deg) / w_i          (delay margin)

This module computes both from the frequency response (crossovers found on a
dense grid and refined with :func:`scipy.optimize.brentq`), so loops with
several gain crossovers are handled, for continuous loops and for discrete ones
(``dt = Ts``, ``z = e^{j w Ts}``, where ``z^-d`` contributes the phase
``-w d Ts`` and the delay margin is still given in seconds).

It goes further than the thesis, which analysed the plant alone: the loop
actually run has the PI controller (eq. 2.58, backward-Euler integrator with the
per-sample gain ``ki Ts`` of eq. 2.70) and a ZOH plant. For a network delay
that is not a whole number of samples, :func:`zoh_delay_equivalent` builds the
exact ZOH-equivalent of ``G(s) e^{-s tau}`` (the modified z-transform in state
space) and :func:`discrete_critical_delay` finds the delay at which the largest
closed-loop pole magnitude reaches 1.

Phase convention: phases are *unwrapped* along frequency, starting at the low-
frequency asymptote (``-90 deg`` per integrator), so ``PM(tau)`` falls linearly
without limit as in eq. 5.16 (python-control wraps margins into
(-180, 180]; both agree while the margin is in that range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from wncs.errors import WncsError
from wncs.fileio import atomic_savefig

__all__ = [
    "DelayMargin",
    "NyquistCurve",
    "NyquistPlots",
    "as_loop",
    "loop_response",
    "gain_crossovers",
    "phase_margin_vs_delay",
    "delay_margin",
    "pi_continuous",
    "zoh_delay_equivalent",
    "closed_loop_spectral_radius",
    "discrete_critical_delay",
    "modified_z_response",
    "sampled_delay_margin",
    "SENSORS",
    "nyquist_curve",
    "plot_nyquist",
]

_RAD2DEG = 180.0 / math.pi


# ---------------------------------------------------------------------------
# loops and their frequency response
# ---------------------------------------------------------------------------

def as_loop(loop, what: str = "loop") -> control.TransferFunction:
    """Check and return ``loop`` as a SISO :class:`control.TransferFunction`.

    Parameters
    ----------
    loop : control.TransferFunction or control.StateSpace
        Open loop ``L(s)`` (continuous) or ``L(z)`` (discrete, ``dt > 0``).
    what : str
        Name used in error messages.

    Raises
    ------
    WncsError
        If ``loop`` is not a SISO LTI system with a definite time base.
    """
    if isinstance(loop, control.StateSpace):
        loop = control.ss2tf(loop)
    if not isinstance(loop, control.TransferFunction):
        raise WncsError(f"{what} must be a control.TransferFunction (got {type(loop).__name__}); build it with control.tf(num, den)")
    if loop.ninputs != 1 or loop.noutputs != 1:
        raise WncsError(f"{what} must be single-input single-output (got {loop.noutputs}x{loop.ninputs})")
    if loop.dt is True:
        raise WncsError(f"{what} is discrete with an unspecified sampling time; give dt = Ts in seconds")
    return loop


def _is_discrete(loop) -> bool:
    return bool(loop.dt) and loop.dt is not True


def loop_response(loop, omega, tau: float = 0.0) -> np.ndarray:
    """Frequency response ``L(jw) e^{-j w tau}`` (eq. 5.3 on the imaginary axis).

    Parameters
    ----------
    loop : control.TransferFunction
        Continuous ``L(s)`` or discrete ``L(z)`` (evaluated at ``z = e^{j w Ts}``).
    omega : array_like
        Frequencies in rad/s, ``>= 0`` (``< pi/Ts`` is meaningful for a discrete loop).
    tau : float
        Added delay in s. For a discrete loop ``e^{-j w tau}`` equals the phase
        of ``z^-d`` when ``tau = d Ts``; for a fractional number of samples it
        is the pure-phase interpolation (the exact sampled-data model is
        :func:`zoh_delay_equivalent`).

    Returns
    -------
    numpy.ndarray of complex
        The response at each ``omega``, in the order given.
    """
    w = np.asarray(omega, dtype=float)
    flat = np.atleast_1d(w).ravel()
    order = np.argsort(flat, kind="stable")
    # python-control's evaluation (it sorts omega; undo that)
    resp_sorted = np.atleast_1d(control.frequency_response(loop, flat[order]).complex).ravel()
    resp = np.empty_like(resp_sorted)
    resp[order] = resp_sorted
    resp = resp * np.exp(-1j * flat * float(tau))
    return resp.reshape(w.shape) if w.ndim else resp[0]


def _count_integrators(loop) -> int:
    """Net number of poles at s = 0 (z = 1) of ``loop``."""
    poles, zeros = loop.poles(), loop.zeros()
    at = 1.0 if _is_discrete(loop) else 0.0
    tol = 1e-9 * max(1.0, float(np.max(np.abs(np.concatenate([poles, zeros, [1.0]])))))
    return int(np.sum(np.abs(poles - at) < tol) - np.sum(np.abs(zeros - at) < tol))


def _grid(loop, per_decade: int = 200) -> np.ndarray:
    """A log-spaced frequency grid wide enough for every gain crossover."""
    if _is_discrete(loop):
        w_hi = math.pi / loop.dt
        w = np.logspace(math.log10(w_hi) - 7, math.log10(w_hi), 7 * per_decade + 1)
        w[-1] = w_hi                              # exactly the Nyquist frequency, not above
        return w
    roots = np.concatenate([loop.poles(), loop.zeros()])
    mags = np.abs(roots[np.abs(roots) > 1e-12]) if roots.size else np.array([])
    lo = float(np.min(mags)) if mags.size else 1.0
    hi = float(np.max(mags)) if mags.size else 1.0
    # the loop gain also moves crossovers: widen by its size
    k = abs(complex(loop_response(loop, hi))) if mags.size else 1.0
    spread = max(1.0, k, 1.0 / max(k, 1e-300)) ** 0.5
    a, b = math.log10(lo) - 5 - math.log10(spread), math.log10(hi) + 5 + math.log10(spread)
    return np.logspace(a, b, int((b - a) * per_decade) + 1)


def _unwrapped_phase(loop, w: np.ndarray, resp: np.ndarray) -> np.ndarray:
    """Phase along ``w`` (rad), unwrapped and anchored at the low-frequency asymptote."""
    ph = np.unwrap(np.angle(resp))
    k = _count_integrators(loop)
    w0 = w[0]
    if _is_discrete(loop):
        base = np.exp(1j * w0 * loop.dt) - 1.0
    else:
        base = 1j * w0
    g = (resp[0] * base**k).real
    asym = -k * math.pi / 2 + (0.0 if g >= 0 else -math.pi)
    return ph + 2 * math.pi * np.round((asym - ph[0]) / (2 * math.pi))


def gain_crossovers(loop) -> tuple[np.ndarray, np.ndarray]:
    """All gain crossovers of ``loop`` and the unwrapped phase there.

    Parameters
    ----------
    loop : control.TransferFunction
        Continuous or discrete open loop.

    Returns
    -------
    omega_c : numpy.ndarray
        Frequencies (rad/s, ascending) where ``|L(j w)| = 1``.
    phase_deg : numpy.ndarray
        ``angle L(j w_c)`` in degrees on the unwrapped branch (eq. 5.15: the
        phase margin there is ``180 + phase_deg``).
    """
    loop = as_loop(loop)
    w = _grid(loop)
    resp = loop_response(loop, w)
    with np.errstate(divide="ignore"):
        lm = np.log(np.abs(resp))
    ph = _unwrapped_phase(loop, w, resp)

    def f(x):
        return math.log(abs(complex(loop_response(loop, x))))

    out_w, out_p = [], []
    for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        if lm[i] == 0.0:
            wc = w[i]
        elif lm[i + 1] == 0.0:
            continue  # found as the left end of the next interval
        else:
            wc = scipy.optimize.brentq(f, w[i], w[i + 1], xtol=1e-14 * w[i + 1], rtol=1e-13)
        exact = math.atan2(*reversed(_reim(loop_response(loop, wc))))
        near = float(np.interp(wc, w, ph))
        out_w.append(wc)
        out_p.append((exact + 2 * math.pi * round((near - exact) / (2 * math.pi))) * _RAD2DEG)
    return np.array(out_w), np.array(out_p)


def _reim(z):
    z = complex(z)
    return z.real, z.imag


def _check_delays(delays) -> np.ndarray:
    try:
        d = np.asarray(delays, dtype=float)
    except (TypeError, ValueError):
        raise WncsError("delays must be numbers in seconds, e.g. [0, 0.04, 0.12]") from None
    if d.ndim > 1:
        raise WncsError("delays must be a flat list of seconds")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise WncsError(f"delays must be finite and >= 0 s (got {np.atleast_1d(d).tolist()})")
    return d


def phase_margin_vs_delay(loop, delays) -> np.ndarray:
    """Phase margin of ``L e^{-s tau}`` for each delay (thesis eq. 5.16, Table 5.1).

    At every gain crossover ``w_i`` of ``L`` (unchanged by the unit-magnitude
    delay) the phase of the delayed response ``L(j w_i) e^{-j w_i tau}`` is
    evaluated on the continuous (unwrapped) branch, i.e.
    ``PM_i(tau) = 180 + angle L(j w_i) - w_i tau``; the margin is the smallest
    ``PM_i``. With one crossover this is eq. 5.16 exactly.

    Parameters
    ----------
    loop : control.TransferFunction
        Open loop, continuous or discrete (for a discrete loop the delay phase
        ``-w tau`` is that of ``z^-d`` at ``tau = d Ts``).
    delays : array_like of float
        Delays in s, ``>= 0``.

    Returns
    -------
    numpy.ndarray
        Phase margins in degrees (``inf`` if ``|L|`` never crosses 1). They
        are not wrapped: a margin below -180 deg means the delay turned the
        crossover past -1+j0 more than once.
    """
    loop = as_loop(loop)
    d = _check_delays(delays)
    wc, phc = gain_crossovers(loop)
    if wc.size == 0:
        return np.full(d.shape, math.inf)
    out = np.empty(d.size)
    for n, tau in enumerate(np.atleast_1d(d)):
        pm = []
        for w_i, ph_i in zip(wc, phc):
            branch = math.radians(ph_i) - w_i * tau          # continuous branch, eq. 5.16
            z = complex(loop_response(loop, w_i, tau))        # the delayed response itself
            exact = math.atan2(z.imag, z.real)
            phase = exact + 2 * math.pi * round((branch - exact) / (2 * math.pi))
            pm.append(180.0 + phase * _RAD2DEG)
        out[n] = min(pm)
    return out.reshape(d.shape)


@dataclass(frozen=True)
class DelayMargin:
    """Result of :func:`delay_margin`.

    Attributes
    ----------
    delay_s : float
        Smallest added delay (s) that makes the closed loop marginally stable;
        ``inf`` without gain crossover; ``0.0`` if the loop is already unstable.
    crossover_rad_s : float
        The gain crossover that sets it (nan if none).
    phase_margin_deg : float
        Delay-free phase margin at that crossover (eq. 5.15).
    samples : int or None
        Discrete loops: the smallest whole number of samples ``d`` whose
        ``z^-d`` makes the loop not asymptotically stable (``ceil(delay_s/Ts)``).
    stable_without_delay : bool
        Whether the delay-free closed loop is stable.
    crossovers_rad_s : tuple of float
        All gain crossovers.
    """

    delay_s: float
    crossover_rad_s: float
    phase_margin_deg: float
    samples: int | None
    stable_without_delay: bool
    crossovers_rad_s: tuple = field(default=())


def _closed_loop_stable(loop) -> bool:
    poles = control.feedback(loop, 1).poles()
    if _is_discrete(loop):
        return bool(np.all(np.abs(poles) < 1.0 - 1e-12))
    return bool(np.all(poles.real < -1e-12))


def delay_margin(loop) -> DelayMargin:
    """Delay margin ``tau_m = min_i (PM_i mod 360)/w_i`` of a loop (from eq. 5.16).

    ``1 + L(jw) e^{-j w tau} = 0`` needs ``|L(jw)| = 1`` (a gain crossover
    ``w_i``) and ``angle L(j w_i) - w_i tau = -180 deg (mod 360)``; the
    smallest positive solution over all crossovers is the delay margin.

    Parameters
    ----------
    loop : control.TransferFunction
        Open loop, continuous or discrete (``dt = Ts``).

    Returns
    -------
    DelayMargin
    """
    loop = as_loop(loop)
    stable = _closed_loop_stable(loop)
    wc, phc = gain_crossovers(loop)
    ts = loop.dt if _is_discrete(loop) else None
    if wc.size == 0:
        return DelayMargin(math.inf if stable else 0.0, math.nan, math.inf, None, stable, ())
    pm = 180.0 + phc
    taus = np.mod(np.radians(pm), 2 * math.pi) / wc
    i = int(np.argmin(taus))
    tau = float(taus[i]) if stable else 0.0
    samples = None
    if ts is not None:
        samples = int(math.ceil(tau / ts - 1e-9))
    return DelayMargin(tau, float(wc[i]), float(pm[i]), samples, stable, tuple(float(x) for x in wc))


# ---------------------------------------------------------------------------
# the PI loop, continuous and sampled
# ---------------------------------------------------------------------------

def _gain(x, name):
    if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)) or not math.isfinite(x):
        raise WncsError(f"{name} must be a finite number (got {x!r})")
    return float(x)


def _ts(ts):
    ts = _gain(ts, "ts")
    if ts <= 0:
        raise WncsError(f"ts must be > 0 s (got {ts!r})")
    return ts


def pi_continuous(kp: float, ki: float) -> control.TransferFunction:
    """Continuous PI ``C(s) = kp + ki/s = (kp s + ki)/s``.

    Parameters
    ----------
    kp : float
        Proportional gain (PWM counts per rps).
    ki : float
        Integral gain (PWM counts per rps s, 1/s).
    """
    return control.tf([_gain(kp, "kp"), _gain(ki, "ki")], [1.0, 0.0])


def _int_expm(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A h}, int_0^h e^{A eta} d eta B)`` from one augmented matrix exponential."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    e = scipy.linalg.expm(big * h)
    return e[:n, :n], e[:n, n:]


def _split_delay(tau: float, ts: float) -> tuple[int, float]:
    """tau = d Ts + f with d whole samples and 0 <= f < Ts (f = 0 within 1e-9 of a whole sample)."""
    r = tau / ts
    if abs(r - round(r)) < 1e-9:
        return int(round(r)), 0.0
    d = int(math.floor(r))
    return d, tau - d * ts


#: What a sample of the plant's output is: its value at the sampling instant, or its mean over the
#: period before it (the speed from the encoder counts of one period; the ``sensor`` of
#: :func:`wncs.design.ident.tfest`).
SENSORS = ("sample", "average")


def _check_sensor(sensor: str) -> str:
    if sensor not in SENSORS:
        raise WncsError(f"sensor must be one of {', '.join(SENSORS)} (got {sensor!r})")
    return sensor


def zoh_delay_equivalent(plant, ts: float, tau: float = 0.0, sensor: str = SENSORS[0]) -> control.StateSpace:
    """Exact ZOH equivalent of ``G(s) e^{-s tau}`` for any ``tau >= 0``.

    With ``tau = d Ts + f``, ``0 <= f < Ts``, the held input seen by the plant
    during ``[kT, kT + f)`` is ``u[k-d-1]`` and during ``[kT + f, (k+1)T)`` it
    is ``u[k-d]``, so integrating ``x' = A x + B u`` over one period gives::

        x[k+1] = Phi x[k] + Gamma1 u[k-d-1] + Gamma0 u[k-d]
        Phi    = e^{A Ts}
        Gamma0 = int_0^{Ts-f} e^{A eta} d eta B
        Gamma1 = e^{A (Ts-f)} int_0^f e^{A eta} d eta B
        y[k]   = C x[k] + D u(kT - tau)

    (the modified z-transform; for ``f = 0`` it is the ZOH model of eq. 2.44
    times ``z^-d``). The past inputs ``u[k-1] ... u[k-d-1]`` are extra states.

    ``sensor="average"``: the output is the mean of ``y`` over the period before the sample,
    ``(p[k] - p[k-1]) / Ts`` with ``p' = y`` (a speed from the encoder counts of one period: the
    angle it turned over the period). ``p`` joins ``x`` (``[[A, 0], [C, 0]]``, input ``[B; D]``),
    and the state ``v[k] = p[k] - p[k-1]`` replaces it: its row is ``p``'s without ``p``'s own 1,
    so the model has no pole at ``z = 1``; ``y[k] = v[k] / Ts``, no feedthrough. One more state.

    Parameters
    ----------
    plant : control.TransferFunction or control.StateSpace
        Continuous SISO plant ``G(s)``.
    ts : float
        Sampling time in s.
    tau : float
        Delay in s, ``>= 0``.
    sensor : {"sample", "average"}
        What an output sample is (:data:`SENSORS`).

    Returns
    -------
    control.StateSpace
        Discrete system with ``dt = ts``; ``n + d`` states (``f = 0``) or
        ``n + d + 1`` states (``f > 0``), one more with ``sensor="average"``.
    """
    ts = _ts(ts)
    tau = _gain(tau, "tau")
    average = _check_sensor(sensor) == SENSORS[1]
    if tau < 0:
        raise WncsError(f"tau must be >= 0 s (got {tau!r})")
    if not isinstance(plant, (control.TransferFunction, control.StateSpace)) or plant.isdtime(strict=True):
        raise WncsError("plant must be a continuous control.TransferFunction or StateSpace")
    if plant.ninputs != 1 or plant.noutputs != 1:
        raise WncsError("plant must be single-input single-output")
    sys = control.ss(plant)
    a, b, c, dd = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    if average:    # the angle p' = y joins the state; it becomes v[k] = p[k] - p[k-1] below
        n0 = a.shape[0]
        a = np.block([[a, np.zeros((n0, 1))], [c, np.zeros((1, 1))]])
        b = np.vstack([b, dd])
        c = np.zeros((1, n0 + 1))
        dd = np.zeros((1, 1))
    n = a.shape[0]
    d, f = _split_delay(tau, ts)
    phi, _ = _int_expm(a, b, ts)
    e0, g0 = _int_expm(a, b, ts - f)
    _, gf = _int_expm(a, b, f)
    gamma0 = g0
    gamma1 = e0 @ gf
    m = d + 1 if f > 0 else d                     # buffered inputs u[k-1] .. u[k-m]
    N = n + m
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    C = np.zeros((1, N))
    D = np.zeros((1, 1))
    A[:n, :n] = phi
    C[:, :n] = c

    def place(j, mat_col, row_block, col_mat, in_mat):
        # route u[k-j] (j = 0: the input itself) into the given rows
        if j == 0:
            in_mat[row_block] += mat_col
        else:
            col_mat[row_block, n + j - 1:n + j] += mat_col

    place(d, gamma0, slice(0, n), A, B)
    if f > 0:
        place(d + 1, gamma1, slice(0, n), A, B)
    # output feedthrough acts on u(kT - tau)
    place(d + 1 if f > 0 else d, dd, slice(0, 1), C, D)
    if m:
        B[n, 0] = 1.0                             # new u[k-1] <- u[k]
        for j in range(1, m):
            A[n + j, n + j - 1] = 1.0             # u[k-j-1] <- u[k-j]
    if average:
        A[n - 1, n - 1] = 0.0                     # v[k+1] = p[k+1] - p[k]: p's row without p itself
        C[0, n - 1] = 1.0 / ts
    return control.ss(A, B, C, D, ts)


def closed_loop_spectral_radius(plant, controller, ts: float, tau: float, sensor: str = SENSORS[0]) -> float:
    """Largest closed-loop pole magnitude of ``C(z)`` with ``ZOH[G e^{-s tau}]``.

    Parameters
    ----------
    plant : control.TransferFunction
        Continuous plant ``G(s)``.
    controller : control.TransferFunction
        Discrete controller ``C(z)`` with ``dt = ts`` (e.g. :meth:`wncs.design.pi.PIGains.tf`).
    ts, tau : float
        Sampling time and loop delay in s.
    sensor : {"sample", "average"}
        What the controller measures (:func:`zoh_delay_equivalent`).
    """
    g = zoh_delay_equivalent(plant, ts, tau, sensor)
    c = control.ss(controller)
    ag, bg, cg, dg = (np.asarray(x, dtype=float) for x in (g.A, g.B, g.C, g.D))
    ac, bc, cc, dc = (np.asarray(x, dtype=float) for x in (c.A, c.B, c.C, c.D))
    if np.any(dg):
        cl = np.asarray(control.feedback(control.series(c, g), 1).A)
    else:
        # u = Cc xc + Dc (r - Cg xg), xc+ = Ac xc + Bc (r - Cg xg), xg+ = Ag xg + Bg u
        cl = np.block([[ag - bg @ dc @ cg, bg @ cc], [-bc @ cg, ac]])
    return float(np.max(np.abs(np.linalg.eigvals(cl))))


def discrete_critical_delay(plant, controller, ts: float, tau_max: float | None = None,
                            step: float | None = None, xtol: float = 1e-7, sensor: str = SENSORS[0]) -> float:
    """Smallest delay (s) at which the sampled PI loop has a pole on ``|z| = 1``.

    Scans ``tau`` upward in steps of ``step`` (default ``Ts/4``) until the
    largest closed-loop pole magnitude of :func:`closed_loop_spectral_radius`
    reaches 1, then bisects (:func:`scipy.optimize.brentq`) inside that step.
    The fractional-delay model is exact, so this is the true sampled-data
    delay margin, not the phase-margin estimate.

    ``sensor`` says what the controller measures (:func:`zoh_delay_equivalent`).

    Returns
    -------
    float
        The critical delay in s; ``0.0`` if unstable without delay, ``inf``
        if stable up to ``tau_max`` (default ``max(10 s, 100 Ts)``).
    """
    ts = _ts(ts)
    step = ts / 4 if step is None else float(step)
    tau_max = max(10.0, 100 * ts) if tau_max is None else float(tau_max)

    def g(t):
        return closed_loop_spectral_radius(plant, controller, ts, t, sensor) - 1.0

    if g(0.0) >= 0:
        return 0.0
    lo = 0.0
    while lo < tau_max:
        hi = min(lo + step, tau_max)
        if g(hi) >= 0:
            return float(scipy.optimize.brentq(g, lo, hi, xtol=xtol))
        lo = hi
    return math.inf


def _plant_matrices(plant):
    """``(A, B, C, D, expm_int)`` of a continuous SISO plant; ``expm_int(h)`` is :func:`_int_expm` at ``h``.

    With distinct, non-zero eigenvalues (every plant in the design range) ``A = V diag(lam) V^-1``
    gives ``e^{A h} = V diag(e^{lam h}) V^-1`` and ``int_0^h e^{A eta} d eta B =
    V diag((e^{lam h} - 1)/lam) V^-1 B`` in closed form, far cheaper than
    :func:`scipy.linalg.expm` per call; otherwise it falls back to that.
    """
    if not isinstance(plant, (control.TransferFunction, control.StateSpace)) or plant.isdtime(strict=True):
        raise WncsError("plant must be a continuous control.TransferFunction or StateSpace")
    sys = control.ss(plant)
    a, b, c, d = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))
    expm_int = None
    if a.shape[0]:
        lam, v = np.linalg.eig(a)
        if np.linalg.cond(v) < 1e8 and np.all(np.abs(lam) > 1e-9 * max(1.0, float(np.max(np.abs(lam))))):
            vi = np.linalg.inv(v)
            vib = vi @ b

            def expm_int(h):
                e = np.exp(lam * h)
                return (v * e) @ vi, ((v * ((e - 1.0) / lam)) @ vib)

    if expm_int is None:
        def expm_int(h):
            return _int_expm(a, b, h)

    def real(pair):
        return tuple(np.real_if_close(x, tol=1e6).real if np.iscomplexobj(x) else x for x in pair)

    return a, b, c, d, (lambda h: real(expm_int(h)))


def _modified_z(matrices, ts: float, tau: float):
    """A vectorised evaluator ``w -> G_tau(e^{j w Ts})`` (see :func:`modified_z_response`)."""
    a, b, c, dd, expm_int = matrices
    n = a.shape[0]
    d, f = _split_delay(tau, ts)
    if n == 0:
        return lambda w: np.full(np.shape(w), complex(dd[0, 0])) * np.exp(-1j * np.asarray(w) * ts * (d + (f > 0)))
    phi, _ = expm_int(ts)
    e0, g0 = expm_int(ts - f)
    _, gf = expm_int(f)
    g1 = e0 @ gf
    # (zI - Phi)^-1 through the eigen-decomposition Phi = V diag(lam) V^-1 (distinct poles: ZOH of a
    # plant with distinct poles), else one solve per frequency
    lam, v = np.linalg.eig(phi)
    use_eig = np.linalg.cond(v) < 1e8
    if use_eig:
        vi = np.linalg.inv(v)
        cv = (c @ v).ravel()
        g0v, g1v = (vi @ g0).ravel(), (vi @ g1).ravel()

    def resp(w):
        w = np.asarray(w, dtype=float)
        z = np.exp(1j * w * ts)
        if use_eig:
            zz = z[..., None]
            out = np.sum(cv * (g0v + g1v / zz) / (zz - lam), axis=-1)
        else:
            m = z[..., None, None] * np.eye(n) - phi
            rhs = g0 + g1 / z[..., None, None]
            out = (c @ np.linalg.solve(m, rhs))[..., 0, 0]
        out = out + dd[0, 0] * (1.0 / z if f > 0 else 1.0)
        return out * z ** -d

    return resp


def modified_z_response(plant, ts: float, tau: float, omega) -> np.ndarray:
    """Frequency response of the exact ZOH equivalent of ``G(s) e^{-s tau}`` at ``z = e^{j w Ts}``.

    The same model as :func:`zoh_delay_equivalent` (``tau = d Ts + f``), evaluated
    directly instead of as an ``n + d + 1``-state system::

        G_tau(z) = z^-d [ C (zI - Phi)^-1 (Gamma0 + Gamma1 z^-1) + D z^-(f > 0) ]

    so the cost does not grow with the delay.

    Parameters
    ----------
    plant : control.TransferFunction or control.StateSpace
        Continuous SISO plant.
    ts, tau : float
        Sampling time and delay, s (``tau >= 0``).
    omega : array_like
        Frequencies, rad/s.
    """
    ts = _ts(ts)
    tau = _gain(tau, "tau")
    if tau < 0:
        raise WncsError(f"tau must be >= 0 s (got {tau!r})")
    return _modified_z(_plant_matrices(plant), ts, tau)(np.atleast_1d(np.asarray(omega, dtype=float)))


def _tf_evaluator(sys):
    num = np.asarray(sys.num[0][0], dtype=float)
    den = np.asarray(sys.den[0][0], dtype=float)
    ts = float(sys.dt)
    return lambda w: np.polyval(num, np.exp(1j * np.asarray(w) * ts)) / np.polyval(den, np.exp(1j * np.asarray(w) * ts))


def _pi_loop_phase_margins(matrices, controller_resp, k_int: int, ts: float, tau: float, grid: np.ndarray):
    """Gain crossovers ``w_i`` of ``C(z) G_tau(z)`` and their unwrapped phase margins (rad)."""
    g = _modified_z(matrices, ts, tau)

    def resp(w):
        return controller_resp(w) * g(w)

    r = resp(grid)
    with np.errstate(divide="ignore"):
        lm = np.log(np.abs(r))
    ph = np.unwrap(np.angle(r))
    base = (np.exp(1j * grid[0] * ts) - 1.0) ** k_int
    asym = -k_int * math.pi / 2 + (0.0 if (r[0] * base).real >= 0 else -math.pi)
    ph = ph + 2 * math.pi * np.round((asym - ph[0]) / (2 * math.pi))
    out = []
    for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        if lm[i + 1] == 0.0:
            continue
        wc = grid[i] if lm[i] == 0.0 else scipy.optimize.brentq(
            lambda x: math.log(abs(complex(resp(x)))), grid[i], grid[i + 1], xtol=1e-12 * grid[i + 1])
        exact = float(np.angle(resp(wc)))
        near = float(np.interp(wc, grid, ph))
        out.append((wc, math.pi + exact + 2 * math.pi * round((near - exact) / (2 * math.pi))))
    return out


def sampled_delay_margin(plant, controller, ts: float, dead_time: float = 0.0, xtol: float = 1e-9,
                         sensor: str = SENSORS[0]) -> float:
    """Extra loop delay (s) at which the sampled PI loop first has a pole on ``|z| = 1``.

    The frequency-domain counterpart of :func:`discrete_critical_delay`, whose
    cost does not grow with the delay. With the total delay ``tau = d Ts + f``
    (``0 <= f < Ts``) the open loop is ``C(z) G_f(z) z^-d`` with ``G_f`` the
    exact modified z-transform (:func:`modified_z_response`). ``z^-d`` has unit
    magnitude, so the gain crossovers ``w_i(f)`` of ``C G_f`` are those of the
    delayed loop, and it reaches -1 when the phase margin ``PM_i(f)`` there is
    used up by ``w_i d Ts``. With ``R(f) = min_i PM_i(f) / (w_i Ts)`` (samples
    of delay the loop still tolerates) the loop is marginally stable at the
    smallest ``tau`` with ``h(tau) = R(f) - d = 0``; ``h`` is continuous in
    ``tau`` (``G_Ts = z^-1 G_0``) and falls by about one per sample, so the root
    is bracketed by a few steps of ``h Ts`` and refined with
    :func:`scipy.optimize.brentq`.

    Parameters
    ----------
    plant : control.TransferFunction
        Continuous plant ``G(s)`` without its dead time.
    controller : control.TransferFunction
        Discrete controller ``C(z)`` (``dt = ts``).
    ts : float
        Sampling time, s.
    dead_time : float
        The plant's own input delay (s), already in the loop; the margin is
        the delay that may be added to it.
    xtol : float
        Absolute tolerance on the delay, s.
    sensor : {"sample", "average"}
        What the controller measures (:func:`zoh_delay_equivalent`). With ``"average"`` the
        plant's response is ``(1 - z^-1)/Ts`` times that of ``G(s)/s`` (the angle), the same model.

    Returns
    -------
    float
        The delay margin in s beyond ``dead_time``: ``0.0`` if the loop is
        unstable with the dead time alone, ``inf`` without a gain crossover
        (``|L| > 1`` or ``< 1`` everywhere, so no delay reaches -1).
    """
    ts = _ts(ts)
    theta = _gain(dead_time, "dead_time")
    if theta < 0:
        raise WncsError(f"dead_time must be >= 0 s (got {theta!r})")
    nyq = math.pi / ts
    grid = np.logspace(math.log10(nyq) - 6, math.log10(nyq), 601)
    grid[-1] = nyq
    average = _check_sensor(sensor) == SENSORS[1]
    matrices = _plant_matrices(plant * control.tf([1.0], [1.0, 0.0]) if average else plant)
    controller = as_loop(controller, "controller")
    c_resp = _tf_evaluator(controller)
    if average:
        c_plain = c_resp

        def c_resp(w):
            return c_plain(w) * (1.0 - np.exp(-1j * np.asarray(w) * ts)) / ts
    k_int = _count_integrators(controller)

    def h(tau):
        d = int(math.floor(tau / ts + 1e-12))
        f = max(tau - d * ts, 0.0)
        pms = _pi_loop_phase_margins(matrices, c_resp, k_int, ts, f, grid)
        if not pms:
            return math.inf
        return min(pm / (w * ts) for w, pm in pms) - d

    if closed_loop_spectral_radius(plant, controller, ts, theta, sensor) >= 1.0 - 1e-12:
        return 0.0          # unstable (or marginal, e.g. a plant zero cancelling the integrator) already
    h0 = h(theta)
    if math.isinf(h0):
        return math.inf
    if h0 <= 0:
        return 0.0
    lo, hlo = theta, h0
    for _ in range(200):
        hi = lo + max(0.9 * hlo * ts, 1e-6 * ts) if hlo < 0.5 else lo + 0.45 * ts
        hhi = h(hi)
        if hhi <= 0:
            root = scipy.optimize.brentq(h, lo, hi, xtol=xtol)
            return float(root - theta)
        lo, hlo = hi, hhi
        if hlo > 1.0:   # far away: jump by the linear estimate, keeping half a sample in hand
            jump = (hlo - 0.5) * ts
            hj = h(lo + jump)
            if hj > 0:
                lo, hlo = lo + jump, hj
    raise WncsError("the delay margin search did not converge; check the plant and the gains")


# ---------------------------------------------------------------------------
# Nyquist and polar plots (fig. 5.1-5.11)
# ---------------------------------------------------------------------------

@dataclass
class NyquistCurve:
    """Positive-frequency curve of ``L(jw) e^{-j w tau}`` for one delay.

    Attributes
    ----------
    delay_s : float
    omega : numpy.ndarray
        rad/s, ascending (starts at 0 for a loop without integrator).
    response : numpy.ndarray of complex
    phase_margin_deg : float
    crossover_rad_s : numpy.ndarray
        The gain crossovers (rad/s).
    """

    delay_s: float
    omega: np.ndarray
    response: np.ndarray
    phase_margin_deg: float
    crossover_rad_s: np.ndarray


@dataclass
class NyquistPlots:
    """Result of :func:`plot_nyquist`: the PNGs written and the curve data."""

    files: list
    overlay: Path
    curves: list


def _plot_grid(loop, tau: float, extra=()) -> np.ndarray:
    """Frequencies dense enough that ``w tau`` moves < 0.02 rad per step."""
    if _is_discrete(loop):
        w_hi = math.pi / loop.dt
    else:
        w = _grid(loop, per_decade=50)
        mag = np.abs(loop_response(loop, w))
        big = np.nonzero(mag >= 0.02 * min(1.0, float(np.max(mag))))[0]
        w_hi = float(w[big[-1]]) if big.size else float(w[-1])
        w_hi = min(max(w_hi, 10 * float(w[0])), float(w[-1]))
    integ = _count_integrators(loop) > 0
    w_lo = w_hi * 1e-5 if integ else 0.0
    parts = [np.logspace(math.log10(w_hi) - 5, math.log10(w_hi), 1001)]
    n_lin = int(min(200000, max(200, math.ceil(w_hi * tau / 0.02))))
    parts.append(np.linspace(w_lo, w_hi, n_lin))
    parts.append(np.asarray(extra, dtype=float))   # the gain crossovers lie on the curve
    if not integ:
        parts.append([0.0])
    om = np.unique(np.concatenate(parts))
    if _is_discrete(loop):
        om = om[om <= math.pi / loop.dt]
    return om[om >= w_lo]


def nyquist_curve(loop, tau: float) -> NyquistCurve:
    """Data of one polar plot: ``L(jw) e^{-j w tau}`` for ``w >= 0``.

    The delay-free response comes from python-control
    (:func:`control.frequency_response`); the delay factor is applied here.
    """
    loop = as_loop(loop)
    tau = float(_check_delays([tau])[0])
    wc, _ = gain_crossovers(loop)
    om = _plot_grid(loop, tau, wc)
    resp = loop_response(loop, om, tau)
    pm = float(phase_margin_vs_delay(loop, [tau])[0])
    return NyquistCurve(tau, om, resp, pm, wc)


def _savefig_atomic(fig, path: Path) -> None:
    atomic_savefig(fig, path, dpi=110)


def _decorate(ax, lim):
    t = np.linspace(0, 2 * math.pi, 361)
    ax.plot(np.cos(t), np.sin(t), ":", color="0.5", lw=0.8, label="unit circle")
    ax.plot([-1], [0], "r+", ms=12, mew=2, label="-1+j0")
    ax.axhline(0, color="0.8", lw=0.6)
    ax.axvline(0, color="0.8", lw=0.6)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    ax.grid(True, lw=0.3)


def _fmt_pm(pm):
    return "no gain crossover" if math.isinf(pm) else f"PM = {pm:.2f} deg"


def plot_nyquist(loop, delays: Sequence[float], outdir, name: str = "L") -> NyquistPlots:
    """Nyquist (a) and polar (b) plots for each delay, and an overlay (fig. 5.1-5.11).

    Parameters
    ----------
    loop : control.TransferFunction
        Open loop without the delay.
    delays : sequence of float
        Delays in s.
    outdir : str or Path
        Folder for ``nyquist_<i>_tau<delay>s.png`` and ``polar_overlay.png``
        (created if missing; each PNG is rendered to a temporary file in the
        folder and renamed over the target).
    name : str
        Label of the loop in titles.

    Returns
    -------
    NyquistPlots
    """
    # the object-oriented API renders through Agg without touching pyplot state; deferred: matplotlib adds
    # 0.3-0.9 s (measured) to `wncs design` and `wncs margins`, which plot only when asked
    from matplotlib.figure import Figure

    loop = as_loop(loop)
    d = np.atleast_1d(_check_delays(delays))
    if d.size == 0:
        raise WncsError("give at least one delay to plot")
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise WncsError(f"plot folder {outdir} is a file; give a folder")
    curves = [nyquist_curve(loop, float(t)) for t in d]
    files = []
    for i, cv in enumerate(curves):
        fin = np.abs(cv.response[np.isfinite(cv.response)])
        lim = 1.15 * max(1.5, min(float(np.max(fin)) if fin.size else 1.5, 5.0))
        fig = Figure(figsize=(11, 5.2))
        axa, axb = fig.subplots(1, 2)
        axa.plot(cv.response.real, cv.response.imag, "b-", lw=1, label="w > 0")
        axa.plot(cv.response.real, -cv.response.imag, "b--", lw=0.8, label="w < 0")
        _decorate(axa, lim)
        axa.set_title(f"(a) Nyquist plot, tau = {cv.delay_s:g} s")
        axb.plot(cv.response.real, cv.response.imag, "b-", lw=1)
        _decorate(axb, lim)
        for wc in cv.crossover_rad_s:
            p = complex(loop_response(loop, wc, cv.delay_s))
            axb.plot([0, p.real], [0, p.imag], "g-", lw=0.8)
            axb.plot([p.real], [p.imag], "go", ms=4)
        axb.set_title(f"(b) polar plot, {_fmt_pm(cv.phase_margin_deg)}")
        axb.text(0.02, 0.02, _fmt_pm(cv.phase_margin_deg), transform=axb.transAxes)
        axa.legend(loc="upper right", fontsize=7)
        fig.suptitle(f"{name}(jw) e^(-jw tau), tau = {cv.delay_s:g} s")
        path = outdir / f"nyquist_{i:02d}_tau{cv.delay_s:g}s.png"
        _savefig_atomic(fig, path)
        files.append(path)
    fig = Figure(figsize=(7, 7))
    ax = fig.subplots()
    lim = 1.15 * 1.5
    for cv in curves:
        ax.plot(cv.response.real, cv.response.imag, lw=0.9, label=f"tau = {cv.delay_s:g} s ({_fmt_pm(cv.phase_margin_deg)})")
    _decorate(ax, lim)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"Polar plot of {name}(jw) e^(-jw tau) for different delays")
    overlay = outdir / "polar_overlay.png"
    _savefig_atomic(fig, overlay)
    return NyquistPlots(files, overlay, curves)
