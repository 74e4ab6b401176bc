"""wncs.firmware.fixedpoint: Q-format choice, the PI's formats, the quantisation report.

The report's bounds are checked against the runtime's Python twin (the MicroPython runtime under
CPython, wncs.sim.mpyref), which tests/firmware/test_runtime_c.py holds bit-exact with the compiled C.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal

from wncs.errors import WncsError
from wncs.firmware.fixedpoint import (
    QFormat,
    allpass_table,
    allpass_three_term_bound,
    choose_q,
    pi_config,
    quantisation_report,
    quantise_coeffs,
)
from wncs.sim.mpyref import load_runtime

TS = 0.02
RT16, RT32 = load_runtime(16), load_runtime(32)
round_shift = RT32.wncs_fixed.rshift_round


def _df1(rt, b, a, frac):
    """The runtime's DF-I filter (b_0..b_n, a_1..a_n)."""
    n = max(len(b) - 1, len(a))
    return rt.wncs_df1.DF1(n, list(b) + [0] * (n + 1 - len(b)), list(a) + [0] * (n - len(a)), frac)


def _run(f, xs):
    return np.array([f.step(int(x)) for x in xs], dtype=np.int64)


def _zoh():
    g = control.sample_system(control.tf([4.159], [1.0, 3.888]), TS, method="zoh")
    num, den = np.asarray(g.num[0][0], float), np.asarray(g.den[0][0], float)
    return np.r_[np.zeros(len(den) - len(num)), num], den


@pytest.mark.parametrize("word", [16, 32])
@pytest.mark.parametrize("m", [0.001, 0.0800, 0.9252, 1.0, 1.69, 255.0, 272.6, 300.0, 511.99, 600.0])
def test_choose_q_is_the_tightest_fit(word, m):
    q = choose_q(m, word)
    top = (1 << (word - 1)) - 1
    assert q.to_int(m) <= top  # fits (no saturation) ...
    assert q.to_float(q.to_int(m)) == pytest.approx(m, abs=q.resolution / 2)
    # ... and one more fractional bit would not (unless capped at 2W-2)
    if q.frac_bits < 2 * word - 2:
        assert math.floor(m * 2.0 ** (q.frac_bits + 1) + 0.5) > top


def test_choose_q_examples_and_errors():
    assert (choose_q(300, 16).int_bits, choose_q(300, 16).frac_bits) == (9, 6)  # 2^9 = 512 > 300 > 256
    assert choose_q(0.9252, 16).frac_bits == 15  # Q0.15
    assert choose_q(1.0, 16).frac_bits == 14  # 1.0 needs one integer bit: 32768 does not fit
    assert choose_q(300, 16, headroom=2.0).frac_bits == 5
    assert str(choose_q(300, 16)) == "Q9.6 (s16)"
    with pytest.raises(WncsError, match="does not fit"):
        choose_q(40000, 16)
    with pytest.raises(WncsError):
        choose_q(-1, 16)


def test_qformat_round_trip_and_saturation():
    q = QFormat(16, 6)
    assert q.resolution == 1 / 64
    assert q.range == (-512.0, 511.984375) == (q.min_value, q.max_value)
    assert q.to_int(0.5 / 64) == 1 and q.to_int(-0.5 / 64) == -1  # half away from zero
    assert q.to_int(1e9) == 32767 and q.to_int(-1e9) == -32768  # saturates
    with pytest.raises(WncsError):
        q.to_int(600.0, saturate=False)
    x = np.linspace(-500, 500, 101)
    assert np.max(np.abs(q.to_float(q.to_int(x)) - x)) <= q.resolution / 2


def test_quantise_coeffs_shares_format_of_largest():
    ints, q = quantise_coeffs([0.08, -0.9252], 16)
    assert q.frac_bits == 15 and list(ints) == [round(0.08 * 32768), round(-0.9252 * 32768)]
    ints, q = quantise_coeffs([1.69, 0.1488], 16)
    assert q.int_bits == 1 and q.frac_bits == 14


def test_report_poles_dc_and_bound():
    num, den = _zoh()
    rep = quantisation_report(num, den, 16, input_range=255)
    # independent: pole of the quantised filter is -a1_q; DC gain b1/(1+a1)
    a1 = rep.den_int[0] * rep.coef_q.resolution
    b1 = rep.num_int[1] * rep.coef_q.resolution
    assert rep.pole_shift == pytest.approx(abs(-a1 - math.exp(-3.888 * TS)), rel=1e-6)
    assert rep.dc_gain == pytest.approx(4.159 / 3.888, rel=1e-9)
    assert rep.dc_gain_q == pytest.approx(b1 / (1 + a1), rel=1e-12)
    # output bound of a positive impulse response = DC gain * input bound
    assert rep.output_bound == pytest.approx(4.159 / 3.888 * 255, rel=1e-6)
    # rounding noise gain of 1/(1 - p z^-1) is 1/(1-p)
    assert rep.rounding_bound == pytest.approx(0.5 * 2.0**-rep.signal_q.frac_bits / (1 + a1), rel=1e-6)
    assert rep.signal_q.frac_bits == 6 and rep.output_fits and not rep.acc_may_saturate and rep.stable_q
    assert len(rep.lines()) == 5 and "DC gain" in rep.lines()[2]


