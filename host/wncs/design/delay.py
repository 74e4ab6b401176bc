"""Rational approximations of the loop delay and their Tustin discretisation.

Thesis sections 4.4-4.5 and 4.8.2: the pure delay :math:`e^{-\\tau s}` is
replaced by one of the second-order series of Table 4.2 (or kept exact as a
ring buffer), and the series is discretised with the bilinear (Tustin)
transform so that the Smith predictor can run it as a difference equation
whose coefficients depend on the *online* RTT estimate ``tau``.

Conventions
-----------
* A series is given in the normalised variable :math:`x = s\\tau` as two
  coefficient arrays in **ascending** powers of ``x`` (``b[k]`` multiplies
  ``x**k``), denominators normalised to ``den[0] = 1``.
* Discrete models are coefficients of :math:`z^0, z^{-1}, z^{-2}, \\dots`
  (``docs/formats.md``), normalised to ``den[0] = 1``.
* ``tau`` and ``ts`` are in seconds.

Where the code deliberately differs from the thesis
---------------------------------------------------
* The Pade, Product and Laguerre coefficients are derived here (Table 4.2
  prints them rounded, e.g. 0.0833 for 1/12).
* The thesis's closed forms (eq. 4.12, 4.19, 4.20) hard-wire ``2/Ts = 100``
  (Ts = 0.02 s); here every discrete coefficient is a polynomial in
  :math:`A = 2\\tau/T_s`, valid for any sampling period.
* Eq. 4.20 (second-order Pade) is misprinted in the thesis; see
  ``docs/thesis-errata.md`` and ``tests/design/test_delay.py``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import scipy.interpolate
import scipy.linalg
import scipy.signal
from numpy.polynomial import Polynomial
from numpy.polynomial import polynomial as P

from wncs.errors import WncsError
from wncs.registry import SERIES_DELAY_MODELS, DelayModel

__all__ = [
    "THESIS_ISE_HORIZON",
    "THESIS_ISE_TAUS",
    "series",
    "continuous",
    "tustin_matrix",
    "tustin_polynomials",
    "discrete",
    "step_ise",
    "ise_table",
]

#: Delays of Table 4.3 (s).
THESIS_ISE_TAUS = (0.04, 0.12, 0.24, 0.30, 1.0)
#: Simulation horizon (s) of Table 4.3, inferred from its Marshall row: the
#: Marshall step response oscillates for ever, so its ISE grows as
#: ``2*T + tau*(1 - sin 4 + sin(8 T/tau)/4)``; the tau = 1 s entry (41.88)
#: gives T = 20 s (see ``tests/design/test_delay.py::test_horizon_inferred_from_marshall_row``).
THESIS_ISE_HORIZON = 20.0

#: Largest exact delay, in samples, that ``discrete('exact', ...)`` realises.
MAX_EXACT_SAMPLES = 100_000


# --------------------------------------------------------------------------- checks
def _kind(kind: str, order) -> tuple[str, int]:
    if not isinstance(kind, str) or kind.lower() not in DelayModel.values():
        raise WncsError(f"unknown delay model {kind!r}; use one of {', '.join(DelayModel)}")
    kind = DelayModel(kind.lower())
    if kind == DelayModel.PADE:
        order = 2 if order is None else order
        if order not in (1, 2):
            raise WncsError(f"Pade order must be 1 or 2 (got {order!r})")
    else:
        if order not in (None, 2):
            raise WncsError(f"order {order!r} applies only to the pade model; {kind} is fixed (omit the order)")
        order = 2
    return kind, int(order)


def _seconds(value, name: str, allow_zero: bool) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WncsError(f"{name} must be a number of seconds (got {value!r})") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise WncsError(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0 s (got {value!r})")
    return v


# --------------------------------------------------------------------------- series
def _exp_taylor(order: int, scale: float) -> Polynomial:
    """Taylor polynomial of ``exp(scale * x)`` up to ``x**order``."""
    return Polynomial([scale**k / math.factorial(k) for k in range(order + 1)])


@lru_cache(maxsize=None)
def _series(kind: str, order: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    if kind == DelayModel.PADE:
        # [n/n] Pade approximant of the Taylor series of exp(-x) (Table 4.2, row 1).
        taylor = [(-1.0) ** k / math.factorial(k) for k in range(2 * order + 1)]
        p, q = scipy.interpolate.pade(taylor, order, order)
        num, den = p.coeffs[::-1], q.coeffs[::-1]  # poly1d is descending; we use ascending
    elif kind == DelayModel.PRODUCT:
        # e^{-x} = e^{-x/2} / e^{x/2}, each half its 2nd-order Taylor polynomial (Table 4.2).
        num, den = _exp_taylor(2, -0.5).coef, _exp_taylor(2, 0.5).coef
    elif kind == DelayModel.LAGUERRE:
        # Two cascaded first-order Pade sections of tau/2 (Table 4.2): [(1 - x/4)/(1 + x/4)]^2.
        n1, d1 = _series(DelayModel.PADE, 1)
        half = Polynomial([0.0, 0.5])
        num = (Polynomial(n1)(half) ** 2).coef
        den = (Polynomial(d1)(half) ** 2).coef
    elif kind == DelayModel.MARSHALL:  # published constants, Table 4.2
        num, den = [1.0, 0.0, -0.0625], [1.0, 0.0, 0.0625]
    elif kind == DelayModel.PAYNTER:  # published constants, Table 4.2
        num, den = [1.0], [1.0, 1.0, 0.405]
    elif kind == DelayModel.DFR:  # published constants (direct frequency response fit), Table 4.2
        num, den = [1.0, -0.49, 0.0954], [1.0, 0.49, 0.0954]
    else:  # pragma: no cover - guarded by _kind
        raise AssertionError(kind)
    num, den = np.asarray(num, float), np.asarray(den, float)
    num, den = num / den[0], den / den[0]
    return tuple(num), tuple(den)


def series(kind: str, order: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of a delay series of Table 4.2 in ``x = s*tau``.

    Parameters
    ----------
    kind : {'pade', 'marshall', 'product', 'laguerre', 'paynter', 'dfr'}
        The series. Pade, Product and Laguerre are derived from the Taylor
        series of ``exp`` (Pade via :func:`scipy.interpolate.pade`; Product
        as ``e^{-x/2}/e^{x/2}`` with 2nd-order Taylor halves, giving 1/2, 1/8;
        Laguerre as two first-order Pade sections of ``tau/2``, giving
        1/2, 1/16). Marshall, Paynter and DFR are published constants
        (Table 4.2).
    order : {1, 2}, optional
        Pade order (default 2). Other series are second order only.

    Returns
    -------
    num, den : ndarray
        Ascending powers of ``x``; ``den[0] = 1``.
    """
    kind, order = _kind(kind, order)
    if kind == DelayModel.EXACT:
        raise WncsError("the exact delay is not a rational series; use discrete('exact', tau, ts) or a series kind")
    num, den = _series(kind, order)
    return np.array(num), np.array(den)


