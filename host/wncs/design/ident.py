"""System identification of the DC motor (thesis section 2.4, eq. 2.7-2.16 and 2.25).

From a logged experiment (PWM duty in, encoder speed out; read by :mod:`wncs.design.iddata`, whose
``Data``, ``load_csv`` and ``make_data`` this module re-exports) this module fits

* discrete ARX models by linear least squares (eq. 2.8-2.16, :func:`arx`), and
* continuous transfer functions by output-error nonlinear least squares, like
  MATLAB's ``tfest`` which the thesis used (2.4.7, :func:`tfest`),

scores them with the percentage fit of eq. 2.25 and picks the order with the
rule of 2.4.10 (:func:`select_order`). Models are reported in the data's
engineering units (PWM counts -> rps or rpm, seconds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from wncs.design.iddata import MIN_SAMPLES, UNEVEN_TOLERANCE, Data, load_csv, make_data
from wncs.design.units import SPEED_UNITS
from wncs.errors import WncsError
from wncs.registry import MODEL_FULL_SCALE, OrderRule

__all__ = [
    "Data",
    "Scaling",
    "ArxModel",
    "TfModel",
    "load_csv",
    "make_data",
    "normalise",
    "percent_fit",
    "arx",
    "tfest",
    "validate",
    "candidate_fits",
    "select_order",
    "bic",
    "n_parameters",
    "ORDER_RULES",
    "to_plant_json",
    "plausibility",
    "uncertainty_table",
    "PLAUSIBLE_TOP_RPS",
    "Z95",
    "format_tf",
    "MIN_SAMPLES",
    "UNEVEN_TOLERANCE",
    "ORDER_RULE_POINTS",
    "POLE_LIMIT",
]

#: tfest order 2: no pole faster than this many radians per sample period (|s| ts <= 50).
POLE_LIMIT = 50.0
#: Section 2.4.10: fits within this many percentage points count as "similar".
ORDER_RULE_POINTS = 2.0

# ---------------------------------------------------------------------------
# normalisation and fit (eq. 2.7, 2.25)
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Scaling:
    """The min-max normalisation of eq. 2.7, ``xn = (x - x_min) / (x_max - x_min)``.

    For a constant signal (``x_max == x_min``, e.g. the input of a single step)
    eq. 2.7 is undefined; the scaling then falls back to ``x_min = 0``,
    ``x_max = |x|`` (or 1 for an all-zero signal) and records that.
    """

    x_min: float
    x_max: float

    @property
    def span(self):
        """``x_max - x_min``."""
        return self.x_max - self.x_min

    def apply(self, x):
        """Normalise: eq. 2.7."""
        return (np.asarray(x, dtype=float) - self.x_min) / self.span

    def undo(self, xn):
        """Undo eq. 2.7: ``x = xn (x_max - x_min) + x_min``."""
        return np.asarray(xn, dtype=float) * self.span + self.x_min


def normalise(x):
    """Normalise ``x`` to 0..1 with eq. 2.7; returns ``(xn, Scaling)``."""
    x = np.asarray(x, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise WncsError("cannot normalise an empty or non-finite signal")
    lo, hi = float(x.min()), float(x.max())
    if hi == lo:
        lo, hi = 0.0, (abs(hi) or 1.0)
    s = Scaling(lo, hi)
    return s.apply(x), s


_minmax = normalise  # tfest's ``normalise`` flag shadows the function


def percent_fit(y, yhat):
    """Percentage fit of eq. 2.25: ``100 (1 - ||yhat - y|| / ||y - mean(y)||)``."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.shape != yhat.shape:
        raise WncsError(f"percent_fit: y and yhat differ in length ({y.size} vs {yhat.size})")
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        raise WncsError("percent_fit: the measured output is constant, so eq. 2.25 is undefined")
    return float(100.0 * (1.0 - np.linalg.norm(yhat - y) / den))


# ---------------------------------------------------------------------------
# ARX (eq. 2.8-2.16)
# ---------------------------------------------------------------------------


@dataclass
class ArxModel:
    """``A(q) y(t) = B(q) u(t) + e(t)`` (eq. 2.8).

    Attributes
    ----------
    na, nb, nk : int
        Orders and input delay (samples).
    a : numpy.ndarray
        ``[1, a_1, ..., a_na]``, coefficients of ``q^0 .. q^-na`` (eq. 2.9).
    b : numpy.ndarray
        ``[0]*nk + [b_1, ..., b_nb]``, coefficients of ``q^0 .. q^-(nk+nb-1)`` (eq. 2.10).
    theta : numpy.ndarray
        ``[a_1..a_na, b_1..b_nb]`` of eq. 2.16.
    """

    na: int
    nb: int
    nk: int
    a: np.ndarray
    b: np.ndarray
    theta: np.ndarray

    def predict(self, u, y):
        """One-step-ahead prediction ``-a_1 y(t-1) - ... + b_1 u(t-nk) + ...`` (eq. 2.12 without e).

        Samples before the data start are taken as 0.
        """
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        return scipy.signal.lfilter(self.b, [1.0], u) - scipy.signal.lfilter(np.r_[0.0, self.a[1:]], [1.0], y)

    def simulate(self, u):
        """Free-run simulation ``y = B(q)/A(q) u`` (eq. 2.11) from rest."""
        return scipy.signal.lfilter(self.b, self.a, np.asarray(u, dtype=float))


