"""wncs.design.discretize: c2d, which_method, and the thesis's eq. 2.43-2.44 (thesis 2.6.1)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal

from wncs.design.discretize import METHODS, DiscreteTF, as_discrete, c2d, which_method, zoh_expansion
from wncs.errors import WncsError

# thesis eq. 2.26: G(s) = b/(s + a), PWM counts -> rps; Ts = 20 ms (thesis 2.5)
B, A, TS = 4.159, 3.888, 0.02
NUM, DEN = [B], [1.0, A]
# the published discrete models: eq. 2.44 0.0831/(z - 0.92) and eq. 4.17 0.0832 z^-1/(1 - 0.92 z^-1)
EQ_2_44 = ([0.0, 0.0831], [1.0, -0.92])
EQ_4_17 = ([0.0, 0.0832], [1.0, -0.92])


def first_principles(method: str) -> tuple[list, list]:
    """b/(s + a) discretised by hand from each method's definition (powers of z^-1, den[0] = 1)."""
    aT = A * TS
    if method in ("zoh", "matched"):  # pole exp(-aT); DC gain b/a kept (zoh: step invariance)
        p = math.exp(-aT)
        return [0.0, B / A * (1 - p)], [1.0, -p]
    if method == "euler":  # s = (z - 1)/T  ->  bT/(z - (1 - aT))
        return [0.0, B * TS], [1.0, -(1 - aT)]
    if method == "backward":  # s = (z - 1)/(zT)  ->  bTz/((1 + aT)z - 1)
        return [B * TS / (1 + aT), 0.0], [1.0, -1 / (1 + aT)]
    if method == "tustin":  # s = 2/T (z-1)/(z+1)  ->  bT(z+1)/((2 + aT)z - (2 - aT))
        k = B * TS / (2 + aT)
        return [k, k], [1.0, -(2 - aT) / (2 + aT)]
    raise AssertionError(method)


