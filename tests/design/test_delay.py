"""wncs.design.delay: Table 4.2 series, Tustin closed forms (eq. 4.12, 4.19, 4.20) and Table 4.3 ISE."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import simpson

from wncs.design import delay
from wncs.errors import WncsError
from wncs.design.thesis import THESIS_TABLE_4_3, THESIS_TABLE_4_3_RANKING
from wncs.registry import SERIES_DELAY_MODELS, DelayModel

KINDS = DelayModel.values()
SERIES_KINDS = tuple(m.value for m in SERIES_DELAY_MODELS)

TAUS = (0.0, 0.001, 0.013, 0.02, 0.04, 0.06, 0.08, 0.12, 0.24, 0.3, 1.0, 2.7)
TSS = (0.02, 0.01, 0.005)

THESIS_TABLE_43 = THESIS_TABLE_4_3  # the thesis's printed values (wncs.design.thesis)
THESIS_RANKING = list(THESIS_TABLE_4_3_RANKING)


def _ctrl_pade(tau, n):
    num, den = control.pade(tau, n)
    return control.tf(num, den)


def _tf_to_zinv(sysd):
    """Descending-z TF of equal num/den degree -> coefficients of z^0, z^-1, ..., den[0] = 1."""
    num = np.atleast_1d(np.squeeze(sysd.num[0][0]))
    den = np.atleast_1d(np.squeeze(sysd.den[0][0]))
    num = np.concatenate([np.zeros(len(den) - len(num)), num])
    return num / den[0], den / den[0]


# --------------------------------------------------------------------------- Table 4.2
@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("tau", [0.04, 0.3, 1.0])
def test_pade_equals_python_control(order, tau):
    ours = delay.continuous("pade", tau, order)
    ref = _ctrl_pade(tau, order)
    # both normalised to a monic denominator; 1e-12 relative is rounding of a few flops
    for a, b in ((ours.num[0][0], ref.num[0][0]), (ours.den[0][0], ref.den[0][0])):
        scale_a, scale_b = ours.den[0][0][0], ref.den[0][0][0]
        np.testing.assert_allclose(np.asarray(a) / scale_a, np.asarray(b) / scale_b, rtol=1e-12)


def test_product_halves_are_taylor_of_exp():
    # e^{-x/2} - num(x) = O(x^3) with leading term -(x/2)^3/6; den likewise for e^{+x/2}.
    num, den = delay.series("product")
    for x in (1e-2, 2e-3):
        assert np.polyval(num[::-1], x) - math.exp(-x / 2) == pytest.approx((x / 2) ** 3 / 6, rel=2e-2)
        assert math.exp(x / 2) - np.polyval(den[::-1], x) == pytest.approx((x / 2) ** 3 / 6, rel=2e-2)
    assert num[2] == 0.125 and den[1] == 0.5  # Table 4.2: 0.5, 0.125 (exact binary fractions)


@pytest.mark.parametrize("tau", [0.08, 1.0])
def test_laguerre_is_two_first_order_pade_sections(tau):
    ref = _ctrl_pade(tau / 2, 1) * _ctrl_pade(tau / 2, 1)
    ours = delay.continuous("laguerre", tau)
    w = np.logspace(-2, 2, 9) / tau
    # frequency responses of two independent constructions: rounding-level agreement
    np.testing.assert_allclose(ours(1j * w), ref(1j * w), rtol=1e-12, atol=1e-14)
    num, den = delay.series("laguerre")
    assert num[2] == pytest.approx(1 / 16, abs=0) and den[1] == 0.5  # Table 4.2: 0.5, 0.0625


def test_table42_printed_pade_constant_is_rounded_one_twelfth():
    num, _ = delay.series("pade")
    assert num[2] == pytest.approx(1 / 12, rel=1e-14)
    assert abs(num[2] - 0.0833) < 5e-5  # Table 4.2 prints 4 decimals


@pytest.mark.parametrize("kind", SERIES_KINDS)
def test_continuous_unit_dc_gain_and_stability(kind):
    g = delay.continuous(kind, 0.08)
    assert control.dcgain(g) == pytest.approx(1.0, abs=1e-12)
    poles = g.poles()
    if kind == "marshall":  # 1 + x^2/16: undamped poles at +-4j/tau (why its ISE never settles)
        np.testing.assert_allclose(np.sort(poles.imag), [-4 / 0.08, 4 / 0.08], rtol=1e-12)
        assert np.all(np.abs(poles.real) < 1e-9)
    else:
        assert np.all(poles.real < 0)


def test_bad_kind_and_order():
    with pytest.raises(WncsError, match="unknown delay model 'taylor'"):
        delay.series("taylor")
    with pytest.raises(WncsError, match="Pade order must be 1 or 2"):
        delay.series("pade", 3)
    with pytest.raises(WncsError, match="applies only to the pade model"):
        delay.discrete("dfr", 0.1, 0.02, order=1)
    with pytest.raises(WncsError, match="tau must be"):
        delay.discrete("dfr", -0.1, 0.02)
    with pytest.raises(WncsError, match="ts must be"):
        delay.discrete("dfr", 0.1, 0.0)
    with pytest.raises(WncsError, match="not a rational series"):
        delay.continuous("exact", 0.1)


# --------------------------------------------------------------------------- Tustin
@pytest.mark.parametrize("n", [1, 2, 3])
def test_tustin_matrix_definition(n):
    m = delay.tustin_matrix(n)
    assert m.dtype.kind == "i"
    for q in (0.3, -1.7, 2.0):
        for k in range(n + 1):
            assert np.polyval(m[::-1, k], q) == pytest.approx((1 - q) ** k * (1 + q) ** (n - k), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("ts", TSS)
@pytest.mark.parametrize("order", [1, 2])
def test_discrete_pade_equals_python_control_tustin(order, ts):
    for tau in TAUS[1:]:
        ours = delay.discrete("pade", tau, ts, order)
        ref = _tf_to_zinv(control.sample_system(_ctrl_pade(tau, order), ts, method="tustin"))
        np.testing.assert_allclose(ours[0], ref[0], rtol=0, atol=1e-9)  # the brief's 1e-9
        np.testing.assert_allclose(ours[1], ref[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["dfr", "marshall", "product", "laguerre", "paynter"])
def test_discrete_series_equal_python_control_tustin(kind):
    for tau in TAUS[1:]:
        ours = delay.discrete(kind, tau, 0.02)
        ref = _tf_to_zinv(control.sample_system(delay.continuous(kind, tau), 0.02, method="tustin"))
        np.testing.assert_allclose(ours[0], ref[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours[1], ref[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("ts", TSS)
def test_every_discrete_model_has_unit_dc_gain(kind, ts):
    for tau in TAUS:
        num, den = delay.discrete(kind, tau, ts)
        assert den[0] == 1.0
        # sum(num) = sum(den) = 2^n exactly in exact arithmetic (every A^k term carries a (1 - q)
        # factor that vanishes at z = 1); in floats the sum cancels terms of size ~A^n, so the
        # tolerance is a few ulps of the coefficients' magnitude
        scale = np.abs(num).sum() + np.abs(den).sum()
        assert abs(num.sum() - den.sum()) <= 8 * np.finfo(float).eps * scale


@pytest.mark.parametrize("kind", KINDS)
def test_tau_zero_is_identity(kind):
    num, den = delay.discrete(kind, 0.0, 0.02)
    assert num[0] == 1.0 and not num[1:].any() and den[0] == 1.0 and not den[1:].any()


def test_exact_is_linear_interpolation_ring_buffer():
    num, den = delay.discrete("exact", 0.05, 0.02)  # d = 2.5 samples
    np.testing.assert_allclose(num, [0, 0, 0.5, 0.5], atol=1e-12)
    assert list(den) == [1.0]
    num, _ = delay.discrete("exact", 0.06, 0.02)  # 0.06/0.02 = 2.9999999999999996 in floats
    assert list(num) == [0, 0, 0, 1.0]
    for tau in (0.013, 0.07, 0.1234):
        num, _ = delay.discrete("exact", tau, 0.01)
        # the DC group delay sum(j h_j)/sum(h_j) of the interpolating FIR is exactly d = tau/ts
        assert (np.arange(len(num)) @ num) / num.sum() == pytest.approx(tau / 0.01, rel=1e-12)


def test_tustin_polynomials_reproduce_discrete():
    pn, pd = delay.tustin_polynomials("dfr")
    tau, ts = 0.08, 0.01
    a = 2 * tau / ts
    powers = a ** np.arange(pn.shape[1])
    num, den = pn @ powers, pd @ powers
    ours = delay.discrete("dfr", tau, ts)
    np.testing.assert_allclose(num / den[0], ours[0], rtol=1e-13)
    np.testing.assert_allclose(den / den[0], ours[1], rtol=1e-13)


# --------------------------------------------------------------------------- thesis closed forms
def _eq412(tau):
    """Eq. 4.12 transcribed: ((2 - 100 tau) z + (2 + 100 tau)) / ((2 + 100 tau) z + (2 - 100 tau))."""
    num = np.array([2 - 100 * tau, 2 + 100 * tau])  # z^1, z^0  == z^0, z^-1 after dividing by z
    den = np.array([2 + 100 * tau, 2 - 100 * tau])
    return num / den[0], den / den[0]


def _eq419(tau):
    """Eq. 4.19 transcribed: (c z^2 + d z + e) / (e z^2 + d z + c)."""
    c = 1 + 100 * tau * (9.54 * tau - 0.49)
    d = 2 - 100 * tau * (9.54 * tau + 0.49) - 100 * tau * (9.54 * tau - 0.49)
    e = 1 + 100 * tau * (9.54 * tau + 0.49)
    return np.array([c, d, e]) / e, np.array([e, d, c]) / e


def _eq420(tau):
    """Eq. 4.20 transcribed as printed: (a z^2 + b z - c) / (d z^2 + e z + f), A = 100 tau."""
    A = 100 * tau
    a, b, c, d, e, f = 12 - 6 * A + A**2, 24 + 2 * A, 6 + A, 12 + 6 * A + A**2, 24 - 2 * A, A - 6
    return np.array([a, b, -c]) / d, np.array([d, e, f]) / d


def _eq420_corrected(tau, ts=0.02):
    """Eq. 4.20 with a..f corrected (A = 2 tau / Ts): b = e = 24 - 2A^2, c = 12 + 6A + A^2 (plus sign), f = 12 - 6A + A^2."""
    A = 2 * tau / ts
    a, b, c = 12 - 6 * A + A**2, 24 - 2 * A**2, 12 + 6 * A + A**2
    return np.array([a, b, c]) / c, np.array([c, b, a]) / c


def test_eq412_is_first_order_pade_with_2_over_ts_hardwired_to_100():
    """Eq. 4.12 is right for e^{-tau s} at Ts = 0.02 s only: '100' is 2/Ts.

    The thesis also writes eq. 4.8 as e^{+tau_d s} ~ (2 - tau_d s)/(2 + tau_d s) (it is
    e^{-tau s}) and eq. 4.4 calls tau_d the sampling period while eq. 4.8-4.12 use the
    same symbol for the delay.
    """
    for tau in TAUS[1:]:
        th = _eq412(tau)
        ours = delay.discrete("pade", tau, 0.02, order=1)
        np.testing.assert_allclose(th[0], ours[0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(th[1], ours[1], rtol=1e-12, atol=1e-14)
    # at Ts = 0.01 the hard-wired 100 is wrong (2/Ts = 200): the pole moves visibly
    ours = delay.discrete("pade", 0.08, 0.01, order=1)
    assert abs(_eq412(0.08)[1][1] - ours[1][1]) > 0.1


def test_eq48_sign_misprint():
    x = 0.1
    approx = (2 - x) / (2 + x)
    assert abs(approx - math.exp(-x)) < 1e-4  # first-order Pade error x^3/12 = 8.3e-5
    assert abs(approx - math.exp(+x)) > 0.2  # not an approximation of e^{+tau s}


def test_eq419_dfr_closed_form_is_correct_at_ts_20ms():
    for tau in TAUS[1:]:
        th = _eq419(tau)
        ours = delay.discrete("dfr", tau, 0.02)
        np.testing.assert_allclose(th[0], ours[0], rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(th[1], ours[1], rtol=1e-12, atol=1e-13)


def test_eq420_pade_closed_form_is_misprinted():
    for tau in (0.04, 0.08, 0.3):
        num, den = _eq420(tau)
        A = 100 * tau
        # printed form: DC gain (30 - 5A + A^2)/(30 + 5A + A^2) != 1
        assert num.sum() / den.sum() == pytest.approx((30 - 5 * A + A**2) / (30 + 5 * A + A**2), rel=1e-12)
        assert abs(num.sum() / den.sum() - 1) > 0.1
        ours = delay.discrete("pade", tau, 0.02, order=2)
        assert ours[0].sum() / ours[1].sum() == pytest.approx(1.0, abs=1e-12)
        ref = _tf_to_zinv(control.sample_system(_ctrl_pade(tau, 2), 0.02, method="tustin"))
        cor = _eq420_corrected(tau)
        for got, want in ((ours, ref), (cor, ref)):
            np.testing.assert_allclose(got[0], want[0], atol=1e-12)
            np.testing.assert_allclose(got[1], want[1], atol=1e-12)
        # a = 12 - 6A + A^2 and d = 12 + 6A + A^2 are right (leading coefficients)
        assert num[0] == pytest.approx(ours[0][0], rel=1e-12)


# --------------------------------------------------------------------------- ISE (Table 4.3)
def _ise_grid(kind, tau, horizon, per_tau=400):
    """Independent ISE: python-control step response on a fine grid, Simpson per piece.

    The pieces [0, tau] and [tau, T] meet at the exact step's discontinuity, so each
    integrand is smooth; Simpson's error ~ T h^4 max|f^(4)|/180 is < 1e-8 relative at 400 points per tau.
    """
    g = delay.continuous(kind, tau)
    n = int(round(per_tau * horizon / tau))
    t = np.linspace(0, horizon, n + 1)  # t[per_tau] == tau: the grid has a point at the jump
    y = control.step_response(g, T=t).outputs
    k = per_tau
    return simpson(y[: k + 1] ** 2, x=t[: k + 1]) + simpson((y[k:] - 1) ** 2, x=t[k:])


@pytest.mark.parametrize("kind", SERIES_KINDS)
def test_ise_exact_equals_fine_grid(kind):
    assert delay.step_ise(kind, 1.0, 20.0) == pytest.approx(_ise_grid(kind, 1.0, 20.0), rel=1e-6)


def test_marshall_ise_closed_form():
    """Marshall step response is 1 - 2 cos(4 t/tau): ISE = 2T + tau (1 - sin 4 + sin(8T/tau)/4)."""
    T = 20.0
    for tau in delay.THESIS_ISE_TAUS:
        ref = 2 * T + tau * (1 - math.sin(4) + math.sin(8 * T / tau) / 4)
        assert delay.step_ise("marshall", tau, T) == pytest.approx(ref, rel=1e-9)


def test_horizon_inferred_from_marshall_row():
    thesis = THESIS_TABLE_43["marshall"][-1]  # tau = 1 s, least affected by solver step size
    errs = {T: abs(delay.step_ise("marshall", 1.0, T) - thesis) / thesis for T in range(10, 31)}
    assert min(errs, key=errs.get) == 20 == delay.THESIS_ISE_HORIZON
    # +-1 s of horizon moves the ISE by +-2 (4.8 %); T = 20 s matches to 0.16 %
    assert errs[20] < 0.005 and errs[19] > 0.03 and errs[21] > 0.03


def test_ise_table_within_20_percent_of_thesis():
    ours = delay.ise_table()
    for kind, row in THESIS_TABLE_43.items():
        if kind == "marshall":
            continue  # horizon-dominated; see test_horizon_inferred_from_marshall_row
        for o, t in zip(ours[kind], row):
            assert o == pytest.approx(t, rel=0.20), kind


def test_ise_is_proportional_to_tau():
    """ISE(tau) = tau * int_0^{T/tau} g(u)^2 du -> tau * I_inf once the response has settled."""
    taus = (0.04, 0.12, 0.3, 1.0, 2.0)
    for kind in ("pade", "product", "laguerre", "paynter", "dfr"):
        per_tau = [delay.step_ise(kind, t, 40.0) / t for t in taus]
        # slowest mode (Paynter, Re = -1.23/tau) leaves e^{-2*1.23*19} ~ 1e-20 unsettled
        np.testing.assert_allclose(per_tau, per_tau[0], rtol=1e-9)
    marshall = [delay.step_ise("marshall", t, 40.0) / t for t in taus]
    assert marshall[0] / marshall[-1] > 10  # never settles: ISE ~ 2T, not proportional to tau


def test_ise_ranking_differs_from_thesis():
    ours = delay.ise_table(taus=(1.0,))
    stable = [k for k in SERIES_KINDS if k != "marshall"]
    ranking = sorted(stable, key=lambda k: ours[k][0])
    assert ranking == ["product", "dfr", "paynter", "pade", "laguerre"]
    assert ranking != THESIS_RANKING
    # the gaps are far above the integration error (test_ise_exact_equals_fine_grid: 1e-6)
    assert ours["dfr"][0] / ours["product"][0] > 1.05


def test_thesis_average_column_is_not_the_row_mean():
    """Table 4.3's 'Average ISE' is 1.21x the mean of each row (e.g. Pade 0.0592 vs 0.04884)."""
    thesis_avg = {"pade": 0.0592, "product": 0.05516, "laguerre": 0.06964, "paynter": 0.05962, "dfr": 0.05482}
    for kind, avg in thesis_avg.items():
        assert avg / np.mean(THESIS_TABLE_43[kind]) == pytest.approx(1.21, abs=0.01)
    # ours: the mean of the row, and the ranking by average equals the ranking at any tau
    ours = delay.ise_table()
    by_avg = sorted(thesis_avg, key=lambda k: np.mean(ours[k]))
    assert by_avg == sorted(thesis_avg, key=lambda k: ours[k][0])
