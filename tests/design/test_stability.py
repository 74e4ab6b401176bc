"""Tests of wncs.design.stability: thesis chapter 5 (Table 5.1, eq. 5.14-5.16) and the PI loop."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal

from wncs.design.thesis import THESIS_TABLE_5_1
from wncs.design import stability as st
from wncs.design.pi import PIGains
from wncs.errors import WncsError

K, A = 4.159, 3.888          # thesis eq. 5.14: G(s)H(s) = 4.159/(s + 3.888)
KP, KI, TS = 1.69, 7.44, 0.02  # thesis 2.6.3.1 and 2.5

#: Thesis Table 5.1 (delay s, phase margin deg), "calculated geometrically" (wncs.design.thesis).
TABLE_5_1 = list(THESIS_TABLE_5_1)


@pytest.fixture(scope="module")
def plant():
    return control.tf([K], [1.0, A])


def _closed_form_pm(tau):
    """Eq. 5.15/5.16 solved by hand for K/(s+a): |L| = 1 at w = sqrt(K^2 - a^2)."""
    w = math.sqrt(K * K - A * A)
    return 180.0 - math.degrees(math.atan(w / A)) - math.degrees(w * tau), w


def _pade_max_real(loop, tau, order=8):
    """Largest real part of the closed-loop poles with an order-8 Pade delay (independent check)."""
    num, den = control.pade(tau, order)
    return float(np.max(control.feedback(loop * control.tf(num, den), 1).poles().real))


def test_table_5_1_reproduced(plant):
    delays = [d for d, _ in TABLE_5_1]
    pm = st.phase_margin_vs_delay(plant, delays)
    for (d, thesis), got in zip(TABLE_5_1, pm):
        # brief: every row within 2.5 deg of the thesis's geometric reading
        assert abs(got - thesis) <= 2.5, (d, got, thesis)
        # and equal to the hand-solved eq. 5.16; 1e-6 deg is far above brentq's 1e-13 relative tolerance
        assert got == pytest.approx(_closed_form_pm(d)[0], abs=1e-6)


def test_table_5_1_row_0_6_s_is_off_in_the_thesis(plant):
    # errata: the thesis reads 106 deg at 0.6 s; eq. 5.16 gives 108.44 deg. Every other row is within
    # 1 deg (a geometric reading error), this one is 2.4 deg off, i.e. a misreading of the plot.
    pm = dict(zip([d for d, _ in TABLE_5_1], st.phase_margin_vs_delay(plant, [d for d, _ in TABLE_5_1])))
    errs = {d: abs(pm[d] - t) for d, t in TABLE_5_1}
    assert pm[0.6] == pytest.approx(108.436, abs=0.01)  # 0.01 deg: rounding of the quoted value
    assert errs[0.6] > 2.0
    assert max(e for d, e in errs.items() if d != 0.6) < 1.0


def test_zero_delay_margin_matches_python_control(plant):
    loops = [plant, st.pi_continuous(KP, KI) * plant,
             PIGains(KP, KI, TS).tf() * control.sample_system(plant, TS, "zoh")]
    for loop in loops:
        _, pm_ref, _, _, wc_ref, _ = control.stability_margins(loop)
        wc, _ = st.gain_crossovers(loop)
        # python-control solves |L| = 1 by polynomial roots; 1e-8 covers both solvers' round-off
        assert wc == pytest.approx([wc_ref], rel=1e-8)
        assert st.phase_margin_vs_delay(loop, [0.0])[0] == pytest.approx(pm_ref, abs=1e-6)


def test_delay_margin_of_the_plant(plant):
    dm = st.delay_margin(plant)
    pm0, w = _closed_form_pm(0.0)
    assert dm.crossover_rad_s == pytest.approx(w, rel=1e-10)
    assert dm.delay_s == pytest.approx(math.radians(pm0) / w, rel=1e-9)
    assert dm.delay_s == pytest.approx(1.8816, abs=1e-4)
    # independent: Pade closed loop stable 1 % below, unstable 1 % above (order-8 phase error at
    # w*tau = 2.8 rad is < 1e-6 rad, far less than the 1 % = 0.028 rad step)
    assert _pade_max_real(plant, 0.99 * dm.delay_s) < 0 < _pade_max_real(plant, 1.01 * dm.delay_s)


def test_several_gain_crossovers():
    # resonant loop, |L| > 1 only between two crossovers (4.49 and 13.37 rad/s)
    loop = 0.8 * control.tf([100.0], [1.0, 1.0, 100.0])
    wc, ph = st.gain_crossovers(loop)
    assert len(wc) == 2
    dm = st.delay_margin(loop)
    first_only = math.radians(180 + ph[0]) / wc[0]   # what a single-crossover method would return
    assert dm.crossover_rad_s == pytest.approx(wc[1])
    assert dm.delay_s < first_only / 10
    assert _pade_max_real(loop, 0.99 * dm.delay_s) < 0 < _pade_max_real(loop, 1.01 * dm.delay_s)
    # PM(tau) is the smaller of the two crossovers' eq. 5.16 lines
    tau = 0.01
    expect = min(180 + ph[i] - math.degrees(wc[i] * tau) for i in range(2))
    assert st.phase_margin_vs_delay(loop, [tau])[0] == pytest.approx(expect, abs=1e-9)


def test_pi_loop_continuous_delay_margin(plant):
    loop = st.pi_continuous(KP, KI) * plant
    dm = st.delay_margin(loop)
    assert dm.delay_s == pytest.approx(0.2094, abs=1e-4)
    assert _pade_max_real(loop, 0.99 * dm.delay_s) < 0 < _pade_max_real(loop, 1.01 * dm.delay_s)


def test_pi_loop_discrete_integer_sample_delays(plant):
    loop = PIGains(KP, KI, TS).tf() * control.sample_system(plant, TS, "zoh")
    dm = st.delay_margin(loop)
    assert dm.samples == 10
    for d, stable in ((dm.samples - 1, True), (dm.samples, False)):
        zd = control.tf([1.0], [1.0] + [0.0] * d, TS)          # z^-d
        rho = np.max(np.abs(control.feedback(loop * zd, 1).poles()))
        assert (rho < 1) == stable, (d, rho)


def test_pi_discrete_form():
    """The one discrete PI transfer function (PIGains.tf) that the stability analysis uses."""
    c = PIGains(KP, KI, TS).tf()
    # C(z) = kp + ki*Ts/(1 - z^-1): at z = -1, kp + ki*Ts/2; 1e-12: double rounding
    assert complex(c(-1.0)).real == pytest.approx(KP + KI * TS / 2, abs=1e-12)
    assert c.dt == TS


def test_zoh_delay_equivalent_integer_delay_matches_sample_system(plant):
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 60)
    t = np.arange(60) * TS
    for d in (0, 3):
        ref = control.sample_system(plant, TS, "zoh") * control.tf([1.0], [1.0] + [0.0] * d, TS)
        y_ref = control.forced_response(ref, t, u).outputs
        y = control.forced_response(st.zoh_delay_equivalent(plant, TS, d * TS), t, u).outputs
        # the same linear recursion in two realisations: round-off only
        assert np.max(np.abs(y - y_ref)) < 1e-10


def _fine_sim(plant, u, tau, sub=100):
    """Continuous simulation of G(s) fed by u held over each Ts and delayed by tau (scipy lsim, ZOH on a
    fine grid whose points include every switching instant, so it is exact up to round-off)."""
    h = TS / sub
    n = len(u) * sub
    tt = np.arange(n) * h
    idx = np.floor((tt - tau) / TS + 1e-9).astype(int)
    v = np.where(idx >= 0, u[np.clip(idx, 0, len(u) - 1)], 0.0)
    num, den = plant.num[0][0], plant.den[0][0]
    _, y, _ = scipy.signal.lsim((num, den), v, tt, interp=False)
    return y[::sub]


def test_zoh_delay_equivalent_fractional_delay_matches_continuous_simulation(plant):
    rng = np.random.default_rng(2)
    u = rng.uniform(-1, 1, 40)
    t = np.arange(40) * TS
    tau = 2.3 * TS                       # d = 2, f = 0.3 Ts: switching on the 100-point grid
    y_ref = _fine_sim(plant, u, tau)
    y = control.forced_response(st.zoh_delay_equivalent(plant, TS, tau), t, u).outputs
    assert np.max(np.abs(y - y_ref)) < 1e-9   # both exact: round-off of ~1e3 expm steps
    # the test can fail: rounding the delay to whole samples is visibly wrong
    y_round = control.forced_response(st.zoh_delay_equivalent(plant, TS, 2 * TS), t, u).outputs
    assert np.max(np.abs(y_round - y_ref)) > 1e-3
    assert st.zoh_delay_equivalent(plant, TS, tau).nstates == 1 + 3


@pytest.fixture(scope="module")
def critical_delay(plant):
    return st.discrete_critical_delay(plant, PIGains(KP, KI, TS).tf(), TS)


def test_closed_loop_spectral_radius_matches_python_control(plant):
    c = PIGains(KP, KI, TS).tf()
    for tau in (0.0, 0.05, 0.13):
        g = st.zoh_delay_equivalent(plant, TS, tau)
        ref = np.max(np.abs(control.feedback(control.series(c, g), 1).poles()))
        # eigenvalues of the same matrix built two ways; 1e-9 covers the tf2ss round trip
        assert st.closed_loop_spectral_radius(plant, c, TS, tau) == pytest.approx(ref, abs=1e-9)


def test_discrete_critical_delay_of_the_thesis_pi_loop(plant, critical_delay):
    c = PIGains(KP, KI, TS).tf()
    tc = critical_delay
    assert st.closed_loop_spectral_radius(plant, c, TS, tc - 1e-4) < 1
    assert st.closed_loop_spectral_radius(plant, c, TS, tc + 1e-4) > 1
    # cross-check with PM/w_gc of the discrete loop: the pure-phase e^{-jw tau} differs from the exact
    # fractional-delay model only through the within-sample interpolation; Ts/10 = 2 ms is 1 % of tau
    dm = st.delay_margin(c * control.sample_system(plant, TS, "zoh"))
    assert tc == pytest.approx(dm.delay_s, abs=TS / 10)
    assert tc == pytest.approx(0.1960, abs=1e-3)


def test_linear_pi_loop_is_unstable_well_before_400_ms(plant, critical_delay):
    # thesis 3.11: "at the verge of instability" at 400 ms. The linear loop is unstable from ~0.20 s
    # (continuous 0.209 s, sampled 0.196 s); at 240/300 ms saturation (0..255) bounds the oscillation.
    tc = critical_delay
    tcont = st.delay_margin(st.pi_continuous(KP, KI) * plant).delay_s
    assert tc < tcont < 0.24
    assert st.closed_loop_spectral_radius(plant, PIGains(KP, KI, TS).tf(), TS, 0.24) > 1


def test_plot_nyquist_files_and_curves(plant, tmp_path):
    res = st.plot_nyquist(plant, [0.0, 0.6], tmp_path / "plots")
    assert len(res.files) == 2 and res.overlay.name == "polar_overlay.png"
    for f in [*res.files, res.overlay]:
        data = f.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10000
    assert not list((tmp_path / "plots").glob("*.tmp"))
    c0, c6 = res.curves
    assert c0.omega[0] == 0.0 and c0.response[0] == pytest.approx(K / A, rel=1e-12)
    # the delayed curve: L(jw) e^{-jw tau} at an arbitrary grid point, evaluated by hand
    i = len(c6.omega) // 3
    w = c6.omega[i]
    assert c6.response[i] == pytest.approx(K / (1j * w + A) * np.exp(-0.6j * w), rel=1e-12)
    assert c6.phase_margin_deg == pytest.approx(_closed_form_pm(0.6)[0], abs=1e-6)
    # the crossover is a point of the curve: |L| = 1 and phase -180 + PM (1e-9: brentq's tolerance)
    j = int(np.argmin(np.abs(c6.omega - c6.crossover_rad_s[0])))
    assert c6.omega[j] == c6.crossover_rad_s[0]
    assert abs(c6.response[j]) == pytest.approx(1.0, abs=1e-9)
    assert math.degrees(np.angle(c6.response[j])) % 360 == pytest.approx((c6.phase_margin_deg - 180) % 360, abs=1e-6)


def test_plot_nyquist_discrete_loop(plant, tmp_path):
    loop = PIGains(KP, KI, TS).tf() * control.sample_system(plant, TS, "zoh")
    res = st.plot_nyquist(loop, [0.1], tmp_path)
    assert res.files[0].read_bytes()[:4] == b"\x89PNG"
    assert res.curves[0].omega[-1] == pytest.approx(math.pi / TS, rel=1e-12)


@pytest.mark.parametrize("call", [
    lambda g: st.phase_margin_vs_delay(g, [-0.1]),
    lambda g: st.phase_margin_vs_delay(g, ["x"]),
    lambda g: st.phase_margin_vs_delay("not a loop", [0.0]),
    lambda g: st.zoh_delay_equivalent(g, TS, -1.0),
    lambda g: st.zoh_delay_equivalent(g, 0.0, 0.1),
    lambda g: PIGains(KP, float("nan"), TS),
])
def test_bad_inputs_are_one_line_errors(plant, call):
    with pytest.raises(WncsError) as exc:
        call(plant)
    assert "\n" not in str(exc.value)