def continuous(kind: str, tau: float, order: int | None = None):
    """The continuous approximation ``G_d(s)`` of ``e^{-tau s}`` (Table 4.2).

    Parameters
    ----------
    kind : str
        A series of :data:`wncs.registry.SERIES_DELAY_MODELS`.
    tau : float
        Delay (s), >= 0; ``tau = 0`` gives the identity.
    order : {1, 2}, optional
        Pade order.

    Returns
    -------
    control.TransferFunction
        Substitutes ``x = s*tau`` into :func:`series`.
    """
    import control  # deferred: python-control adds 1-5 s; gen-firmware imports this module and never needs it

    num, den = series(kind, order)
    tau = _seconds(tau, "tau", allow_zero=True)
    if tau == 0:
        return control.tf([1.0], [1.0])
    scale = tau ** np.arange(max(len(num), len(den)))
    return control.tf((num * scale[: len(num)])[::-1], (den * scale[: len(den)])[::-1])


# --------------------------------------------------------------------------- Tustin
@lru_cache(maxsize=None)
def _tustin_matrix(n: int) -> tuple[tuple[int, ...], ...]:
    rows = []
    for k in range(n + 1):
        col = P.polymul(P.polypow([1, -1], k), P.polypow([1, 1], n - k))
        rows.append(np.rint(col).astype(np.int64))
    return tuple(map(tuple, np.array(rows).T))  # [j][k]


