"""wncs.design.pi: PI gains and forms, the position algorithm, root-locus and tuner designs (thesis 2.6.2-2.7)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal

from wncs.design.discretize import DiscreteTF, c2d
from wncs.errors import WncsError
from wncs.design.pi import (
    IdealPI,
    PIController,
    PIGains,
    analyse_gains,
    closed_loop,
    design_root_locus,
    design_tuner,
    dominant_pole,
    loop_margins,
    plant_time_constant,
    round_half_away_from_zero,
    tuner_crossover_range,
)

TS = 0.02
ZOH = c2d([4.159], [1.0, 3.888], TS, "zoh")  # the correct model of eq. 2.41
THESIS = DiscreteTF([0.0, 0.0831], [1.0, -0.92], TS)  # eq. 2.44, what the thesis designed with
TUNER = PIGains(1.69, 7.44, TS)  # thesis 2.6.3.1 / eq. 2.68-2.70
ZETA, WD_WS = 0.94, 0.1  # thesis 2.6.3.2
W = np.array([0.3, 3.0, 30.0, 150.0])  # rad/s, test frequencies below Nyquist (157 rad/s)


def freq(sys, w=W):
    return np.array([complex(sys(np.exp(1j * wi * TS))) for wi in w])


# --------------------------------------------------------------------------- gains and forms


def test_ki_ts_is_the_per_sample_gain_of_eq_2_70():
    assert TUNER.ki_ts == pytest.approx(0.1488, rel=1e-12)  # 7.44 * 0.02, eq. 2.70
    assert PIGains.from_ki_ts(1.69, 0.1488, TS).ki == pytest.approx(7.44, rel=1e-12)


def test_parallel_tf_is_eq_2_55_and_zero_is_eq_2_57():
    g = PIGains(10.7, 9.13 / TS, TS)
    # eq. 2.55 assembled independently with control arithmetic: kp + ki_ts * 1/(1 - z^-1)
    zinv = control.tf([1], [1, 0], TS)
    ref = g.kp + g.ki_ts * (1 / (1 - zinv))
    # 1e-12: identical rational functions, evaluated in floating point
    np.testing.assert_allclose(freq(g.tf()), freq(ref), rtol=1e-12)
    assert g.tf().dt == TS
    z0 = control.zeros(g.tf())
    assert len(z0) == 1 and z0[0].real == pytest.approx(g.zero, rel=1e-12)
    assert g.K == pytest.approx(19.83, rel=1e-12) and g.zero == pytest.approx(10.7 / 19.83, rel=1e-12)


def test_ideal_form_eq_2_51_equals_its_parallel_conversion_eq_2_54():
    ideal = IdealPI(kc=2.0, ti=0.25, ts=TS)
    par = ideal.to_parallel()
    # eq. 2.54 from its definitions
    assert par.kp == pytest.approx(2.0 - 2.0 * TS / (2 * 0.25), rel=1e-12)
    assert par.ki_ts == pytest.approx(2.0 * TS / 0.25, rel=1e-12)
    # eq. 2.51 (trapezoid) and eq. 2.55 (parallel) are the same Gc(z); 1e-12: same rational function
    np.testing.assert_allclose(freq(ideal.tf()), freq(par.tf()), rtol=1e-12)
    back = par.to_ideal()
    assert back.kc == pytest.approx(2.0, rel=1e-12) and back.ti == pytest.approx(0.25, rel=1e-12)
    with pytest.raises(WncsError, match="below Ts/2"):
        IdealPI(1.0, TS / 4, TS).to_parallel()


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: PIGains(-1.0, 1.0, TS), "kp must be >= 0"),
        (lambda: PIGains(1.0, float("nan"), TS), "ki must be a finite number"),
        (lambda: PIGains(0.0, 0.0, TS), "both 0"),
        (lambda: PIGains(1.0, 1.0, 0.0), "ts must be > 0"),
        (lambda: PIController(TUNER, 255, 0), "u_min < u_max"),
        (lambda: PIController(TUNER, 0, 255, anti_windup="magic"), "anti_windup must be one of"),
        (lambda: PIController(TUNER, 0, 255, backcalc_gain=-1), "backcalc_gain must be >= 0"),
        (lambda: dominant_pole(1.0, 0.1), "zeta must be < 1"),
        (lambda: dominant_pole(0.5, 0.6), "wd_ws must be < 0.5"),
        (lambda: design_tuner(ZOH, TS, 95.0), "use < 90"),
        (lambda: design_tuner(ZOH, TS, 60.0, 200.0), "Nyquist"),
    ],
)
def test_bad_inputs_raise_one_line_errors(call, needle):
    with pytest.raises(WncsError) as exc:
        call()
    assert needle in str(exc.value) and "\n" not in str(exc.value)


# --------------------------------------------------------------------------- the position algorithm


def test_round_half_away_from_zero():
    assert [round_half_away_from_zero(x) for x in (2.5, -2.5, 2.4999, 0.5, -0.5, 3.0)] == [3, -3, 2, 1, -1, 3]


def test_linear_controller_equals_its_transfer_function():
    # Unbounded limits, no anti-windup: step() must be Gc(z) applied to e, checked with scipy.signal.lfilter.
    rng = np.random.default_rng(1)
    r, y = rng.normal(50, 20, 200), rng.normal(40, 20, 200)
    c = PIController(TUNER, -math.inf, math.inf, anti_windup="none")
    u = np.array([c.step(ri, yi)[0] for ri, yi in zip(r, y)])
    num, den = (np.ravel(x) for x in control.tfdata(TUNER.tf()))
    ref = scipy.signal.lfilter(num, den, r - y)
    # 1e-9 relative to the signal scale: two summation orders of the same recursion over 200 samples.
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))


def _run(mode, errors, **kw):
    c = PIController(PIGains(2.0, 50.0, TS), 0.0, 255.0, anti_windup=mode, **kw)  # ki_ts = 1.0
    out = []
    for e in errors:
        u, duty = c.step(e, 0.0)
        out.append((u, duty, c.I))
    return out


def test_thesis_mode_step_8_and_its_mirror():
    # e = 200: I_new = 200, u_raw = 400 + 200 > 255 -> u = 255, I = integral_threshold (default u_max)
    (u, duty, I), = _run("thesis", [200.0])
    assert (u, duty, I) == (255.0, 255.0, 255.0)
    (_, _, I), = _run("thesis", [200.0], integral_threshold=100.0)
    assert I == 100.0
    # e = -10: I_new = -10, u_raw = -30 < 0 -> u = u_min, I = u_min (mirror, not in the thesis)
    (u, duty, I), = _run("thesis", [-10.0])
    assert (u, duty, I) == (0.0, 0.0, 0.0)
    # inside the limits: u = u_raw = 2*10.3 + 10.3 = 30.9, duty rounds to 31
    (u, duty, I), = _run("thesis", [10.3])
    assert u == pytest.approx(30.9, rel=1e-12) and duty == 31.0 and I == pytest.approx(10.3, rel=1e-12)


def test_clamp_mode_holds_the_integral_while_pushing_into_the_limit():
    out = _run("clamp", [200.0, 200.0, -50.0])
    assert out[0] == (255.0, 255.0, 0.0)  # saturated high with e > 0: I unchanged
    assert out[1] == (255.0, 255.0, 0.0)
    # e < 0 while u_raw = -100 - 50 < 0: saturated low with e < 0 -> I unchanged, u = clamp(-100 + 0)
    assert out[2] == (0.0, 0.0, 0.0)
    # saturated high but e < 0 cannot happen with kp, ki > 0 from I = 0; integrate normally otherwise
    out = _run("clamp", [10.0, 10.0])
    assert [o[2] for o in out] == [10.0, 20.0]


def test_backcalc_mode_bleeds_the_excess_into_the_integral():
    (u, duty, I), = _run("backcalc", [200.0], backcalc_gain=0.5)
    # I = I_new + 0.5*(255 - u_raw) = 200 + 0.5*(255 - 600)
    assert u == 255.0 and I == pytest.approx(200.0 + 0.5 * (255.0 - 600.0), rel=1e-12)


def test_none_mode_winds_up_and_reset_clears():
    c = PIController(PIGains(2.0, 50.0, TS), 0.0, 255.0, anti_windup="none")
    for _ in range(3):
        c.step(200.0, 0.0)
    assert c.I == pytest.approx(600.0, rel=1e-12)
    c.reset()
    assert c.I == 0.0


# --------------------------------------------------------------------------- root locus (eq. 2.59-2.66)


def test_dominant_pole_eq_2_60_to_2_62():
    p = dominant_pole(ZETA, WD_WS)
    # |z| from z = exp(sTs), s = -zeta wn + j wd, ws Ts = 2 pi: derived here again from s
    wn_ts = 2 * math.pi * WD_WS / math.sqrt(1 - ZETA**2)
    ref = np.exp(complex(-ZETA * wn_ts, 2 * math.pi * WD_WS))
    assert p == pytest.approx(ref, rel=1e-12)
    assert abs(p) == pytest.approx(0.177, abs=5e-4)  # thesis eq. 2.60 value
    assert math.degrees(np.angle(p)) == pytest.approx(36.0, rel=1e-12)  # eq. 2.61
    assert p.real == pytest.approx(0.143, abs=5e-4) and p.imag == pytest.approx(0.104, abs=5e-4)  # eq. 2.62
    # Errata: eq. 2.60 *as printed* (sqrt around 2 pi zeta/(1 - zeta^2)) gives 0.490, not 0.177
    printed = math.exp(-math.sqrt(2 * math.pi * ZETA / (1 - ZETA**2)) * WD_WS)
    assert printed == pytest.approx(0.4905, abs=5e-5)


def test_root_locus_reproduces_the_thesis_design_on_its_model():
    d = design_root_locus(THESIS, ZETA, WD_WS, TS)
    # the thesis's 0.54, 10.7, 9.13 (eq. 2.63-2.66) within the 2 % its rounding of P, angles and z0 allows
    assert d.zero == pytest.approx(0.54, rel=0.02)
    assert d.gains.kp == pytest.approx(10.7, rel=0.02)
    assert d.gains.ki_ts == pytest.approx(9.13, rel=0.02)  # a PER-SAMPLE gain (eq. 2.66): ki = 448 1/s
    assert d.gains.ki == pytest.approx(9.13 / TS, rel=0.02)
    assert d.K == pytest.approx(19.83, rel=0.01)
    # The designed loop really has its poles at P and P* (python-control computes them independently)
    poles = control.poles(closed_loop(THESIS, d.gains))
    # 1e-9: roots of a 2nd-order polynomial, well separated
    assert np.min(np.abs(poles - d.pole)) < 1e-9 and np.min(np.abs(poles - np.conj(d.pole))) < 1e-9


def test_thesis_K_19_83_is_the_magnitude_criterion_with_the_rounded_zero_0_54():
    P = dominant_pole(ZETA, WD_WS)
    K = 1 / abs((P - 0.54) / (P - 1) * THESIS(P))
    # eq. 2.64-2.65 with z0 rounded to 0.54 gives 19.843; the thesis's 19.83 is 0.07 % off (its P is rounded)
    assert K == pytest.approx(19.83, abs=0.02)
    assert K - 0.54 * K == pytest.approx(9.13, abs=0.01)  # hence its Ki = 9.13 (exact zero: 8.96)


def test_angle_deficiency_arithmetic():
    d = design_root_locus(THESIS, ZETA, WD_WS, TS)
    a_one, a_pole = d.pole_angles_deg
    # the angles from P to the poles, recomputed with atan2 here: 173.07 and 172.37 deg, not 173.5 and 173
    P = d.pole
    assert a_one == pytest.approx(math.degrees(math.atan2(P.imag, P.real - 1)), rel=1e-12)
    assert a_pole == pytest.approx(math.degrees(math.atan2(P.imag, P.real - 0.92)), rel=1e-12)
    assert a_one == pytest.approx(173.07, abs=0.01) and a_pole == pytest.approx(172.37, abs=0.01)
    deficiency = -a_one - a_pole + 180.0
    assert d.zero_angle_deg == pytest.approx(-deficiency, abs=1e-9)
    assert d.zero_angle_deg == pytest.approx(165.44, abs=0.01)  # thesis: 166.5
    # the thesis's own +166.5 deg would put the zero at 0.576, not the 0.54 it reads off the figure
    z_thesis = P.real - P.imag / math.tan(math.radians(166.5))
    assert z_thesis == pytest.approx(0.576, abs=1e-3)


def test_root_locus_on_the_correct_zoh_model():
    d = design_root_locus(ZOH, ZETA, WD_WS, TS)
    assert d.pole_error < 1e-9  # 1e-9: see above
    # reported numbers (zero 0.5455, K 20.48, kp 11.17, ki_ts 9.31): close to the thesis because the
    # plant poles 0.9252 vs 0.92 are seen from P at almost the same angle
    assert d.zero == pytest.approx(0.5455, abs=1e-4)
    assert d.gains.kp == pytest.approx(11.17, abs=0.01) and d.gains.ki_ts == pytest.approx(9.31, abs=0.01)


def test_root_locus_gains_rise_time():
    # thesis 2.7: "rise time = 20 ms" (one sample). Linear loop on the ZOH model: the 10-90 % rise
    # happens within the first sample interval (interpolated 10.2 ms) with 57 % overshoot.
    a = analyse_gains(ZOH, design_root_locus(THESIS, ZETA, WD_WS, TS).gains)
    assert a.step.rise_time <= TS
    assert a.step.overshoot_pct == pytest.approx(57.3, abs=0.1)


def test_root_locus_unreachable_pole_raises():
    # a pole further out than the plant pole cannot be reached with the zero inside [0, 1]
    with pytest.raises(WncsError, match="change zeta or wd_ws"):
        design_root_locus(THESIS, 0.05, 0.02, TS)


# --------------------------------------------------------------------------- margins and the tuner


def test_loop_margins_of_the_thesis_tuner_gains():
    L = TUNER.tf() * ZOH.as_control()
    m = loop_margins(L)
    # Independent check of the crossover: |L(e^{jwT})| = 1 solved with brentq on the frequency response
    from scipy.optimize import brentq

    wc = brentq(lambda w: abs(L(np.exp(1j * w * TS))) - 1.0, 0.1, 100.0, xtol=1e-12)
    pm = 180.0 + math.degrees(np.angle(L(np.exp(1j * wc * TS))))
    # 1e-6: python-control solves the same crossing by polynomial roots
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-6) and m.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(83.76, abs=0.01) and m.crossover_rad_s == pytest.approx(7.478, abs=1e-3)
    # gain margin at Nyquist (L(-1) real negative): scaling the loop by it puts a closed-loop pole at z = -1
    assert m.phase_crossover_rad_s == pytest.approx(math.pi / TS, rel=1e-12)
    poles = control.poles(control.feedback(m.gain_margin * L, 1))
    assert np.min(np.abs(poles + 1)) < 1e-9  # 1e-9: polynomial roots, simple root at -1
    assert m.gain_margin == pytest.approx(13.63, abs=0.01)


def test_thesis_tuner_gains_performance():
    a = analyse_gains(ZOH, TUNER)
    # thesis 2.7 says the tuner design rises in ~180 ms; the 10-90 % rise time on the ZOH model is
    # 256 ms (errata), about one plant time constant (257 ms), 0.4 % overshoot.
    assert a.step.rise_time == pytest.approx(0.2565, abs=5e-4)
    assert abs(a.step.rise_time - 0.180) > 0.05
    assert a.step.overshoot_pct < 1.0


def test_tuner_reproduces_the_thesis_gains_from_their_own_margins():
    # closed form inverts the margins: ask for the PM and crossover 1.69/7.44 achieve, get 1.69/7.44 back
    m = loop_margins(TUNER.tf() * ZOH.as_control())
    d = design_tuner(ZOH, TS, m.phase_margin_deg, m.crossover_rad_s)
    # 1e-6: python-control's crossover is a polynomial root, good to ~1e-10; margin for accumulation
    assert d.kp == pytest.approx(1.69, rel=1e-6) and d.ki == pytest.approx(7.44, rel=1e-6)


def test_tuner_default_meets_its_targets():
    d = design_tuner(ZOH, TS)
    tau = plant_time_constant(ZOH)
    assert tau == pytest.approx(-TS / math.log(-ZOH.den[1]), rel=1e-12)
    assert tau == pytest.approx(1 / 3.888, rel=1e-12)  # ZOH maps the pole exactly
    assert d.crossover_target_rad_s == pytest.approx(2 / tau, rel=1e-12) and d.crossover_rule == "2/tau_plant"
    # achieved, measured by control.stability_margins on the discrete loop; 1e-6 as above
    gm, pm, _, _, wgc, _ = control.stability_margins(d.gains.tf() * ZOH.as_control())
    assert pm == pytest.approx(60.0, rel=1e-6) and wgc == pytest.approx(2 / tau, rel=1e-6)
    assert d.phase_margin_deg == pytest.approx(60.0, rel=1e-6)
    assert d.kp > 0 and d.ki > 0 and d.gain_margin > 2
    # reported: kp 1.156, ki 12.83 1/s; rise 177 ms, 13.5 % overshoot
    assert d.step.rise_time == pytest.approx(0.1768, abs=5e-4)


def test_tuner_crossover_range_edges_are_where_a_gain_reaches_zero():
    lo, hi = tuner_crossover_range(ZOH, TS, 60.0)
    d_lo = design_tuner(ZOH, TS, 60.0, lo * 1.0001)
    d_hi = design_tuner(ZOH, TS, 60.0, hi * 0.9999)
    # 0.01 % inside the edges: at the low edge kp -> 0, at the high edge ki_ts -> 0. The vanishing
    # gain is linear in the distance to the edge, so it is ~1e-3 of K there (measured 1.0e-3, 8.7e-5).
    assert d_lo.kp / d_lo.gains.K < 3e-3 and d_hi.ki_ts / d_hi.gains.K < 3e-3
    # and 1 % outside them the design is refused
    for w in (lo * 0.99, hi * 1.01):
        with pytest.raises(WncsError):
            design_tuner(ZOH, TS, 60.0, w)
    assert lo == pytest.approx(2.243, abs=1e-3) and hi == pytest.approx(58.25, abs=1e-2)


@pytest.mark.parametrize("w, needle", [(1.0, "raise the crossover"), (100.0, "lower the crossover")])
def test_tuner_unreachable_targets_say_what_to_change(w, needle):
    with pytest.raises(WncsError) as exc:
        design_tuner(ZOH, TS, 60.0, w)
    msg = str(exc.value)
    assert needle in msg and "between 2.243 and 58.25 rad/s" in msg and "\n" not in msg
    # the phase margin the message proposes does make this crossover feasible
    pm = float(msg.rsplit(" ", 2)[-2])
    design_tuner(ZOH, TS, pm + (1.0 if "increase" in msg else -1.0), w)