@pytest.mark.parametrize("method", list(METHODS))
def test_c2d_matches_each_methods_definition(method):
    g = c2d(NUM, DEN, TS, method)
    num, den = first_principles(method)
    # 1e-12: the same algebra in floating point; nothing is fitted or iterated.
    np.testing.assert_allclose(g.num, num, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(g.den, den, rtol=1e-12, atol=1e-15)
    assert g.method == method and g.den[0] == 1.0 and len(g.num) == len(g.den)


def test_zoh_is_exact_at_the_sampling_instants_for_a_second_order_plant():
    # Independent check of step invariance on the thesis's 2nd-order model (eq. 2.24):
    # the discrete step response equals the continuous one at t = kTs.
    num, den = [10.84], [1.0, 338.6, 155.5]
    g = c2d(num, den, TS, "zoh")
    t = np.arange(60) * TS
    yd = control.step_response(g.as_control(), t).outputs
    yc = control.step_response(control.tf(num, den), t).outputs
    # 1e-9 of the final value 0.0697: both are exact solutions, the difference is matrix-exponential rounding.
    np.testing.assert_allclose(yd, yc, atol=1e-9 * 10.84 / 155.5)


def test_zoh_expansion_reproduces_the_zoh_model_and_corrects_eq_2_43():
    terms = zoh_expansion(NUM, DEN, TS)
    by_pole = {round(t.s_pole.real, 9): t for t in terms}
    # eq. 2.42: 4.159/(s(s + 3.888)) = (b/a)/s - (b/a)/(s + a); the residue is b/a = 1.0697 ...
    assert by_pole[0.0].residue.real == pytest.approx(B / A, rel=1e-12)
    assert by_pole[-A].residue.real == pytest.approx(-B / A, rel=1e-12)
    assert B / A == pytest.approx(1.0697, abs=5e-5)  # the thesis's own 1.0697 (eq. 2.27, 2.42-2.43)
    # ... not the 14.03 of eq. 2.43's second term (off by a factor > 13)
    assert abs(by_pole[-A].residue) < 14.03 / 13
    # and that term's pole is exp(-aTs) = 0.9252, which does not round to the printed 0.92
    assert by_pole[-A].z_pole.real == pytest.approx(math.exp(-A * TS), rel=1e-12)
    assert round(by_pole[-A].z_pole.real, 2) == 0.93
    # (1 - z^-1) * sum r z/(z - p) rebuilt with control equals c2d's ZOH
    z = control.tf([1, 0], [1], TS)
    gz = sum((t.residue.real * z / (z - t.z_pole.real) for t in terms), control.tf([0], [1], TS))
    gz = control.minreal((1 - 1 / z) * gz, verbose=False)
    w = np.array([0.1, 1.0, 10.0, 100.0])
    # 1e-10: the rebuilt TF has a cancelled pole-zero pair at z = 1, evaluated away from it.
    np.testing.assert_allclose(gz(np.exp(1j * w * TS)), c2d(NUM, DEN, TS, "zoh")(np.exp(1j * w * TS)), rtol=1e-10)


def test_thesis_eq_2_44_is_not_zoh():
    g = c2d(NUM, DEN, TS, "zoh")
    assert g.num[1] == pytest.approx(0.0800, abs=5e-5)  # ZOH: 0.0800/(z - 0.9252)
    assert -g.den[1] == pytest.approx(0.9252, abs=5e-5)
    # The published 0.0831 is 3.8 % above the ZOH gain: far beyond the 0.06 % a 3-digit rounding allows.
    assert (0.0831 - g.num[1]) / g.num[1] > 0.03
    assert abs(0.92 - (-g.den[1])) > 0.005  # beyond the rounding of a 2-decimal 0.92


@pytest.mark.parametrize("published", [EQ_2_44, EQ_4_17], ids=["eq2.44", "eq4.17"])
def test_thesis_model_is_forward_euler(published):
    m = which_method(NUM, DEN, TS, *published)
    assert m.best == "euler"
    assert m.matches == ("euler",)  # within the 1 % rounding allowance; zoh/matched are ~3.8 % off
    eu = m.candidates["euler"]
    assert eu.num[1] == pytest.approx(0.0832, abs=5e-5)  # b Ts = 0.08318
    assert -eu.den[1] == pytest.approx(0.9222, abs=5e-5)  # 1 - a Ts = 0.92224
    assert m.errors["zoh"] > 0.03 and m.errors["tustin"] == pytest.approx(1.0)


def test_dc_gain_of_the_thesis_model_is_wrong():
    thesis = DiscreteTF(*EQ_2_44, TS)
    # 0.0831/(1 - 0.92) = 1.039 (rel 1e-12: one division)
    assert thesis.dc_gain == pytest.approx(0.0831 / (1 - 0.92), rel=1e-12)
    assert thesis.dc_gain == pytest.approx(1.039, abs=5e-4)
    # every method here keeps the continuous DC gain b/a = 1.0697 (G(s=0) <-> G(z=1)); the thesis's
    # 2.9 % shortfall comes from rounding the pole 0.9222 to 0.92 (1 - p shrinks from 0.0778 to 0.08).
    for method in METHODS:
        g = c2d(NUM, DEN, TS, method)
        assert g.dc_gain == pytest.approx(B / A, rel=1e-12), method
        assert g.dc_gain == pytest.approx(float(control.dcgain(g.as_control())), rel=1e-12)
    assert (B / A - thesis.dc_gain) / (B / A) > 0.025


def test_as_control_and_back():
    g = c2d(NUM, DEN, TS, "tustin")
    sys = g.as_control()
    assert sys.dt == TS
    back = DiscreteTF.from_control(sys, "tustin")
    np.testing.assert_allclose(back.num, g.num, rtol=1e-14)
    np.testing.assert_allclose(back.den, g.den, rtol=1e-14)
    np.testing.assert_allclose(g.poles, control.poles(sys), rtol=1e-12)
    assert not g.strictly_proper and c2d(NUM, DEN, TS, "zoh").strictly_proper


def test_discrete_tf_normalises_and_pads():
    g = DiscreteTF([0.1663], [2.0, -1.84], TS)  # 0.1663/(2 - 1.84 z^-1) = 0.08315/(1 - 0.92 z^-1)
    assert g.den == (1.0, -0.92) and g.num == (0.08315, 0.0)
    assert as_discrete(g, TS) is g
    assert as_discrete(([0, 0.0831], [1, -0.92]), TS).num == (0.0, 0.0831)


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: c2d(NUM, DEN, TS, "foh"), "unknown discretisation method"),
        (lambda: c2d(NUM, DEN, 0.0, "zoh"), "ts must be"),
        (lambda: c2d([1, 2, 3], DEN, TS, "zoh"), "improper"),
        (lambda: c2d(["x"], DEN, TS, "zoh"), "list of numbers"),
        (lambda: c2d([1.0], [1.0, 0.0], TS, "matched"), "pole at s = 0"),
        (lambda: DiscreteTF([1.0], [0.0, 1.0], TS), "den[0]"),
        (lambda: as_discrete(c2d(NUM, DEN, TS), 0.01), "discretise it again"),
        (lambda: as_discrete(([0, 1], [1, -0.5])), "needs its sampling time"),
    ],
)
def test_bad_inputs_raise_one_line_errors(call, needle):
    with pytest.raises(WncsError) as exc:
        call()
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_integrating_plant_zoh_and_dc_gain():
    g = c2d([1.0], [1.0, 0.0], TS, "zoh")  # 1/s -> Ts/(z - 1)
    np.testing.assert_allclose(g.num, [0.0, TS], rtol=1e-12)
    assert g.den == (1.0, -1.0) and g.dc_gain == math.inf
    # cross-check the zoh integrator against scipy directly
    nd, dd, _ = scipy.signal.cont2discrete(([1.0], [1.0, 0.0]), TS, "zoh")
    np.testing.assert_allclose(np.ravel(nd)[-1], TS, rtol=1e-12)