def _int_arg(name, v, lo):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise WncsError(f"{name} must be an integer >= {lo} (got {v!r})")
    return int(v)


def arx(u, y, na, nb, nk) -> ArxModel:
    """Fit an ARX(na, nb, nk) model by linear least squares (eq. 2.12-2.16).

    The regressor rows are ``[-y(t-1) .. -y(t-na), u(t-nk) .. u(t-nk-nb+1)]``
    for every ``t`` whose regressors lie inside the data, and
    ``theta = argmin ||y - Phi theta||^2`` (eq. 2.16), solved with
    ``numpy.linalg.lstsq`` (an orthogonal factorisation rather than the
    normal equations of eq. 2.16, which square the condition number).
    """
    na = _int_arg("na", na, 0)
    nb = _int_arg("nb", nb, 0)
    nk = _int_arg("nk", nk, 0)
    if na + nb == 0:
        raise WncsError("arx needs na + nb >= 1")
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise WncsError("arx: u and y must be 1-D arrays of the same length")
    start = max(na, nk + nb - 1, 0)
    n = y.size - start
    if n < na + nb:
        raise WncsError(f"arx: {y.size} samples are too few for ARX({na},{nb},{nk})")
    cols = [-y[start - i: y.size - i] for i in range(1, na + 1)]
    cols += [u[start - nk - j: u.size - nk - j] for j in range(nb)]
    phi = np.column_stack(cols)
    theta = np.linalg.lstsq(phi, y[start:], rcond=None)[0]
    a = np.r_[1.0, theta[:na]]
    b = np.r_[np.zeros(nk), theta[na:]]
    return ArxModel(na, nb, nk, a, b, theta)


# ---------------------------------------------------------------------------
# continuous output-error fit (2.4.7, like MATLAB tfest)
# ---------------------------------------------------------------------------


def _charpoly(M):
    """Characteristic polynomial ``det(zI - M)`` (closed form up to 2x2, else ``numpy.poly``)."""
    n = M.shape[0]
    if n == 1:
        return np.array([1.0, -M[0, 0]])
    if n == 2:
        return np.array([1.0, -(M[0, 0] + M[1, 1]), M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]])
    return np.poly(M)


def _ss_num(Phi, g, r, d, den):
    """Numerator of ``r^T (zI - Phi)^-1 g + d`` over ``den = det(zI - Phi)`` (as ``scipy.signal.ss2tf``)."""
    return _charpoly(Phi - np.outer(g, r)) + (d - 1.0) * den


