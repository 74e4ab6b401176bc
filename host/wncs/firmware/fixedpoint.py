"""Q formats and coefficient quantisation: the fixed point of the firmware, chosen from value ranges.

The design pipeline is the float reference; the firmware (``firmware/wncs_*.c`` and its twin
``firmware/mpy/``) runs it in fixed point. This module chooses the Q formats from value ranges
(:func:`choose_q`, :func:`quantise_coeffs`, :func:`allpass_table`, :func:`pi_config`), proves the
3-term all-pass exact (:func:`allpass_three_term_bound`) and reports what quantisation costs
(:func:`quantisation_report`, printed by ``gen-firmware --report``). The arithmetic itself is
written once per language: in C (``firmware/wncs_fixed.h``) and in Python (``firmware/mpy/``, the
bit-exact reference, loaded under CPython by :func:`wncs.sim.mpyref.load_runtime`).

Conventions (shared with ``firmware/wncs_fixed.h``)
---------------------------------------------------
* A Q format of a ``word_bits``-bit signed word with ``F`` fractional bits
  stores ``v`` as ``round(v * 2**F)``; ``int_bits = word_bits - 1 - F`` (may be
  negative for words holding only small values).  Written ``Q<int>.<frac>``.
* Rounding is half away from zero (``|error| <= 2**-F / 2``), the rounding of
  every shift in the C runtime and of the thesis-deviating duty rounding of
  ``docs/formats.md`` (the thesis truncates, section 2.7).
* Nothing wraps: every operation that can leave its type saturates and
  counts one event (``sat_events``), like ``wncs_sat_events`` in C.
* 16-bit words (AVR): 16-bit signals/coefficients, 32-bit accumulator;
  32-bit words (Cortex-M3, host): 32-bit signals/coefficients, 64-bit accumulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import scipy.signal

from wncs.errors import WncsError
from wncs.registry import MODEL_FULL_SCALE, AntiWindup

__all__ = [
    "WORD_BITS",
    "micropython_word_bits",
    "QFormat",
    "choose_q",
    "quantise_coeffs",
    "allpass_table",
    "allpass_three_term_bound",
    "pi_config",
    "PI_CONFIG_FIELDS",
    "QuantisationReport",
    "quantisation_report",
]

#: Word sizes the C runtime supports (``WNCS_WORD_BITS``).
WORD_BITS = (16, 32)


def micropython_word_bits(small_int_bits: int, machine_bits: int = 32) -> int:
    """The word size of the fixed point a MicroPython VM runs without a heap int: the widest ``W`` of
    :data:`WORD_BITS` whose product of two ``W``-bit words (``2W - 1`` bits with the sign) is a small
    int (``small_int_bits`` wide, sign included) and whose ``2W``-bit accumulator fits the machine word
    that ``@micropython.viper`` computes in (``machine_bits``).

    rp2 and esp32: 31-bit small ints, 32-bit words -> 16 (a 32-bit profile's int64 accumulator has no
    machine word there, and its int32 x int32 products are heap ints).
    """
    fits = [w for w in WORD_BITS if 2 * w - 1 <= small_int_bits and 2 * w <= machine_bits]
    if not fits:
        raise WncsError(f"no fixed-point profile fits {small_int_bits}-bit small ints and {machine_bits}-bit machine words")
    return max(fits)


def _check_word(word_bits) -> int:
    if word_bits not in WORD_BITS:
        raise WncsError(f"word_bits must be 16 (AVR) or 32 (Cortex-M3/host), got {word_bits!r}")
    return int(word_bits)


def _round_half_away(x):
    """Round half away from zero (scalar or array), as the C runtime."""
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


@dataclass(frozen=True)
class QFormat:
    """A fixed-point format: ``word_bits``-bit word with ``frac_bits`` fractional bits.

    Parameters
    ----------
    word_bits : int
        Total bits of the stored integer (sign included when ``signed``).
    frac_bits : int
        Fractional bits ``F``; the stored integer of ``v`` is ``round(v 2**F)``.
    signed : bool
        Two's-complement signed word (the only kind the C runtime uses).
    """

    word_bits: int
    frac_bits: int
    signed: bool = True

    @property
    def int_bits(self) -> int:
        """Integer bits excluding the sign (``word_bits - sign - frac_bits``)."""
        return self.word_bits - (1 if self.signed else 0) - self.frac_bits

    @property
    def resolution(self) -> float:
        """Value of one LSB, ``2**-frac_bits``."""
        return math.ldexp(1.0, -self.frac_bits)

    @property
    def min_int(self) -> int:
        return -(1 << (self.word_bits - 1)) if self.signed else 0

    @property
    def max_int(self) -> int:
        return (1 << (self.word_bits - 1)) - 1 if self.signed else (1 << self.word_bits) - 1

    @property
    def min_value(self) -> float:
        """Smallest representable value."""
        return self.to_float(self.min_int)

    @property
    def max_value(self) -> float:
        """Largest representable value."""
        return self.to_float(self.max_int)

    @property
    def range(self) -> tuple[float, float]:
        """Smallest and largest representable value."""
        return self.min_value, self.max_value

    def to_int(self, x, saturate: bool = True):
        """Quantise ``x`` (scalar or array): round half away from zero, then saturate.

        Raises
        ------
        WncsError
            If ``saturate`` is False and a value does not fit.
        """
        v = _round_half_away(np.asarray(x, dtype=float) * math.ldexp(1.0, self.frac_bits))
        if not saturate and (np.any(v > self.max_int) or np.any(v < self.min_int)):
            raise WncsError(f"value {x!r} does not fit in {self}; choose the format with choose_q")
        v = np.clip(v, self.min_int, self.max_int).astype(np.int64)
        return int(v) if v.ndim == 0 else v

    def to_float(self, i):
        """The value an integer (or array of integers) stands for."""
        a = np.asarray(i, dtype=float) * self.resolution
        return float(a) if a.ndim == 0 else a

    def __str__(self) -> str:
        return f"Q{self.int_bits}.{self.frac_bits} ({'s' if self.signed else 'u'}{self.word_bits})"


def choose_q(max_abs: float, word_bits: int, signed: bool = True, headroom: float = 1.0,
             max_frac: int | None = None) -> QFormat:
    """The Q format with the most fractional bits that still holds ``max_abs``.

    Parameters
    ----------
    max_abs : float
        Largest magnitude the word must hold (>= 0).
    word_bits : int
        Word size in bits (any positive width; the runtime uses 16, 32 and their
        doubles for accumulators).
    signed : bool
        Signed word.
    headroom : float
        Factor (>= 1) applied to ``max_abs`` before fitting; 2.0 is one guard bit.
    max_frac : int, optional
        Upper limit of the fractional bits (default ``2 * word_bits - 2``, the
        largest shift the runtime's accumulators allow).

    Returns
    -------
    QFormat
        ``frac_bits = max F`` with ``round(max_abs * headroom * 2**F) <= max_int``.

    Raises
    ------
    WncsError
        If the range does not fit even with 0 fractional bits.
    """
    if not (isinstance(max_abs, (int, float, np.floating, np.integer)) and math.isfinite(max_abs) and max_abs >= 0):
        raise WncsError(f"choose_q: max_abs must be a finite number >= 0, got {max_abs!r}")
    if headroom < 1.0:
        raise WncsError(f"choose_q: headroom must be >= 1, got {headroom!r}")
    if max_frac is None:
        max_frac = 2 * word_bits - 2
    top = (1 << (word_bits - 1)) - 1 if signed else (1 << word_bits) - 1
    m = float(max_abs) * headroom
    if m == 0.0:
        return QFormat(word_bits, max_frac, signed)
    # first guess from the exponent, then step down until the rounded value fits
    f = min(max_frac, word_bits - (1 if signed else 0) - math.frexp(m)[1] + 1)
    while f >= 0 and _round_half_away(m * math.ldexp(1.0, f)) > top:
        f -= 1
    if f < 0:
        raise WncsError(
            f"value range {max_abs:g} does not fit a {word_bits}-bit word; rescale the units or use 32-bit words"
        )
    return QFormat(word_bits, f, signed)


def quantise_coeffs(coeffs: Sequence[float], word_bits: int, headroom: float = 1.0,
                    max_frac: int | None = None) -> tuple[np.ndarray, QFormat]:
    """Quantise a set of coefficients sharing one Q format.

    The fractional bits are chosen by :func:`choose_q` so that the largest
    magnitude fits (no coefficient saturates).

    Returns
    -------
    ints : ndarray of int64
        ``round_half_away(c * 2**F)``.
    q : QFormat
    """
    word_bits = _check_word(word_bits)
    c = np.atleast_1d(np.asarray(coeffs, dtype=float))
    if not np.all(np.isfinite(c)):
        raise WncsError("quantise_coeffs: coefficients must be finite numbers")
    q = choose_q(float(np.max(np.abs(c))) if c.size else 0.0, word_bits, headroom=headroom,
                 max_frac=2 * word_bits - 2 if max_frac is None else max_frac)
    return q.to_int(c), q


def allpass_table(dens: Iterable[Sequence[float]], word_bits: int) -> tuple[np.ndarray, QFormat]:
    """Quantise the delay-indexed all-pass table of the pade/dfr Smith predictor.

    Each entry is a second-order Tustin denominator ``[d0, d1, d2]`` (coefficients
    of ``z^0, z^-1, z^-2``; eq. 4.19/4.20) whose numerator is the reversed
    denominator, so only ``c1 = d1/d0`` and ``c2 = d2/d0`` are stored.

    Parameters
    ----------
    dens : iterable of 3-sequences
        One denominator per tau (tau = 0, step, 2 step, ...).
    word_bits : int

    Returns
    -------
    table : ndarray of int64
        Flat ``[c1_0, c2_0, c1_1, c2_1, ...]`` (the C ``table`` array).
    q : QFormat
        Shared format (``table_frac``); it also holds 1.0, the numerator's last
        coefficient, which the C side builds from ``table_frac``.

    Notes
    -----
    Entry 0 is tau = 0, where ``G_d = 1``: the C predictor bypasses the filter
    there and never reads the entry (the Tustin form has a cancelled double
    pole at ``z = -1``, ``c1 = 2, c2 = 1``).  It is therefore left out of the
    range (``c1 < 2`` for every tau > 0 buys one fractional bit) and stored
    saturated.
    """
    word_bits = _check_word(word_bits)
    rows = []
    for d in dens:
        d = np.asarray(d, dtype=float)
        if d.shape != (3,) or d[0] == 0 or not np.all(np.isfinite(d)):
            raise WncsError("allpass_table: every entry must be a finite [d0, d1, d2] with d0 != 0")
        rows.append(d[1:] / d[0])
    if not rows:
        raise WncsError("allpass_table: the table needs at least one entry")
    c = np.asarray(rows)
    used = c[1:] if len(c) > 1 else c
    q = choose_q(max(float(np.max(np.abs(used))), 1.0), word_bits, max_frac=word_bits - 2)
    return q.to_int(c.ravel()), q


def allpass_three_term_bound(table: Sequence[int], table_frac: int, x_max: int, word_bits: int) -> int | None:
    """Prove the all-pass delay filter's 3-term form exact; its accumulator bound, or None.

    The delay model's all-pass ``b = {c2, c1, 1}, a = {c1, c2}`` (eq. 4.19/4.20) runs in ``wncs_df1``
    as five products summed with saturation: ``c2 x + c1 x1 + 2^F x2 - c1 y1 - c2 y2``
    (``x1 = x[k-1]``, ``y2 = y[k-2]``, ``F = table_frac``). Regrouped,

        acc = c2 (x - y2) + c1 (x1 - y1) + 2^F x2,

    two products of a coefficient and a 17-bit difference of signals. Both are the same integer
    whenever no partial sum of either saturates: every partial sum of either form is bounded by

        B = max over the entries e >= 1 (|c1| + |c2|) (X + Y + 1) + 2^F X

    with ``|x| <= X`` (the delay's input: the plant model's output bound, in signal LSBs) and
    ``|y| <= Y = 2^(W-1)`` (its output is a saturated signal); the ``+ 1`` covers the 17-bit
    product's own partial sum (``wncs_smith.c``). So ``B < 2^(2W-1)`` proves the 3-term form, with
    plain (non-saturating) sums, gives the 5-product saturating sum's integer for every input.
    Entry 0 (tau = 0) is never evaluated (the predictor bypasses the filter there).

    Returns
    -------
    int or None
        ``B``, or None if the proof does not hold (the generator keeps the 5-product form).
    """
    word_bits = _check_word(word_bits)
    c = np.asarray(table, dtype=np.int64).reshape(-1, 2)
    c = c[1:] if len(c) > 1 else c
    x_max = int(x_max)
    y_max = 1 << (word_bits - 1)
    if x_max < 0 or x_max > y_max:
        return None
    coef = int(np.max(np.abs(c[:, 0]) + np.abs(c[:, 1])))
    bound = coef * (x_max + y_max + 1) + (x_max << int(table_frac))
    return bound if bound < (1 << (2 * word_bits - 1)) else None


#: The fields of :func:`pi_config`'s result in the order of the C ``wncs_pi_config_t`` initialiser (and of
#: the tuple the MicroPython ``wncs_pi.PI`` takes).
PI_CONFIG_FIELDS = ("kp", "ki_ts", "kb", "kp_frac", "ki_frac", "kb_frac", "sig_frac", "i_frac", "mode", "u_min", "u_max",
                    "threshold")


def pi_config(kp: float, ki_ts: float, word_bits: int, sig_frac: int, *, u_min: float = 0,
              u_max: float = MODEL_FULL_SCALE, mode: str = AntiWindup.THESIS, integral_threshold: float | None = None,
              backcalc_gain: float = 1.0, integral_headroom: float = 8.0) -> dict[str, int]:
    """The integers of the fixed-point PI (``wncs_pi_config_t``) for a float design (thesis eq. 2.70).

    Each gain gets its own format (:func:`choose_q`); the integral ``I`` and ``u`` get the
    accumulator format holding ``integral_headroom`` times the largest of ``|u_min|, |u_max|,
    |integral_threshold|`` (room for wind-up in mode ``none`` before it saturates, counted).
    Limits are PWM counts and are rounded to integers.

    Returns
    -------
    dict
        ``kp, ki_ts, kb, kp_frac, ki_frac, kb_frac, sig_frac, i_frac, mode, u_min, u_max, threshold``
        (``mode`` the C id of the anti-windup, :attr:`wncs.registry.AntiWindup.c_id`).

    Raises
    ------
    WncsError
        A gain or limit that does not fit the words, or an unknown anti-windup mode.
    """
    word_bits = _check_word(word_bits)
    if mode not in AntiWindup.values():
        raise WncsError(f"anti-windup mode must be one of {', '.join(AntiWindup)} (got {mode!r})")
    thr = u_max if integral_threshold is None else integral_threshold
    lims = [int(_round_half_away(v)) for v in (u_min, u_max, thr)]
    if lims[0] > lims[1]:
        raise WncsError(f"the PI's limits are inverted: u_min {u_min:g} > u_max {u_max:g}")
    if max(abs(x) for x in lims) > 32767:
        raise WncsError("the PI's limits and integral threshold must fit int16 PWM counts (|v| <= 32767)")
    lim = 2 * word_bits - 2
    qs = [choose_q(abs(g), word_bits, max_frac=lim - sig_frac) for g in (kp, ki_ts, backcalc_gain)]
    qi = choose_q(integral_headroom * max(abs(x) for x in lims), 2 * word_bits, max_frac=lim)
    if qi.frac_bits < sig_frac:
        raise WncsError(f"the PI: a signal format with {sig_frac} fractional bits leaves no room for the integral")
    return {"kp": qs[0].to_int(kp), "ki_ts": qs[1].to_int(ki_ts), "kb": qs[2].to_int(backcalc_gain),
            "kp_frac": qs[0].frac_bits, "ki_frac": qs[1].frac_bits, "kb_frac": qs[2].frac_bits, "sig_frac": int(sig_frac),
            "i_frac": qi.frac_bits, "mode": AntiWindup(mode).c_id, "u_min": lims[0], "u_max": lims[1],
            "threshold": lims[2]}


# --------------------------------------------------------------------------- report
def _impulse(num, den, n):
    x = np.zeros(n)
    x[0] = 1.0
    return scipy.signal.lfilter(num, den, x)


def _match_roots(r, rq):
    """Largest distance between roots and their nearest quantised counterparts."""
    r, rq = list(np.atleast_1d(r)), list(np.atleast_1d(rq))
    if not r or not rq:
        return 0.0 if len(r) == len(rq) else float("inf")
    worst = 0.0
    for z in r:
        j = int(np.argmin([abs(z - w) for w in rq]))
        worst = max(worst, abs(z - rq.pop(j)))
        if not rq:
            break
    return worst


@dataclass(frozen=True)
class QuantisationReport:
    """What quantising a DF-I filter (``wncs_df1``) costs; see :func:`quantisation_report`."""

    word_bits: int
    coef_q: QFormat
    signal_q: QFormat
    num_int: tuple[int, ...]
    den_int: tuple[int, ...]          # a_1 .. a_n (a_0 = 1 implied)
    coef_max_error: float
    poles: tuple[complex, ...]
    poles_q: tuple[complex, ...]
    pole_shift: float
    zero_shift: float
    dc_gain: float
    dc_gain_q: float
    dc_gain_error: float              # relative
    input_bound: float
    output_bound: float               # max |y| of the float filter for |x| <= input_bound
    coef_error_bound: float           # ||h_q - h||_1 * input_bound
    rounding_bound: float             # ||1/A_q||_1 * LSB/2
    input_rounding_bound: float       # ||h_q||_1 * input LSB/2 (0 if the input is exact)
    error_bound: float                # sum of the three: worst |y_fixed - y_float|
    acc_bound: float                  # worst |accumulator| (real units * 2^coef_frac scaling undone)
    acc_may_saturate: bool
    output_fits: bool
    stable_q: bool
    impulse_samples: int = field(default=0)

    def lines(self) -> list[str]:
        """Human-readable summary (``gen-firmware --report``)."""
        return [
            f"word {self.word_bits} bit: coefficients {self.coef_q}, signals {self.signal_q}",
            f"  max coefficient error {self.coef_max_error:.3g}; pole shift {self.pole_shift:.3g}; "
            f"zero shift {self.zero_shift:.3g}; quantised filter {'stable' if self.stable_q else 'UNSTABLE'}",
            f"  DC gain {self.dc_gain:.6g} -> {self.dc_gain_q:.6g} (relative error {self.dc_gain_error:.3g})",
            f"  |x| <= {self.input_bound:g}: |y| <= {self.output_bound:.4g}; worst |y_fixed - y_float| <= "
            f"{self.error_bound:.3g} (coefficients {self.coef_error_bound:.3g} + output rounding "
            f"{self.rounding_bound:.3g} + input rounding {self.input_rounding_bound:.3g})",
            f"  accumulator {'MAY SATURATE' if self.acc_may_saturate else 'ok'}; output range "
            f"{'ok' if self.output_fits else 'EXCEEDS the signal format'}",
        ]


def _monic(num, den, what: str):
    """``num/den`` (z^0, z^-1, ...) scaled to ``den[0] = 1`` and padded to one length; and the order."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if den.size == 0 or den[0] == 0:
        raise WncsError(f"{what}: den[0] must be non-zero")
    num, den = num / den[0], den / den[0]
    n = max(num.size, den.size) - 1
    return np.pad(num, (0, n + 1 - num.size)), np.pad(den, (0, n + 1 - den.size)), n


def quantisation_report(num: Sequence[float], den: Sequence[float], word_bits: int, input_range,
                        signal_frac: int | None = None, input_frac: int | None = None,
                        headroom: float = 1.0, coef_frac: int | None = None,
                        tol: float = 1e-15) -> QuantisationReport:
    """Cost of running ``num/den`` as the fixed-point DF-I of ``wncs_df1``.

    The fixed filter computes ``y_q[k] = Q(sum b_q x - sum a_q y_q)`` with one
    rounding ``r[k]``, ``|r| <= 2**-S / 2``, so ``Y_q = (B_q/A_q) X + R / A_q``
    and the error against the float filter ``Y = (B/A) X`` is bounded by

    ``|e| <= ||h_{B_q/A_q} - h_{B/A}||_1 |x|max + ||h_{1/A_q}||_1 2**-S/2
    (+ ||h_{B_q/A_q}||_1 2**-S_in / 2 if the input itself is rounded)``

    (l1 norms of impulse responses, truncated once the slowest pole has decayed
    by ``tol``).  This holds as long as no saturation occurs, which is checked
    separately (``acc_may_saturate``, ``output_fits``).

    Parameters
    ----------
    num, den : sequence of float
        Coefficients of ``z^0, z^-1, ...`` (design.json convention); ``den[0] != 0``.
    word_bits : {16, 32}
    input_range : float or (float, float)
        Bound on ``|x|`` (or the interval ``x`` lives in).
    signal_frac : int, optional
        Signal fractional bits; default: :func:`choose_q` of the larger of the
        input and output bounds (times ``headroom``).
    input_frac : int, optional
        If the float input is rounded to a format with these fractional bits
        before entering the filter; None when the input is exact (e.g. integer
        PWM duties).
    headroom : float
        Passed to :func:`choose_q` for the default signal format.
    coef_frac : int, optional
        Coefficient fractional bits imposed by the caller (e.g. the all-pass
        table's ``table_frac``); default: :func:`quantise_coeffs`.
    tol : float
        Impulse-response truncation.

    Returns
    -------
    QuantisationReport
    """
    word_bits = _check_word(word_bits)
    num, den, n = _monic(num, den, "quantisation_report")
    if np.isscalar(input_range) or np.ndim(input_range) == 0:
        xin = abs(float(input_range))
    else:
        lo, hi = input_range
        xin = max(abs(float(lo)), abs(float(hi)))
    if coef_frac is None:
        ints, cq = quantise_coeffs(np.concatenate([num, den[1:]]), word_bits)
    else:
        cq = QFormat(word_bits, int(coef_frac))
        ints = cq.to_int(np.concatenate([num, den[1:]]), saturate=False)
    num_q = cq.to_float(ints[: n + 1])
    den_q = np.concatenate([[1.0], cq.to_float(ints[n + 1:])])
    poles = np.roots(den) if n else np.array([])
    poles_q = np.roots(den_q) if n else np.array([])
    zeros = np.roots(num) if np.any(num) else np.array([])
    zeros_q = np.roots(num_q) if np.any(num_q) else np.array([])
    rho = max([abs(p) for p in list(poles) + list(poles_q)] + [0.0])
    stable_q = rho < 1.0 or n == 0
    if not stable_q:
        inf = float("inf")
        nimp = 0
        coef_b = rnd_b = in_b = out_b = inf
        h = hq = None
    else:
        nimp = n + 2 if rho == 0 else int(min(400_000, n + 2 + math.ceil(math.log(tol) / math.log(rho)) * (n + 1)))
        h = _impulse(num, den, nimp)
        hq = _impulse(num_q, den_q, nimp)
        g = _impulse([1.0], den_q, nimp)
        out_b = float(np.sum(np.abs(h))) * xin
        coef_b = float(np.sum(np.abs(hq - h))) * xin
        if signal_frac is None:
            signal_frac = choose_q(max(out_b + coef_b, xin), word_bits, headroom=headroom,
                                   max_frac=word_bits - 1).frac_bits
        rnd_b = float(np.sum(np.abs(g))) * math.ldexp(0.5, -signal_frac)
        in_b = 0.0 if input_frac is None else float(np.sum(np.abs(hq))) * math.ldexp(0.5, -input_frac)
    if signal_frac is None:
        signal_frac = choose_q(xin, word_bits, max_frac=word_bits - 1).frac_bits
    sq = QFormat(word_bits, signal_frac)
    dc = float(np.sum(num) / np.sum(den)) if np.sum(den) != 0 else float("inf")
    dcq = float(np.sum(num_q) / np.sum(den_q)) if np.sum(den_q) != 0 else float("inf")
    err = coef_b + rnd_b + in_b
    ymax = out_b + err
    acc = float(np.sum(np.abs(num_q)) * xin + np.sum(np.abs(den_q[1:])) * ymax)
    acc_lim = math.ldexp(1.0, 2 * word_bits - 1 - signal_frac - cq.frac_bits)
    return QuantisationReport(
        word_bits=word_bits, coef_q=cq, signal_q=sq,
        num_int=tuple(int(v) for v in ints[: n + 1]), den_int=tuple(int(v) for v in ints[n + 1:]),
        coef_max_error=float(np.max(np.abs(np.concatenate([num_q - num, den_q - den])))),
        poles=tuple(complex(p) for p in poles), poles_q=tuple(complex(p) for p in poles_q),
        pole_shift=_match_roots(poles, poles_q), zero_shift=_match_roots(zeros, zeros_q),
        dc_gain=dc, dc_gain_q=dcq,
        dc_gain_error=abs(dcq - dc) / abs(dc) if dc not in (0.0, float("inf")) else float("inf"),
        input_bound=xin, output_bound=out_b,
        coef_error_bound=coef_b, rounding_bound=rnd_b, input_rounding_bound=in_b, error_bound=err,
        acc_bound=acc, acc_may_saturate=not acc < acc_lim,
        output_fits=ymax <= sq.range[1], stable_q=stable_q, impulse_samples=nimp,
    )
