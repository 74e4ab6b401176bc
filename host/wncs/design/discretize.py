"""Discretisation of the continuous plant model (thesis 2.5-2.6.1, eq. 2.38-2.44).

A discrete transfer function is carried as :class:`DiscreteTF`: coefficients in
ascending powers of ``z^-1`` with ``den[0] = 1`` (the ``plant_discrete`` block of
``design.json``, docs/formats.md)::

    G(z) = (b0 + b1 z^-1 + ... + bn z^-n) / (1 + a1 z^-1 + ... + an z^-n)

``num`` and ``den`` always have the same length ``n + 1`` (``num`` is padded
with zeros), so they are also the coefficients of descending powers of ``z``.

Every method is delegated to :func:`control.sample_system` (python-control
0.10.2, which supports all five: ``zoh``, ``bilinear``/``tustin``, ``euler``,
``backward_diff`` and ``matched``); nothing here is a hand-written
discretisation. :func:`zoh_expansion` spells out the thesis's own derivation
(eq. 2.41-2.43) with :func:`scipy.signal.residue`, as an independent check of
the ZOH result and to locate the thesis's arithmetic slips.

Thesis disagreements established here (see ``tests/design/test_discretize.py``):

* eq. 2.44 ``G(z) = 0.0831/(z - 0.92)`` is not the ZOH discretisation the
  thesis derives; ZOH gives ``0.0800/(z - 0.9252)``. The published numbers are
  forward Euler, ``0.0832/(z - 0.9222)`` (:func:`which_method`).
* eq. 2.43's second term ``14.03 z/(z - 0.92)`` should be
  ``1.0697 z/(z - 0.9252)``: the residue of ``4.159/(s (s + 3.888))`` at
  ``s = -3.888`` is ``-4.159/3.888 = -1.0697``.
* the DC gain of eq. 2.44 is ``0.0831/(1 - 0.92) = 1.039``, not the plant's
  ``1.0697`` (eq. 2.27), which every exact discretisation preserves.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Sequence

import control
import numpy as np
import scipy.signal

from wncs.errors import WncsError
from wncs.registry import Discretisation

__all__ = [
    "METHODS",
    "DiscreteTF",
    "MethodMatch",
    "ZohTerm",
    "c2d",
    "as_discrete",
    "which_method",
    "zoh_expansion",
]

#: wncs method name -> python-control ``sample_system`` method name.
METHODS: dict[str, str] = {m: m.control_method for m in Discretisation}


def _coeffs(v, what: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise WncsError(f"{what} must be a list of numbers (got {v!r})") from None
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise WncsError(f"{what} must be a non-empty list of finite numbers (got {v!r})")
    return a


def _check_ts(ts) -> float:
    if isinstance(ts, bool) or not isinstance(ts, (int, float, np.floating)) or not math.isfinite(ts) or ts <= 0:
        raise WncsError(f"sampling time ts must be a finite number of seconds > 0 (got {ts!r})")
    return float(ts)


def _continuous(num, den) -> tuple[np.ndarray, np.ndarray]:
    num = np.trim_zeros(_coeffs(num, "continuous num"), "f")
    den = np.trim_zeros(_coeffs(den, "continuous den"), "f")
    if den.size == 0:
        raise WncsError("continuous den must not be all zeros; give the plant's characteristic polynomial")
    if num.size == 0:
        raise WncsError("continuous num must not be all zeros; the plant would have no gain")
    if num.size > den.size:
        raise WncsError(
            f"continuous plant is improper (num degree {num.size - 1} > den degree {den.size - 1}); "
            "give num and den in descending powers of s"
        )
    return num, den


@dataclass(frozen=True)
class DiscreteTF:
    """A SISO discrete transfer function in powers of ``z^-1``.

    Parameters
    ----------
    num, den : sequence of float
        Coefficients of ``z^0, z^-1, ...``. ``den[0]`` must be non-zero; both
        are normalised so that ``den[0] = 1`` and padded to the same length.
    ts : float
        Sampling time, s.
    method : str or None
        How it was obtained (``zoh``, ``tustin``, ...), or None if given.
    """

    num: tuple
    den: tuple
    ts: float
    method: str | None = None

    def __post_init__(self):
        num = _coeffs(self.num, "discrete num")
        den = _coeffs(self.den, "discrete den")
        if den[0] == 0:
            raise WncsError("discrete den[0] (the z^0 coefficient) must be non-zero; give den as 1, a1, a2, ...")
        n = max(num.size, den.size)
        num = np.pad(num, (0, n - num.size)) / den[0]
        den = np.pad(den, (0, n - den.size)) / den[0]
        # drop common trailing zeros (a factor z^-k that cancels)
        while n > 1 and num[-1] == 0 and den[-1] == 0:
            num, den, n = num[:-1], den[:-1], n - 1
        object.__setattr__(self, "num", tuple(float(x) for x in num))
        object.__setattr__(self, "den", tuple(float(x) for x in den))
        object.__setattr__(self, "ts", _check_ts(self.ts))

    @classmethod
    def from_control(cls, sys, method: str | None = None) -> "DiscreteTF":
        """Convert a discrete SISO :class:`control.TransferFunction` (or LTI system)."""
        if not isinstance(sys, control.LTI) or not sys.issiso():
            raise WncsError("expected a SISO python-control system for the discrete plant")
        if not sys.isdtime(strict=True) or sys.dt is True:
            raise WncsError("the plant must be discrete with a numeric sampling time; discretise it with c2d()")
        tf = control.tf(sys)
        num = np.trim_zeros(np.atleast_1d(np.asarray(tf.num[0][0], dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(tf.den[0][0], dtype=float)), "f")
        if num.size > den.size:
            raise WncsError("the discrete plant is non-causal (num degree > den degree)")
        # descending powers of z -> powers of z^-1: left-pad num to the order
        num = np.pad(num, (den.size - num.size, 0)) if num.size else np.zeros(den.size)
        return cls(tuple(num), tuple(den), float(sys.dt), method)

    @property
    def order(self) -> int:
        """Number of poles ``n``."""
        return len(self.den) - 1

    @property
    def dc_gain(self) -> float:
        """``G(z = 1) = sum(num) / sum(den)``; ``inf`` for a pole at ``z = 1``."""
        d = math.fsum(self.den)
        n = math.fsum(self.num)
        if d == 0:
            return math.copysign(math.inf, n) if n else math.nan
        return n / d

    @property
    def poles(self) -> np.ndarray:
        """Poles in the z-plane."""
        return np.roots(self.den) if self.order else np.array([])

    @property
    def strictly_proper(self) -> bool:
        """True if ``b0 = 0`` (the output does not depend on the same-sample input)."""
        return self.num[0] == 0

    def as_control(self) -> control.TransferFunction:
        """The same system as a :class:`control.TransferFunction` with ``dt = ts``."""
        return control.tf(list(self.num), list(self.den), self.ts)

    def __call__(self, z):
        """Evaluate ``G(z)`` at complex ``z``."""
        zi = np.asarray(z, dtype=complex) ** -1
        return np.polyval(self.num[::-1], zi) / np.polyval(self.den[::-1], zi)

    def to_dict(self) -> dict:
        """The ``plant_discrete`` block of ``design.json``."""
        return {"method": self.method, "num": list(self.num), "den": list(self.den)}


def as_discrete(plant, ts: float | None = None) -> DiscreteTF:
    """Accept a :class:`DiscreteTF`, a discrete python-control system or a ``(num, den)`` pair.

    ``(num, den)`` pairs are in powers of ``z^-1`` and need ``ts``. If ``ts``
    is given with a system that has its own sampling time, the two must agree.
    """
    if isinstance(plant, DiscreteTF):
        out = plant
    elif isinstance(plant, control.LTI):
        out = DiscreteTF.from_control(plant)
    elif isinstance(plant, (tuple, list)) and len(plant) == 2:
        if ts is None:
            raise WncsError("a (num, den) discrete plant needs its sampling time ts")
        out = DiscreteTF(plant[0], plant[1], ts)
    else:
        raise WncsError(f"cannot use {type(plant).__name__} as a discrete plant; pass a DiscreteTF from c2d()")
    if ts is not None and not math.isclose(_check_ts(ts), out.ts, rel_tol=1e-9):
        raise WncsError(f"the plant was discretised at ts = {out.ts} s but ts = {ts} s was asked; discretise it again at {ts} s")
    return out


def c2d(num: Sequence[float], den: Sequence[float], ts: float, method: str = Discretisation.ZOH,
        input_delay: float = 0.0, sensor: str = "sample") -> DiscreteTF:
    """Discretise ``G(s) = num(s)/den(s)`` at sampling time ``ts`` (thesis eq. 2.40-2.44).

    Parameters
    ----------
    num, den : sequence of float
        Continuous plant, descending powers of ``s`` (``plant.json``).
    ts : float
        Sampling time, s.
    method : {'zoh', 'tustin', 'euler', 'backward', 'matched'}
        ``zoh``: step invariant, ``G(z) = (1 - z^-1) Z[G(s)/s]`` (eq. 2.41,
        what the thesis intends); ``tustin``: ``s = 2/Ts (z-1)/(z+1)``;
        ``euler``: forward difference ``s = (z-1)/Ts``; ``backward``:
        ``s = (z-1)/(z Ts)``; ``matched``: poles and finite zeros mapped by
        ``z = exp(s Ts)`` and the DC gain matched (python-control's variant
        adds no zeros at ``z = -1`` for zeros at infinity).
    input_delay : float
        The plant's dead time ``theta`` (s, ``>= 0``, ``plant.json``'s
        ``input_delay``), ZOH only: ``G(s) e^{-s theta}`` is sampled exactly.
        A whole number ``d`` of samples multiplies the ZOH model by ``z^-d``;
        a fraction of a sample gives the modified z-transform
        (:func:`wncs.design.stability.zoh_delay_equivalent`), one more order.
    sensor : {"sample", "average"}
        ZOH only. ``"average"``: the output is the mean over the period before each sample, the
        speed an encoder node computes from the counts of one period (the model its loop closes:
        ``(1 - z^-1)/Ts`` times the ZOH model of ``G(s)/s``, one order more, no pole at ``z = 1``).

    Returns
    -------
    DiscreteTF

    Notes
    -----
    All methods are :func:`control.sample_system`; the thesis's eq. 2.44 is
    not ZOH but forward Euler (module docstring).
    """
    if method not in METHODS:
        raise WncsError(f"unknown discretisation method {method!r}; use one of " + ", ".join(METHODS))
    ts = _check_ts(ts)
    num, den = _continuous(num, den)
    sysc = control.tf(list(num), list(den))
    if method == Discretisation.MATCHED and den.size > 1 and np.any(np.isclose(np.roots(den), 0.0, atol=1e-12)):
        raise WncsError("the matched method cannot map a pole at s = 0 (its DC gain is infinite); use zoh or tustin")
    try:
        sysd = control.sample_system(sysc, ts, method=METHODS[method])
    except (ValueError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
        raise WncsError(f"cannot discretise the plant with {method}: {exc}; try zoh") from None
    out = DiscreteTF.from_control(sysd, method)
    if not (all(map(math.isfinite, out.num)) and all(map(math.isfinite, out.den))):
        raise WncsError(f"discretising with {method} gave non-finite coefficients; use zoh")
    theta = input_delay
    if isinstance(theta, bool) or not isinstance(theta, (int, float, np.floating)) or not math.isfinite(theta) or theta < 0:
        raise WncsError(f"input_delay (the plant's dead time) must be a number of seconds >= 0 (got {theta!r})")
    average = sensor == "average"
    if sensor not in ("sample", "average"):
        raise WncsError(f"sensor must be 'sample' or 'average' (got {sensor!r})")
    if theta == 0 and not average:
        return out
    if method != Discretisation.ZOH:
        what = f"a plant dead time (input_delay = {theta:g} s)" if theta else "an averaging sensor"
        raise WncsError(f"{what} needs discretization = \"zoh\" (got {method!r})")
    r = theta / ts
    if abs(r - round(r)) < 1e-9 and not average:
        d = int(round(r))
        return DiscreteTF((0.0,) * d + out.num, out.den + (0.0,) * d, ts, method)
    from wncs.design.stability import zoh_delay_equivalent  # deferred: stability imports this module (a cycle)

    with warnings.catch_warnings():
        # the buffered-input states give exact zero coefficients that come out as round-off; cleaned below
        warnings.filterwarnings("ignore", message="Badly conditioned filter coefficients")
        tf = control.ss2tf(zoh_delay_equivalent(sysc, ts, float(theta), sensor))
    num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
    dent = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    scale = max(np.max(np.abs(num)), 1e-300)
    num = np.where(np.abs(num) < 1e-12 * scale, 0.0, num)
    dent = np.where(np.abs(dent) < 1e-12 * np.max(np.abs(dent)), 0.0, dent)
    # the buffered inputs are poles at z = 0: keep them (the predictor's model is a delay line)
    num = np.pad(num, (dent.size - num.size, 0))
    return DiscreteTF(tuple(num), tuple(dent), ts, method)


@dataclass(frozen=True)
class ZohTerm:
    """One term ``r z/(z - exp(p Ts))`` of ``Z[G(s)/s]`` (thesis eq. 2.42-2.43)."""

    residue: complex
    s_pole: complex
    z_pole: complex


def zoh_expansion(num: Sequence[float], den: Sequence[float], ts: float) -> list[ZohTerm]:
    """Partial fractions of ``G(s)/s`` and their z-transforms (thesis eq. 2.41-2.43).

    ``G(z) = (1 - z^-1) * sum_i r_i z / (z - exp(p_i Ts))`` for the simple
    poles ``p_i`` of ``G(s)/s``. For the thesis plant ``4.159/(s + 3.888)``
    the terms are ``1.0697 z/(z - 1)`` and ``-1.0697 z/(z - 0.9252)``
    (eq. 2.43 prints ``14.03`` and ``0.92``).

    Raises
    ------
    WncsError
        If ``G(s)/s`` has repeated poles (not needed for this thesis; use
        :func:`c2d`, which handles them).
    """
    ts = _check_ts(ts)
    num, den = _continuous(num, den)
    r, p, k = scipy.signal.residue(num, np.polymul(den, [1.0, 0.0]))
    if np.size(k) and np.any(np.asarray(k) != 0):
        raise WncsError("G(s)/s has a direct term; the plant must be proper")
    if len(p) != len(np.unique(np.round(p, 9))):
        raise WncsError("G(s)/s has repeated poles; zoh_expansion handles simple poles only, use c2d()")
    return [ZohTerm(complex(ri), complex(pi), complex(np.exp(pi * ts))) for ri, pi in zip(r, p)]


@dataclass(frozen=True)
class MethodMatch:
    """Result of :func:`which_method`.

    Attributes
    ----------
    best : str
        The method whose coefficients are closest to the published ones.
    errors : dict
        method -> largest relative coefficient error (0 = identical).
    matches : tuple of str
        Methods whose error is within ``rtol`` (rounding of the published figures).
    candidates : dict
        method -> the :class:`DiscreteTF` each method gives.
    """

    best: str
    errors: dict
    matches: tuple
    candidates: dict


def _rel_errors(a: Sequence[float], b: Sequence[float]) -> float:
    n = max(len(a), len(b))
    a = np.pad(np.asarray(a, float), (0, n - len(a)))
    b = np.pad(np.asarray(b, float), (0, n - len(b)))
    scale = np.maximum(np.abs(a), np.abs(b))
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(scale > 0, np.abs(a - b) / scale, 0.0)
    return float(np.max(e))


def which_method(
    num: Sequence[float],
    den: Sequence[float],
    ts: float,
    numz: Sequence[float],
    denz: Sequence[float],
    rtol: float = 0.01,
) -> MethodMatch:
    """Find which discretisation a published ``G(z)`` actually is.

    Parameters
    ----------
    num, den : sequence of float
        The continuous plant, descending powers of ``s``.
    ts : float
        Sampling time, s.
    numz, denz : sequence of float
        The published discrete model in powers of ``z^-1``
        (``0.0831/(z - 0.92)`` is ``[0, 0.0831], [1, -0.92]``).
    rtol : float
        Relative error per coefficient accepted as rounding of published
        figures. The default 1 % allows a 2-digit ``0.92`` (worst rounding
        ``0.005/0.92 = 0.54 %``).

    Returns
    -------
    MethodMatch
        The error of each method is the largest relative difference of a
        coefficient (``|a - b| / max(|a|, |b|)``, so a published 0 against a
        non-zero coefficient counts as 100 %).
    """
    pub = DiscreteTF(numz, denz, ts)
    cands = {m: c2d(num, den, ts, m) for m in METHODS}
    errors = {m: max(_rel_errors(pub.num, c.num), _rel_errors(pub.den, c.den)) for m, c in cands.items()}
    best = min(errors, key=errors.get)
    matches = tuple(m for m in METHODS if errors[m] <= rtol)
    return MethodMatch(best, errors, matches, cands)