class _Sim:
    """Exact sampled response of ``c^T-numerator / den`` behind an input delay, free initial state.

    The plant is the controllable canonical realisation of ``scipy.signal.tf2ss``
    (``A`` companion of ``den``, ``B = e_1``, ``y = c^T x`` with ``c`` the
    numerator coefficients), so the output is linear in ``c``. With the
    delay ``d = m ts + f`` (``0 <= f < ts``) the input seen over
    ``[k ts, (k+1) ts)`` is ``u[k-m-1]`` for the first ``f`` s and ``u[k-m]``
    after. ``[x; q]`` with ``q' = x`` is propagated exactly over the two
    pieces (ZOH, ``scipy.linalg.expm`` of the augmented matrix), giving

    ``x[k+1] = Phi x[k] + G1 u[k-m] + G2 u[k-m-1]``.

    ``sensor="sample"``: ``y[k] = c^T x[k]``, the speed at the sample instant.
    ``sensor="average"``: ``y[k] = c^T q / ts`` over ``[(k-1) ts, k ts]``, the
    mean speed over the period that just ended, which is what encoder counts
    over each sampling period measure (thesis 2.3.3):
    ``y[k] = c^T (Cbar x[k-1] + D1 u[k-1-m] + D2 u[k-2-m])``.

    Inputs before the record are taken equal to ``u[0]``; with ``average`` the
    first output (the period before the first sample, driven by an input the
    record does not hold) is left out of every fit (``skip = 1``).

    ``forced_basis(u)`` (N x n) holds the zero-state responses of the output
    rows, so the forced output is ``forced_basis(u) @ c``; ``O`` (N x n) is a
    basis of the free responses (rows ``r^T Phi^k`` of the numerator-1 output
    ``r``), so every free response is ``O @ beta``; :meth:`x0_of` converts
    ``beta`` to the initial state for a given ``c`` (the state at the first
    sample for ``sample``, one period before it for ``average``).
    """

    def __init__(self, den, ts, delay, n_samples, sensor="average"):
        den = np.asarray(den, dtype=float)
        n = den.size - 1
        A = np.zeros((n, n))
        A[0, :] = -den[1:]
        A[1:, :-1] += np.eye(n - 1)
        m = int(math.floor(delay / ts + 1e-9))
        f = delay - m * ts
        if f < 1e-9 * ts:
            f = 0.0

        def step(h):  # augmented [x; q; u] with q' = x, u' = 0
            M = np.zeros((2 * n + 1, 2 * n + 1))
            M[:n, :n] = A * h
            M[n:2 * n, :n] = np.eye(n) * h
            M[0, 2 * n] = h
            E = scipy.linalg.expm(M)
            return E[: 2 * n, : 2 * n], E[: 2 * n, 2 * n]

        Pb, Gub = step(ts - f)  # the part of the period driven by the newer input
        if f > 0.0:
            Pa, Ga = step(f)
            P, Gua = Pb @ Pa, Pb @ Ga
        else:
            P, Gua = Pb, np.zeros(2 * n)
        Phi, G1, G2 = P[:n, :n], Gub[:n], Gua[:n]
        if sensor == "average":
            Cbar, D1, D2, m = P[n:, :n] / ts, Gub[n:] / ts, Gua[n:] / ts, m + 1
        elif sensor == "sample":
            Cbar, D1, D2 = np.eye(n), np.zeros(n), np.zeros(n)
        else:
            raise WncsError(f"sensor must be 'average' or 'sample' (got {sensor!r})")
        self.n, self.m, self.Phi, self.Cbar = n, m, Phi, Cbar
        self.skip = 1 if sensor == "average" else 0
        self.a = _charpoly(Phi)
        self._b1 = [_ss_num(Phi, G1, Cbar[j], D1[j], self.a) for j in range(n)]
        self._b2 = [_ss_num(Phi, G2, Cbar[j], D2[j], self.a) for j in range(n)] if f > 0.0 else None
        r = Cbar[n - 1]
        delta = np.zeros(n_samples)
        delta[0] = 1.0
        # free response to x0 = e_j: the impulse response of (Phi, Phi e_j, r, r_j)
        self.O = np.column_stack([
            scipy.signal.lfilter(_ss_num(Phi, Phi[:, j], r, r[j], self.a), self.a, delta) for j in range(n)
        ])
        self.Obs_r = self._obs(r)

    def _obs(self, row):
        rows, v = [], np.asarray(row, dtype=float)
        for _ in range(self.n):
            rows.append(v)
            v = v @ self.Phi
        return np.array(rows)

    def forced_basis(self, u, cols=None):
        """``Y[:, cols]``: forced responses (zero initial state) of the output rows ``cols``."""
        u = np.asarray(u, dtype=float)

        def shift(j):
            if j == 0:
                return u
            return np.r_[np.full(min(j, u.size), u[0]), u[: max(u.size - j, 0)]]

        cols = range(self.n) if cols is None else cols
        u1 = shift(self.m)
        u2 = shift(self.m + 1) if self._b2 is not None else None
        out = []
        for j in cols:
            y = scipy.signal.lfilter(self._b1[j], self.a, u1)
            if u2 is not None:
                y = y + scipy.signal.lfilter(self._b2[j], self.a, u2)
            out.append(y)
        return np.column_stack(out)

    def beta_of(self, c, x0):
        """Free-response coordinates of the initial state ``x0`` for numerator ``c``."""
        return np.linalg.lstsq(self.Obs_r, self._obs(np.asarray(c) @ self.Cbar) @ x0, rcond=None)[0]

    def x0_of(self, c, beta):
        """Initial state (realisation ``tf2ss``) of numerator ``c`` with free response ``O @ beta``."""
        return np.linalg.lstsq(self._obs(np.asarray(c) @ self.Cbar), self.Obs_r @ beta, rcond=None)[0]

    def output(self, u, c, x0=None, y=None):
        """Output for numerator ``c``; initial state ``x0``, or estimated from ``y`` if given.

        Returns ``(yhat, x0)``.
        """
        c = np.asarray(c, dtype=float)
        yu = self.forced_basis(u) @ c
        if y is not None:
            k = self.skip
            beta = scipy.linalg.lstsq(self.O[k:], (y - yu)[k:])[0]
            x0 = self.x0_of(c, beta)
        else:
            x0 = np.zeros(self.n) if x0 is None else np.asarray(x0, dtype=float)
            beta = self.beta_of(c, x0)
        return yu + self.O @ beta, x0