def test_report_bound_holds_on_worst_case_input():
    # the l1 bound is attained by x[k] = sign(h_err[K-k]) * bound; check against the model
    num, den = _zoh()
    rep = quantisation_report(num, den, 16, input_range=255)
    s = rep.signal_q.frac_bits
    f = _df1(RT16, rep.num_int, rep.den_int, rep.coef_q.frac_bits)
    x = np.array([0] * 20 + [255] * 300 + [0] * 300)
    y_q = _run(f, x << s) * 2.0**-s
    y = scipy.signal.lfilter(num, den, x)
    assert np.max(np.abs(y_q - y)) <= rep.error_bound
    assert np.max(np.abs(y_q - y)) > rep.error_bound / 20  # the bound is not absurdly loose


def test_report_flags_unstable_quantised_filter():
    rep = quantisation_report([1.0], [1.0, -0.99999], 16, input_range=1.0, coef_frac=14)
    assert not rep.stable_q and rep.error_bound == float("inf")  # -0.99999 rounds to -1 in Q1.14


def test_round_shift_half_away():
    assert [round_shift(v, 2) for v in (6, -6, 5, -5, 7, -7)] == [2, -2, 1, -1, 2, -2]
    rng = np.random.default_rng(0)
    for v in rng.integers(-(2**40), 2**40, 200):
        v = int(v)
        for n in (1, 5, 17):
            exact = v / 2**n
            assert abs(round_shift(v, n) - exact) <= 0.5
            assert round_shift(v, n) == int(math.copysign(math.floor(abs(exact) + 0.5), exact))


def test_fixed_df1_matches_hand_computation():
    # y[k] = (b0 x + b1 x1 - a1 y1) / 2^4, rounded half away
    f = _df1(RT16, [8, 4], [-8], 4)
    assert f.step(10) == round_shift(80, 4) == 5
    assert f.step(10) == round_shift(80 + 40 + 8 * 5, 4) == 10
    assert f.step(-3) == round_shift(-24 + 40 + 8 * 10, 4) == 6


def test_fixed_df1_from_float_tracks_scipy_32bit():
    num, den = _zoh()
    ints, q = quantise_coeffs(np.concatenate([num, den[1:]]), 32)
    f = _df1(RT32, ints[:2], ints[2:], q.frac_bits)
    s = 20
    x = np.random.default_rng(2).integers(0, 256, 500)
    y = _run(f, x.astype(np.int64) << s) * 2.0**-s
    rep = quantisation_report(num, den, 32, 255, signal_frac=s)
    assert np.max(np.abs(y - scipy.signal.lfilter(num, den, x))) <= rep.error_bound
    assert rep.error_bound < 1e-4  # 32-bit words: micro-rps


def test_allpass_table_formats_and_identity_entry():
    a1, a2 = 0.49, 0.0954
    dens = []
    for tau in np.arange(512) / 1000.0:
        A = 2 * tau / TS
        dens.append([1 + a1 * A + a2 * A * A, 2 - 2 * a2 * A * A, 1 - a1 * A + a2 * A * A])
    tab, q = allpass_table(dens, 16)
    assert q.frac_bits == 14  # |c1| < 2 for tau > 0, entry 0 (c1 = 2) excluded and saturated
    assert tab.shape == (1024,) and tab[0] == 32767
    c = q.to_float(tab).reshape(-1, 2)
    d = np.asarray(dens)
    np.testing.assert_allclose(c[1:], d[1:, 1:] / d[1:, :1], atol=q.resolution / 2)
    # every quantised entry is a stable all-pass: |c2| < 1, |c1| < 1 + c2
    assert np.all(np.abs(c[1:, 1]) < 1) and np.all(np.abs(c[1:, 0]) < 1 + c[1:, 1])
    # and has unit DC gain exactly: (c2 + c1 + 1)/(1 + c1 + c2)
    tab32, q32 = allpass_table(dens, 32)
    assert q32.frac_bits == 30


def test_allpass_table_matches_wncs_delay():
    delay = pytest.importorskip("wncs.design.delay")
    a1a2 = {"pade": (0.5, 1 / 12), "dfr": (0.49, 0.0954)}
    for kind, (a1, a2) in a1a2.items():
        for tau in (0.02, 0.06, 0.08, 0.2):
            A = 2 * tau / TS
            d = np.array([1 + a1 * A + a2 * A * A, 2 - 2 * a2 * A * A, 1 - a1 * A + a2 * A * A])
            num, den = delay.discrete(kind, tau, TS)
            np.testing.assert_allclose(den, d / d[0], rtol=1e-12)
            np.testing.assert_allclose(num, d[::-1] / d[0], rtol=1e-12)  # num = reversed den