def tustin_matrix(n: int) -> np.ndarray:
    """Integer matrix ``M[j, k] = [(1 - q)^k (1 + q)^(n - k)]_j``, ``q = z^-1``.

    With ``s = (2/Ts)(1 - q)/(1 + q)`` (eq. 4.5-4.7) and ``x = s*tau = A (1 - q)/(1 + q)``,
    ``A = 2 tau / Ts``, a polynomial ``sum_k b_k x^k`` times ``(1 + q)^n`` is
    ``sum_j q^j sum_k b_k M[j, k] A^k``.

    Parameters
    ----------
    n : int
        Order of the series.

    Returns
    -------
    ndarray of int64, shape (n + 1, n + 1)
    """
    return np.array(_tustin_matrix(int(n)), dtype=np.int64)


def tustin_polynomials(kind: str, order: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Tustin coefficients of a series as polynomials in ``A = 2 tau / Ts``.

    Generalises eq. 4.12, 4.19 and 4.20 (which hard-wire ``2/Ts = 100``) to any
    sampling period: the coefficient of ``z^-j`` is
    ``c_j(A) = sum_k P[j, k] A^k`` with ``P[j, k] = b_k M[j, k]``
    (:func:`tustin_matrix`). This is what the code generator renders and the
    controller evaluates online when ``tau`` changes.

    Parameters
    ----------
    kind : str
        A series of :data:`wncs.registry.SERIES_DELAY_MODELS`.
    order : {1, 2}, optional
        Pade order.

    Returns
    -------
    num_poly, den_poly : ndarray, shape (n + 1, n + 1)
        Row ``j`` = coefficient of ``z^-j``, column ``k`` = coefficient of
        ``A^k``. Not normalised: divide both by ``den_poly[0] @ A**k`` (which
        is ``den(A) > 0``).
    """
    num, den = series(kind, order)
    n = max(len(num), len(den)) - 1
    m = tustin_matrix(n)
    bn = np.zeros(n + 1)
    bn[: len(num)] = num
    bd = np.zeros(n + 1)
    bd[: len(den)] = den
    return m * bn[None, :], m * bd[None, :]


def _exact_discrete(tau: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    d = tau / ts
    if abs(d - round(d)) <= 1e-9 * max(1.0, d):  # tau an integer number of samples
        d = float(round(d))
    if d > MAX_EXACT_SAMPLES:
        raise WncsError(f"tau/ts = {d:.0f} samples is too long for an exact delay (max {MAX_EXACT_SAMPLES}); use a series model")
    lo, frac = int(math.floor(d)), d - math.floor(d)
    num = np.zeros(lo + (2 if frac > 0 else 1))
    num[lo] = 1.0 - frac
    if frac > 0:
        num[lo + 1] = frac
    return num, np.array([1.0])


def discrete(kind: str, tau: float, ts: float, order: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Discrete delay model ``G_d(z)`` at sampling period ``ts``.

    Series kinds: Tustin discretisation (eq. 4.4-4.7, 4.12, 4.19, 4.20)
    evaluated from :func:`tustin_polynomials` at ``A = 2 tau / ts``.
    ``kind='exact'``: ``z^-d`` with fractional ``d = tau / ts`` realised as
    linear interpolation between ``z^-floor(d)`` and ``z^-ceil(d)`` -- the
    ring buffer of the C Smith predictor (``docs/formats.md``); not a Tustin
    model.

    Parameters
    ----------
    kind : str
        A :class:`wncs.registry.DelayModel` (or its name).
    tau : float
        Delay (s), >= 0. ``tau = 0`` returns the identity (``num = [1, 0, ...]``,
        same length as for ``tau > 0``; the Tustin form would otherwise keep
        a cancelled double pole at ``z = -1``).
    ts : float
        Sampling period (s), > 0.
    order : {1, 2}, optional
        Pade order.

    Returns
    -------
    num, den : ndarray
        Coefficients of ``z^0, z^-1, ...``, ``den[0] = 1``. Unit DC gain.
    """
    kind, order = _kind(kind, order)
    tau = _seconds(tau, "tau", allow_zero=True)
    ts = _seconds(ts, "ts", allow_zero=False)
    if kind == DelayModel.EXACT:
        return _exact_discrete(tau, ts)
    pn, pd = tustin_polynomials(kind, order)
    if tau == 0:
        one = np.zeros(pn.shape[0])
        one[0] = 1.0
        return one, one.copy()
    a = 2.0 * tau / ts
    num = np.array([P.polyval(a, row) for row in pn])
    den = np.array([P.polyval(a, row) for row in pd])
    with np.errstate(all="ignore"):
        num, den = num / den[0], den / den[0]
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise WncsError(f"tau / ts = {tau:g} s / {ts:g} s is too large a ratio for the {kind} series' Tustin "
                        "coefficients to be numbers; use a shorter delay or a longer sampling period")
    return num, den


# --------------------------------------------------------------------------- ISE (Table 4.3)
def _vanloan_gram(f: np.ndarray, c: np.ndarray, h: float) -> np.ndarray:
    """``int_0^h e^{F' s} c' c e^{F s} ds`` by Van Loan's block exponential."""
    n = f.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -f.T
    m[:n, n:] = np.outer(c, c)
    m[n:, n:] = f
    e = scipy.linalg.expm(m * h)
    return e[n:, n:].T @ e[:n, n:]


def step_ise(kind: str, tau: float, horizon: float = THESIS_ISE_HORIZON, order: int | None = None) -> float:
    """ISE between a series' unit-step response and the exact delayed step (eq. 4.3).

    ``ISE = int_0^T (y(t) - H(t - tau))^2 dt`` computed exactly (no time
    grid): in normalised time ``u = t/tau`` the step response is the output
    of the augmented system ``z' = F z``, ``z = [x; 1]``, so the ISE over each
    piece is a quadratic form in ``z`` with a Gramian from Van Loan's matrix
    exponential. The discontinuity of the exact step at ``t = tau`` is a piece
    boundary, and ``ISE(tau) = tau * int_0^{T/tau} g(u)^2 du``.

    Parameters
    ----------
    kind : str
        A series of :data:`wncs.registry.SERIES_DELAY_MODELS`.
    tau : float
        Delay (s), >= 0.
    horizon : float
        Final time ``T`` of eq. 4.3 (s), > 0.
    order : {1, 2}, optional
        Pade order.

    Returns
    -------
    float
        ISE (s).
    """
    num, den = series(kind, order)
    tau = _seconds(tau, "tau", allow_zero=True)
    horizon = _seconds(horizon, "horizon", allow_zero=False)
    if tau == 0:
        return 0.0
    a, b, c, d = scipy.signal.tf2ss(num[::-1], den[::-1])
    n = a.shape[0]
    f = np.zeros((n + 1, n + 1))
    f[:n, :n] = a
    f[:n, n:] = b
    z0 = np.zeros(n + 1)
    z0[n] = 1.0
    c_before = np.append(c.ravel(), d.item())  # error y - 0 for u < 1
    c_after = c_before - np.eye(n + 1)[n]  # error y - 1 for u > 1
    u_end = horizon / tau
    total = 0.0
    h1 = min(1.0, u_end)
    total += z0 @ _vanloan_gram(f, c_before, h1) @ z0
    if u_end > 1.0:
        z = scipy.linalg.expm(f) @ z0
        span = u_end - 1.0
        steps = int(math.floor(span))
        if steps:
            w = _vanloan_gram(f, c_after, 1.0)
            phi = scipy.linalg.expm(f)
            for _ in range(steps):
                total += z @ w @ z
                z = phi @ z
        rest = span - steps
        if rest > 0:
            total += z @ _vanloan_gram(f, c_after, rest) @ z
    return float(tau * total)


def ise_table(
    taus=THESIS_ISE_TAUS, horizon: float = THESIS_ISE_HORIZON, kinds=SERIES_DELAY_MODELS
) -> dict[str, tuple[float, ...]]:
    """Table 4.3 recomputed: ISE of each series for each delay.

    Parameters
    ----------
    taus : sequence of float
        Delays (s).
    horizon : float
        Final time of eq. 4.3 (s); default :data:`THESIS_ISE_HORIZON`.
    kinds : sequence of str
        Series (second-order Pade for ``'pade'``).

    Returns
    -------
    dict
        ``{kind: (ise at taus[0], ise at taus[1], ...)}``.
    """
    return {k: tuple(step_ise(k, t, horizon) for t in taus) for k in kinds}