def _c_of(num, n):
    """The ``tf2ss`` output row ``c`` of a strictly proper numerator over a degree-``n`` den."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    if num.size > n:
        raise WncsError("model numerator must have lower degree than the denominator (strictly proper)")
    return np.r_[np.zeros(n - num.size), num]


@dataclass
class TfModel:
    """A continuous transfer function identified from data (engineering units).

    Attributes
    ----------
    order : int
        Number of poles.
    num, den : numpy.ndarray
        ``G(s) = num/den``, descending powers of s, ``den`` monic; input
        ``units["input"]`` -> output ``units["output"]``.
    input_delay : float
        Input (transport) delay in s.
    ts : float
        Sampling period of the estimation data (s).
    x0 : numpy.ndarray
        Estimated initial state of the estimation data, in the realisation
        ``scipy.signal.tf2ss(num, den)`` (driven by the input in its units).
    fit_percent : float
        Fit on the estimation data, eq. 2.25.
    scaling_u, scaling_y : Scaling
        Normalisation (eq. 2.7) applied during the fit.
    units : dict
        ``{"input": ..., "output": ..., "time": "s"}``.
    zero : bool
        Whether the numerator has a free zero.
    sensor : str
        ``"average"`` (speed averaged over each period, the encoder) or
        ``"sample"`` (speed at the sample instants); see :class:`_Sim`.
    source : dict
        Where the estimation data came from (file, samples, ts, time unit).
    nfev : int
        Residual evaluations of the optimiser.
    uncertainty : dict
        Standard errors of the fit (:func:`_uncertainty`): ``gain`` (output units per input unit), and
        ``time_constant`` (order 1) and ``input_delay`` (if estimated) in s.
    """

    order: int
    num: np.ndarray
    den: np.ndarray
    input_delay: float
    ts: float
    x0: np.ndarray
    fit_percent: float
    scaling_u: Scaling
    scaling_y: Scaling
    units: dict
    zero: bool = False
    sensor: str = "average"
    source: dict = field(default_factory=dict)
    nfev: int = 0
    uncertainty: dict = field(default_factory=dict)

    @property
    def gain(self):
        """Static gain ``G(0)``."""
        return float(self.num[-1] / self.den[-1])

    @property
    def time_constant(self):
        """``tau`` of ``K/(tau s + 1)`` for a first-order model, else None."""
        if self.order != 1:
            return None
        return float(1.0 / self.den[-1])

    @property
    def poles(self):
        """Poles of ``G(s)`` (rad/s)."""
        return np.roots(self.den)

    def in_units(self, output):
        """The same model with the output in ``"rps"``, ``"rpm"`` (x60 per rps) or ``"rad/s"`` (x 2 pi)."""

        cur = self.units.get("output", "rps")
        if output == cur:
            return self
        factors = SPEED_UNITS
        if output not in factors or cur not in factors:
            raise WncsError(f"cannot convert a model in {cur} to {output}; use {', '.join(SPEED_UNITS)}")
        k = factors[output] / factors[cur]
        unc = dict(self.uncertainty)
        if "gain" in unc:
            unc["gain"] = unc["gain"] * k
        # the state is driven by the input alone (y = c^T x), so x0 is unchanged
        return replace(self, num=self.num * k, units={**self.units, "output": output}, uncertainty=unc)

    def response(self, data, x0="estimate"):
        """Simulated output on ``data`` (at its own ``ts``).

        Parameters
        ----------
        data : Data
        x0 : "estimate", "zero" or array
            Initial state: the least-squares estimate from ``data.y``
            (default), rest, or given (realisation ``tf2ss(num, den)``).

        Returns
        -------
        (yhat, x0)
        """
        sim = _Sim(self.den, data.ts, self.input_delay, len(data), self.sensor)
        c = _c_of(self.num, self.order)
        if isinstance(x0, str):
            if x0 == "estimate":
                return sim.output(data.u, c, y=data.y)
            return sim.output(data.u, c)
        return sim.output(data.u, c, x0=x0)

    def __str__(self):
        s = f"G(s) = {format_tf(self.num, self.den)}"
        if self.input_delay:
            s += f" * exp(-{self.input_delay:.4g} s)"
        return s


def format_tf(num, den, digits=4):
    """``"4.159 / (s + 3.888)"``-style text of a transfer function."""

    def poly(p):
        p = np.asarray(p, dtype=float)
        deg = p.size - 1
        terms = []
        for i, c in enumerate(p):
            k = deg - i
            if c == 0 and p.size > 1:
                continue
            mag = f"{abs(c):.{digits}g}"
            var = "" if k == 0 else ("s" if k == 1 else f"s^{k}")
            txt = var if (var and mag == "1") else (f"{mag} {var}".strip() if var else mag)
            terms.append(("-" if c < 0 else "+", txt))
        if not terms:
            return "0"
        out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
        for sign, txt in terms[1:]:
            out += f" {sign} {txt}"
        return out

    n, d = poly(num), poly(den)
    n = f"({n})" if len(np.atleast_1d(num)) > 1 else n
    return f"{n} / ({d})"


def _init_poles(order, u, y, ts):
    """Starting poles from ARX(1,1,1) / ARX(2,2,1) (eq. 2.8-2.16) mapped to continuous time.

    A discrete pole ``z`` of the ZOH model is ``exp(s ts)``, so ``s = ln(z)/ts``
    (exact inverse). Order 1 returns ``[tau]``; order 2 ``[a1, a0]`` of
    ``s^2 + a1 s + a0``, from ARX(2,2,1) when its poles map to a stable
    continuous pair, and always also the ARX(1,1,1) pole with one 10x faster.
    """
    z1 = -arx(u, y, 1, 1, 1).a[1]
    tau = -ts / math.log(z1) if 0.0 < z1 < 1.0 else 5.0 * ts
    if order == 1:
        return [np.array([tau])]
    p1, p2 = 1.0 / tau, 10.0 / tau
    starts = [np.array([p1 + p2, p1 * p2])]
    zs = np.roots(arx(u, y, 2, 2, 1).a)
    if np.all((np.abs(zs) < 1.0) & (np.abs(zs) > 0.0)) and not np.any((np.abs(zs.imag) < 1e-12) & (zs.real <= 0)):
        a = np.real(np.poly(np.log(zs.astype(complex)) / ts))
        if a[1] > 0 and a[2] > 0:
            starts.append(a[1:])
    return starts


def _check_data(data, what="data"):
    if not isinstance(data, Data):
        raise WncsError(f"{what} must be a wncs.design.ident.Data (use load_csv or make_data)")
    if len(data) < MIN_SAMPLES:
        raise WncsError(f"{what}: only {len(data)} samples; identification needs at least {MIN_SAMPLES}")
    if np.ptp(data.y) == 0:
        raise WncsError(f"{data.source}: the output {data.names.get('output', 'y')!r} is constant; "
                        "the experiment must move the motor")


def tfest(data, order=1, input_delay=False, normalise=True, zero=False, sensor="average") -> TfModel:
    """Fit a continuous transfer function by output-error least squares (2.4.7, like ``tfest``).

    Order 1: ``K / (tau s + 1)``, parameters ``K, tau``; order 2:
    ``(b1 s + b0) / (s^2 + a1 s + a0)`` with ``b1 = 0`` unless ``zero``. The
    model is simulated by exact ZOH discretisation at ``data.ts`` (see
    :class:`_Sim`) from an initial state estimated with the other parameters
    (the recording may start mid-transient), optionally behind an input delay
    (fractional samples allowed), and ``sum (yhat - y)^2`` is minimised with
    ``scipy.optimize.least_squares`` (trust region, stable-pole bounds),
    starting from ARX(1,1,1) / ARX(2,2,1) (eq. 2.8-2.16) mapped to continuous
    time. The minimisation is separable (variable projection): the output
    is linear in the numerator and the initial state, so for each trial
    denominator (``tau``; ``a1, a0``) and delay these are solved exactly by
    linear least squares, and ``least_squares`` searches only the poles and
    the delay. The minimiser is that of the joint output-error problem; it is
    faster and does not depend on starting values of ``K`` or ``x0``.

    With ``normalise`` input and output are scaled by eq. 2.7 during the fit
    and the result is mapped back to engineering units. Because the model
    ``y = G u`` has no offset term, the offsets of eq. 2.7 cancel exactly and
    the normalisation amounts to fitting ``G_n = G span_u / span_y`` on
    ``u / span_u`` with residuals in units of ``span_y``: it changes the
    conditioning, not the minimiser.

    Parameters
    ----------
    data : Data
    order : {1, 2}
    input_delay : bool
        Also estimate an input delay (0 .. min(50 samples, N/4)).
    normalise : bool
        Apply eq. 2.7 during the fit.
    zero : bool
        Order 2 only: a numerator zero.
    sensor : {"average", "sample"}
        How ``y`` relates to the speed. ``"average"`` (default): the mean
        speed over the sampling period that ended at each sample, which is
        what encoder counts over the period are (thesis 2.3.3, and the
        simulator :func:`wncs.sim.plant.simulate_experiment`). ``"sample"``: the
        speed at the sample instant, MATLAB ``tfest``'s assumption; on
        averaged data it over-estimates ``tau`` by about ``ts/2``
        (deliberate difference from the thesis' tool).

    Returns
    -------
    TfModel
        With ``fit_percent`` on the estimation data (eq. 2.25).
    """
    _check_data(data)
    if order not in (1, 2) or isinstance(order, bool):
        raise WncsError(f"model order must be 1 or 2 (got {order!r})")
    if zero and order != 2:
        raise WncsError("a numerator zero needs order 2")
    if sensor not in ("average", "sample"):
        raise WncsError(f"sensor must be 'average' or 'sample' (got {sensor!r})")
    if normalise:
        su = _minmax(data.u)[1]
        sy = _minmax(data.y)[1]
    else:
        su = sy = Scaling(0.0, 1.0)
    u = data.u / su.span
    y = data.y / sy.span
    ts = data.ts
    N = len(data)
    n = order
    max_delay = min(50.0, N / 4.0)  # samples
    # which numerator coefficients (tf2ss output row c) are free: b0, and b1 with a zero
    free_c = [n - 1] if not zero else [0, 1]
    skip = 1 if sensor == "average" else 0  # as _Sim.skip
    if order == 1:
        lo, hi = [1e-3 * ts], [np.inf]  # tau
    else:
        # stable poles, none faster than POLE_LIMIT/ts (it would decay by e^-50 within one
        # sample: invisible in the data, and it keeps the optimiser from running off)
        pmax = POLE_LIMIT / ts
        lo, hi = [0.0, 0.0], [2.0 * pmax, pmax * pmax]  # a1, a0
    if input_delay:
        lo, hi = lo + [0.0], hi + [max_delay]  # delay in samples
    lo, hi = np.array(lo), np.array(hi)

    def den_delay(q):
        den = np.array([1.0, 1.0 / q[0]]) if order == 1 else np.array([1.0, q[0], q[1]])
        return den, (q[-1] * ts if input_delay else 0.0)

    def solve(q):
        """Variable projection: for the poles (and delay) ``q`` the numerator and the
        initial state enter linearly and are solved exactly."""
        den, d = den_delay(q)
        sim = _Sim(den, ts, d, N, sensor)
        psi = np.column_stack([sim.forced_basis(u, free_c), sim.O])
        k = sim.skip
        theta = scipy.linalg.lstsq(psi[k:], y[k:], lapack_driver="gelsy")[0]
        return sim, theta, psi[k:] @ theta - y[k:], psi[k:]

    def residual(q):
        try:
            r = solve(q)[2]
        except (np.linalg.LinAlgError, ValueError):
            return np.full(N - skip, 1e6)
        return r if np.all(np.isfinite(r)) else np.full(N - skip, 1e6)

    starts = []
    for q0 in _init_poles(order, u, y, ts):
        q0 = np.clip(q0, lo[: q0.size], hi[: q0.size] * 0.99)
        for dl in ([0.0, 0.5, 1.0, 2.0, 4.0, 8.0] if input_delay else [None]):
            if dl is None:
                starts.append(q0)
            elif dl <= max_delay:
                starts.append(np.r_[q0, dl])
    costs = [float(np.sum(residual(q) ** 2)) for q in starts]
    q0 = starts[int(np.argmin(costs))]
    res = scipy.optimize.least_squares(residual, q0, bounds=(lo, hi), x_scale="jac", method="trf")
    sim, theta, _, _ = solve(res.x)
    den, delay = den_delay(res.x)
    if delay < 1e-6 * ts:   # the optimiser's rounding off the bound at 0: no delay
        delay = 0.0
    c_n = np.zeros(n)
    c_n[free_c] = theta[: len(free_c)]
    beta_n = theta[len(free_c):]
    # back to engineering units: y = span_y y_s, u = span_u u_s
    c = c_n * sy.span / su.span
    beta = beta_n * sy.span
    yhat = (sim.forced_basis(u) @ c_n + sim.O @ beta_n) * sy.span
    x0 = sim.x0_of(c, beta)
    num = np.trim_zeros(c, "f") if np.any(c) else np.zeros(1)
    fit = percent_fit(data.y[sim.skip:], yhat[sim.skip:])
    src = {"data": data.source, "samples": N, "ts": ts, "time_unit_detected": data.time_unit_detected}
    unc = _uncertainty(solve, res.x, theta, order, zero, input_delay, ts, sy.span / su.span)
    return TfModel(order, num, den, float(delay), ts, x0, fit, su, sy, dict(data.units), zero, sensor, src,
                   int(res.nfev), unc)


def _uncertainty(solve, q, theta, order, zero, input_delay, ts, scale):
    """Standard errors of a :func:`tfest` fit: the covariance ``s^2 (J^T J)^-1`` of all its parameters (the
    poles and delay ``q``, the numerator and the initial state ``theta``; J by central differences in ``q``
    and exactly in ``theta``, s^2 the residual variance with the parameters' degrees of freedom taken off),
    carried to the gain, the time constant and the delay by their gradients (the delta method).

    It takes the residuals as white: those of whole encoder counts are correlated from sample to sample,
    so the figures are a lower bound; a parameter on a bound (a zero delay) gets its one-sided spread.
    """
    _, _, r, psi = solve(q)
    cols = []
    for i in range(q.size):   # the prediction's change with q_i, theta held
        h = 1e-6 * max(abs(q[i]), 1e-3)
        qp, qm = q.copy(), q.copy()
        qp[i] += h
        qm[i] = max(q[i] - h, 0.0)
        cols.append((solve(qp)[3] @ theta - solve(qm)[3] @ theta) / (qp[i] - qm[i]))
    J = np.column_stack(cols + [psi])
    dof = max(J.shape[0] - J.shape[1], 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(J.T @ J)
    nq = q.size
    c_n = theta[0]   # order 1: the numerator c
    out = {}
    ib = nq + (1 if zero else 0)
    if order == 1:
        tau = q[0]
        g = np.zeros(J.shape[1])
        g[0] = c_n * scale          # K = c tau, c = c_n scale
        g[ib] = tau * scale
        out["gain"] = float(np.sqrt(max(g @ cov @ g, 0.0)))
        out["time_constant"] = float(np.sqrt(max(cov[0, 0], 0.0)))
    else:
        a0 = q[1]
        b0 = theta[1 if zero else 0] * scale
        g = np.zeros(J.shape[1])
        g[1] = -b0 / a0 ** 2        # K = b0 / a0
        g[ib] = scale / a0
        out["gain"] = float(np.sqrt(max(g @ cov @ g, 0.0)))
    if input_delay:
        out["input_delay"] = float(np.sqrt(max(cov[nq - 1, nq - 1], 0.0)) * ts)
    return out


def _model_for(model, data):
    if not isinstance(model, TfModel):
        raise WncsError("model must be a wncs.design.ident.TfModel (from tfest)")
    if model.units.get("input") != data.units.get("input"):
        raise WncsError(f"{data.source}: input is in {data.units.get('input')} but the model's in "
                        f"{model.units.get('input')}; use data with the same input units")
    return model.in_units(data.units.get("output", "rps"))


def validate(model, data) -> float:
    """Fit (eq. 2.25) of ``model`` on validation ``data``.

    The model is simulated at the validation data's own ``ts`` from the
    initial state that best explains that data (estimated by linear least
    squares, as for the estimation data). An rps/rpm difference between
    model and data is converted.
    """
    _check_data(data, "validation data")
    m = _model_for(model, data)
    yhat, _ = m.response(data)
    k = 1 if m.sensor == "average" else 0  # as _Sim.skip
    return percent_fit(data.y[k:], yhat[k:])


def candidate_fits(models, validation=None):
    """``[(model, fit_percent)]``: validation fits, or estimation fits without validation data."""
    models = list(models)
    if not models:
        raise WncsError("no candidate models to select from")
    return [(m, validate(m, validation) if validation is not None else m.fit_percent) for m in models]


#: The order rules of :func:`select_order`
ORDER_RULES = tuple(OrderRule)


def n_parameters(model):
    """The parameters a :func:`tfest` fit estimated: the poles, the numerator, the initial state and the
    delay if it was estimated (``uncertainty`` says)."""
    poles_num_state = 3 if model.order == 1 else 5   # tau, K, x0; a1, a0, b0, x0 (2)
    return poles_num_state + (1 if model.zero else 0) + (1 if "input_delay" in model.uncertainty else 0)


def bic(model):
    """The Bayesian information criterion of a fit on its estimation data, up to a constant common to
    every fit of the same data: ``N ln(SSR) + p ln N`` with ``SSR`` proportional to ``(1 - fit/100)^2``
    (eq. 2.25 divides the residual norm by the same ``||y - mean y||`` for every model)."""
    n = max(int(model.source.get("samples") or 0) - (1 if model.sensor == "average" else 0), 1)
    rel = max(1.0 - model.fit_percent / 100.0, 1e-12)
    return 2.0 * n * math.log(rel) + n_parameters(model) * math.log(n)


def select_order(models, validation=None, rule=OrderRule.BIC):
    """Pick the model order.

    ``rule`` (:class:`wncs.registry.OrderRule`) ``bic`` (default): the lowest Bayesian information criterion (:func:`bic`) on the estimation
    data, which takes a higher order only when its better fit outweighs ``ln N`` per parameter: on data
    of a second-order motor with whole encoder counts it takes the second order, on a first-order motor's
    the first. ``thesis``: section 2.4.10, the fits (eq. 2.25; on ``validation`` if given, else on
    the estimation data) compared, and among those within :data:`ORDER_RULE_POINTS` (2) percentage
    points of the best the lowest order wins ("similar fitting ... from complexity point of view G(s) is
    better"); it keeps a first order with a delay for a second-order motor whose fits differ by less.

    Returns
    -------
    (TfModel, str)
        The chosen model and a printable table of the fits.
    """
    if rule not in ORDER_RULES:
        raise WncsError(f"order rule must be one of {', '.join(ORDER_RULES)} (got {rule!r})")
    fits = candidate_fits(models, validation)
    if rule == OrderRule.THESIS:
        best = max(f for _, f in fits)
        similar = [(m, f) for m, f in fits if f >= best - ORDER_RULE_POINTS]
        chosen = min(similar, key=lambda mf: (mf[0].order, -mf[1]))[0]
    else:
        chosen = min(models, key=lambda m: (bic(m), m.order))
    kind = "validation" if validation is not None else "estimation"
    lines = [f"{'order':>5}  {'fit % (' + kind + ')':>20}  {'est. fit %':>10}  {'BIC':>10}  model"]
    b0 = min(bic(m) for m, _ in fits)
    for m, f in fits:
        mark = " <- chosen" if m is chosen else ""
        lines.append(f"{m.order:>5}  {f:>20.2f}  {m.fit_percent:>10.2f}  {bic(m) - b0:>+10.1f}  {m}{mark}")
    if rule == OrderRule.THESIS:
        lines.append(f"rule (thesis 2.4.10): fits within {ORDER_RULE_POINTS:g} points -> the lower order")
    else:
        lines.append("rule: the lowest BIC (N ln SSR + p ln N on the estimation data; --order-rule thesis for 2.4.10)")
    return chosen, "\n".join(lines)


#: The speeds a DC servo motor's model may reach at full duty before :func:`plausibility` warns (rps):
#: 3 rpm to 300,000 rpm (wider than any DC servo motor: what lies outside is a unit or a scale mixed up)
PLAUSIBLE_TOP_RPS = (0.05, 5000.0)


def plausibility(model, data, full_scale=MODEL_FULL_SCALE):
    """Warnings for an identified model that no real motor of this kind has (one line each, empty if none).

    A top speed ``K full_scale`` (in rps) outside :data:`PLAUSIBLE_TOP_RPS` (a unit or a scale mixed up:
    rad/s taken for rps, counts for speed); a pole faster than half the sampling rate or slower than a third
    of the record (neither can be told from the data); an input delay longer than a tenth of the record.
    """
    out = []
    top = abs(model.in_units("rps").gain) * full_scale if data.units.get("input") == "pwm" else None
    lo, hi = PLAUSIBLE_TOP_RPS
    if top is not None and not lo <= top <= hi:
        out.append(f"K = {model.in_units('rps').gain:.4g} rps/count is {top:.4g} rps ({top * 60:.4g} rpm) at full duty, "
                   f"outside {lo:g}-{hi:g} rps of a DC servo motor: check the speed column's unit (--output-units) "
                   "and scale (--slots for encoder counts)")
    span = float(data.t[-1] - data.t[0]) if len(data) > 1 else 0.0
    for p in np.atleast_1d(model.poles):
        if p.real >= 0:
            continue
        tc = 1.0 / abs(p.real)
        if tc < data.ts / 2:
            out.append(f"a time constant of {tc * 1000:.3g} ms is below half the {data.ts * 1000:g} ms sample "
                       "period: the data cannot show it; sample faster or fit --order 1")
        elif span > 0 and tc > span / 3:
            out.append(f"a time constant of {tc:.3g} s is more than a third of the {span:.3g} s record: the data "
                       "cannot show it settle; record longer")
    if span > 0 and model.input_delay > span / 10:
        out.append(f"the input delay {model.input_delay * 1000:.3g} ms is longer than a tenth of the {span:.3g} s "
                   "record: record longer, or check the time column")
    return out


def to_plant_json(model, validation_fit=None, candidates=(), validation_source=None):
    """The ``plant.json`` document of docs/formats.md for ``model``.

    Parameters
    ----------
    model : TfModel
    validation_fit : float, optional
        Fit on validation data; becomes ``fit_percent`` (else the estimation fit).
    candidates : sequence of (TfModel, float)
        All orders tried and their fits (as from :func:`candidate_fits`).
    validation_source : str, optional
        Name of the validation data file.
    """
    doc = {
        "wncs_plant": 1,
        "order": int(model.order),
        "num": [float(c) for c in model.num],
        "den": [float(c) for c in model.den],
    }
    if model.order == 1:
        doc["gain"] = model.gain
        doc["time_constant"] = model.time_constant
    doc.update({
        "input_delay": float(model.input_delay),
        "fit_percent": float(validation_fit if validation_fit is not None else model.fit_percent),
        "fit_estimation_percent": float(model.fit_percent),
        "units": {"input": model.units.get("input", "pwm"), "output": model.units.get("output", "rps"), "time": "s"},
        "normalisation": {"u_min": model.scaling_u.x_min, "u_max": model.scaling_u.x_max,
                          "y_min": model.scaling_y.x_min, "y_max": model.scaling_y.x_max},
        "source": {"data": model.source.get("data"), "validation": validation_source,
                   "samples": model.source.get("samples"), "ts": model.source.get("ts"),
                   "time_unit_detected": model.source.get("time_unit_detected")},
        "candidates": [{"order": int(m.order), "fit_percent": float(f)} for m, f in candidates],
        "uncertainty": uncertainty_table(model),
    })
    return doc


#: The two-sided 95 % point of the normal distribution (the intervals of :func:`uncertainty_table`)
Z95 = 1.959963984540054


def uncertainty_table(model):
    """``{name: {"value", "std", "ci95": [lo, hi]}}`` of the gain, the time constant (order 1) and the
    input delay (if estimated): the model's standard errors (``TfModel.uncertainty``) and their 95 %
    intervals, value +- Z95 std (a delay's interval starts at 0)."""
    values = {"gain": model.gain, "time_constant": model.time_constant, "input_delay": model.input_delay}
    out = {}
    for name, std in model.uncertainty.items():
        v = values[name]
        lo = v - Z95 * std
        out[name] = {"value": float(v), "std": float(std),
                     "ci95": [float(max(lo, 0.0) if name == "input_delay" else lo), float(v + Z95 * std)]}
    return out