def test_thesis_eq_4_20_is_not_a_unit_gain_allpass():
    # eq. 4.20 as printed: (a z^2 + b z - c)/(d z^2 + e z + f), A = 100 tau; at z = 1 it must be 1
    # (e^{-s tau} at s = 0).  The printed b, c, e, f give (30 - 5A + A^2)/(30 + 5A + A^2).
    A = 100 * 0.06
    a, b, c, d, e, f = 12 - 6 * A + A * A, 24 + 2 * A, 6 + A, 12 + 6 * A + A * A, 24 - 2 * A, A - 6
    assert (a + b - c) / (d + e + f) == pytest.approx((30 - 5 * A + A * A) / (30 + 5 * A + A * A))
    assert abs((a + b - c) / (d + e + f) - 1) > 0.3
    # the derived form (num = reversed den with b = e = 24 - 2A^2) has unit DC gain
    den = np.array([12 + 6 * A + A * A, 24 - 2 * A * A, 12 - 6 * A + A * A])
    assert np.sum(den[::-1]) / np.sum(den) == 1.0


def test_pi_config_and_errors():
    cfg = pi_config(1.69, 0.1488, 16, 6, mode="clamp")
    pi = RT16.wncs_pi.PI(tuple(cfg.values()))
    assert cfg["kp_frac"] == 14 and cfg["ki_frac"] == 17  # each gain its own format
    assert cfg["kp"] == round(1.69 * 2**14) and cfg["ki_ts"] == round(0.1488 * 2**17)
    assert cfg["i_frac"] == 20  # 8 * 255 = 2040 < 2^11: Q11.20 in the 32-bit accumulator
    assert cfg["mode"] == 2 and (cfg["u_min"], cfg["u_max"], cfg["threshold"]) == (0, 255, 255)
    # hand computation of one step: e = 10 rps, u = kp e + ki_ts e = 18.388 -> 18
    assert pi.step(110 << 6, 100 << 6) == 18
    with pytest.raises(WncsError):
        pi_config(1.69, 0.1488, 16, 6, mode="bogus")
    with pytest.raises(WncsError):
        pi_config(1.69, 0.1488, 16, 6, u_min=300, u_max=255)
    with pytest.raises(WncsError):
        pi_config(1.69, 0.1488, 24, 6)


def test_allpass_three_term_form_is_the_five_product_saturating_sum():
    """The 3-term all-pass c2 (x - y2) + c1 (x1 - y1) + 2^F x2 (wncs_smith.c, WNCS_K_DELAY_3TERM) against the DF-I's
    five saturating products, on the thesis DFR table (Tustin all-pass of eq. 4.19, tau 1..511 ms): where
    allpass_three_term_bound proves it (|x| <= X, |y| <= 2^15), every step of random and extreme inputs gives the
    same integer and no saturation; the bound is the exact worst partial sum's envelope; without a bound on |x|
    (X = 2^15) the proof fails and the generator keeps the 5-product form."""
    from wncs.design import delay as delay_mod

    dens = [np.asarray(delay_mod.discrete("dfr", ms / 1000.0, TS)[1], float) for ms in range(512)]
    dens = [np.pad(d, (0, 3 - len(d))) for d in dens]
    tab, q = allpass_table(dens, 16)
    F = q.frac_bits
    x_max = 8738  # the generator's bound on the plant model's output for the thesis design (wncs-report.txt)
    bound = allpass_three_term_bound(tab, F, x_max, 16)
    c = np.asarray(tab).reshape(-1, 2)[1:]
    assert bound == int(np.max(np.abs(c[:, 0]) + np.abs(c[:, 1]))) * (x_max + 2 ** 15 + 1) + (x_max << F)
    assert bound < 2 ** 31
    assert allpass_three_term_bound(tab, F, 2 ** 15, 16) is None
    rng = np.random.default_rng(5)
    for e in (1, 2, 50, 200, 511):
        c1, c2 = int(tab[2 * e]), int(tab[2 * e + 1])
        f = _df1(RT16, [c2, c1, 1 << F], [c1, c2], F)
        xs = np.concatenate([rng.integers(-x_max, x_max + 1, 3000), np.tile([x_max, -x_max], 200),
                             np.full(300, x_max), np.full(300, -x_max)])
        for x in xs.tolist():
            x1, x2, y1, y2 = f.x[0], f.x[1], f.y[0], f.y[1]
            acc = c2 * (x - y2) + c1 * (x1 - y1) + (x2 << F)
            assert abs(acc) <= bound
            want = max(-2 ** 15, min(2 ** 15 - 1, round_shift(acc, F)))
            assert f.step(x) == want
