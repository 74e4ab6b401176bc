"""wncs.design.metrics: step metrics, multi-step profiles, and the sample-by-sample loop."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.integrate

from wncs.design.discretize import c2d
from wncs.errors import WncsError
from wncs.design.metrics import profile_metrics, simulate_loop, step_metrics
from wncs.design.pi import PIController, PIGains

TS = 0.02
ZOH = c2d([4.159], [1.0, 3.888], TS, "zoh")
TUNER = PIGains(1.69, 7.44, TS)
TAU = 0.25


def test_first_order_step_against_closed_forms():
    # y = 1 - exp(-t/tau): rise time tau ln 9, 2 % settling tau ln 50, IAE tau, ISE tau/2
    dt = 1e-4
    t = np.arange(0, 3.0, dt)
    y = 1 - np.exp(-t / TAU)
    m = step_metrics(t, y, 1.0)
    # linear interpolation between samples 0.1 ms apart: error < dt^2 * max|y''| ~ 1e-7 s
    assert m.rise_time == pytest.approx(TAU * math.log(9), abs=1e-6)
    # settling has sample resolution (first sample inside the band): within one dt
    assert m.settling_time == pytest.approx(TAU * math.log(50), abs=dt)
    # trapezoid error ~ dt^2/12 * int|e''| = 1e-8/12/tau; plus the tail beyond 3 s, tau e^-12 ~ 1.5e-6
    assert m.iae == pytest.approx(TAU, abs=2e-6) and m.ise == pytest.approx(TAU / 2, abs=2e-6)
    assert m.overshoot_pct == 0.0 and m.steady_state_error == pytest.approx(0.0, abs=1e-4)
    # with a constant setpoint the held-r integral is scipy's trapezoid (same sums, 1e-12)
    assert m.iae == pytest.approx(scipy.integrate.trapezoid(np.abs(1 - y), t), rel=1e-12)


def test_second_order_step_against_closed_form_and_control_step_info():
    zeta, wn = 0.3, 10.0
    sys = control.tf([wn**2], [1, 2 * zeta * wn, wn**2])
    t = np.linspace(0, 3, 30001)
    y = control.step_response(sys, t).outputs
    m = step_metrics(t, y, 1.0)
    info = control.step_info(sys, t)
    # overshoot exp(-pi zeta/sqrt(1 - zeta^2)) in closed form; 1e-4 % from the 0.1 ms grid near the peak
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=1e-4)
    # python-control's stepinfo uses the same 10-90 % and 2 % definitions (on the final value, which is 1
    # here); it picks samples without interpolation, so agreement is to one grid step 1e-4 s
    assert m.rise_time == pytest.approx(info["RiseTime"], abs=2e-4)
    assert m.settling_time == pytest.approx(info["SettlingTime"], abs=2e-4)
    assert m.peak == pytest.approx(info["Peak"], rel=1e-9)


def test_downward_step_and_offset_start():
    t = np.arange(0, 3.0, 1e-3)
    y = 150 - 90 * (1 - np.exp(-t / TAU))  # 150 -> 60
    m = step_metrics(t + 8.0, y, 60.0)
    assert m.step == -90.0 and m.t0 == 8.0
    # times are relative to the segment start; interpolation error < 1e-6 s on a 1 ms grid
    assert m.rise_time == pytest.approx(TAU * math.log(9), abs=1e-6)
    assert m.overshoot_pct == 0.0


def test_control_effort_definition():
    t = np.arange(11) * TS
    u = np.full(11, 100.0)
    m = step_metrics(t, np.zeros(11), 1.0, u=u)
    # held u: sum u_k^2 dt over the 10 intervals = 100^2 * 0.2 s (exact arithmetic up to rounding)
    assert m.control_effort == pytest.approx(100.0**2 * 10 * TS, rel=1e-12)
    assert m.u_peak == 100.0 and m.u_variation == 0.0
    # never reaching the setpoint: rise and settling are undefined, steady-state error is the whole step
    assert math.isnan(m.rise_time) and math.isnan(m.settling_time) and m.steady_state_error == 1.0


def test_profile_metrics_segments_and_aggregate():
    t = np.arange(0, 8.0, 1e-3)
    r = np.where(t < 4.0, 100.0, 150.0)
    y = np.where(t < 4.0, 100 * (1 - np.exp(-t / TAU)), 100 + 50 * (1 - np.exp(-(t - 4.0) / TAU)))
    pm = profile_metrics(t, y, r)
    assert len(pm.segments) == 2
    assert [s.t0 for s in pm.segments] == [0.0, pytest.approx(4.0, abs=1e-9)]
    # both segments are first-order steps: same rise time (1 ms grid, interpolation error < 1e-6 s)
    for s in pm.segments:
        assert s.rise_time == pytest.approx(TAU * math.log(9), abs=1e-6)
    # whole-record IAE = 100 tau + 50 tau (tails e^-16 negligible; trapezoid error ~1e-5)
    assert pm.iae == pytest.approx(150 * TAU, rel=1e-4)
    assert pm.rise_time_max == pytest.approx(TAU * math.log(9), abs=1e-6)


def test_simulate_loop_matches_the_linear_closed_loop():
    # unsaturated, unrounded: the sample-by-sample loop equals control.feedback + forced_response
    n = 400
    r = np.where(np.arange(n) < 200, 100.0, 60.0)
    c = PIController(TUNER, -math.inf, math.inf, anti_windup="none")
    res = simulate_loop(ZOH, c, r, n, rounding=False)
    cl = control.feedback(TUNER.tf() * ZOH.as_control(), 1)
    ref = np.asarray(control.forced_response(cl, res.t, r).outputs).ravel()
    # 1e-9 rps on signals of ~100 rps: two evaluation orders of the same linear recursion
    np.testing.assert_allclose(res.y, ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(res.applied, res.u)


def test_simulate_loop_with_actuator_limits_and_rounding():
    c = PIController(PIGains.from_ki_ts(10.69, 8.96, TS), 0.0, 255.0)  # root-locus gains, thesis model
    res = simulate_loop(ZOH, c, 100.0, 200)
    assert np.all(res.duty == np.round(res.duty)) and res.duty.min() >= 0 and res.duty.max() == 255.0
    np.testing.assert_array_equal(res.applied, res.duty)
    m = step_metrics(res.t, res.y, res.r, res.applied)
    # saturated at 255 the motor can only rise as fast as full PWM allows: the 10-90 % rise time is
    # ~93 ms, not the 10 ms of the linear loop (thesis 2.7's "20 ms" ignores the limit)
    assert m.rise_time == pytest.approx(0.0933, abs=5e-4)
    # full-PWM rise from first principles: y = 255 K (1 - p^k) with p the ZOH pole; 90 % crossing bound
    p = -ZOH.den[1]
    k90 = math.log(1 - 90.0 / (255 * ZOH.dc_gain)) / math.log(p)
    assert m.rise_time <= k90 * TS
    assert abs(m.steady_state_error) < 0.5  # duty quantum 1 count = 1.07 rps; integral action centres it


def test_thesis_claim_root_locus_settles_slower_holds_only_without_anti_windup():
    # thesis 2.7: the root-locus design's settling time is "quite larger" than the tuner's. Linear loops:
    # 80 ms vs 420 ms (false). Saturated at 0..255 with a plain output clamp (Simulink's PID block default,
    # no anti-windup) it holds: 0.50 s vs 0.42 s; with the thesis's step-8 anti-windup it is 0.18 s again.
    rl = PIGains.from_ki_ts(10.69, 8.96, TS)
    settle = {}
    for name, gains, mode in (("rl_none", rl, "none"), ("rl_thesis", rl, "thesis"), ("tuner", TUNER, "none")):
        res = simulate_loop(ZOH, PIController(gains, 0.0, 255.0, anti_windup=mode), 100.0, 200)
        settle[name] = step_metrics(res.t, res.y, res.r).settling_time
    # sample resolution: settling times are multiples of Ts, compared with one sample of slack
    assert settle["rl_none"] == pytest.approx(0.50, abs=TS) and settle["tuner"] == pytest.approx(0.42, abs=TS)
    assert settle["rl_thesis"] == pytest.approx(0.18, abs=TS)


def test_thesis_profile_with_the_tuner_gains():
    r = np.repeat([100.0, 150.0, 60.0, 120.0], 200)  # default.toml profile, 4 s per step
    res = simulate_loop(ZOH, PIController(TUNER, 0.0, 255.0), r, r.size)
    pm = res.metrics()
    assert len(pm.segments) == 4
    # the upward steps stay unsaturated (peak duty 185 < 255): rise time = the linear 0.256 s within 2 ms
    # (rounding of the duty changes the trajectory by < 1 rps)
    for s in (pm.segments[0], pm.segments[1], pm.segments[3]):
        assert s.rise_time == pytest.approx(0.2565, abs=2e-3)
    # the step down saturates at 0 PWM (coasting): the thesis anti-windup mirror resets I to 0 -> 17.5 % undershoot
    assert pm.segments[2].overshoot_pct == pytest.approx(17.5, abs=0.5)
    assert pm.steady_state_error_max_abs < 0.1


def test_sensor_quantisation():
    c = PIController(TUNER, 0.0, 255.0)
    res = simulate_loop(ZOH, c, 100.0, 300, sensor_resolution=2.5)
    assert np.all(np.abs(res.y_meas / 2.5 - np.round(res.y_meas / 2.5)) < 1e-12)
    assert np.max(np.abs(res.y_meas - res.y)) <= 1.25 + 1e-12


@pytest.mark.parametrize(
    "call, needle",
    [
        (lambda: step_metrics([0.0], [0.0], 1.0), "at least 2"),
        (lambda: step_metrics([0.0, 0.0], [0.0, 1.0], 1.0), "strictly increasing"),
        (lambda: step_metrics([0.0, 1.0], [0.0, 1.0, 2.0], 1.0), "one value per time sample"),
        (lambda: step_metrics([0.0, 1.0], [0.0, np.nan], 1.0), "non-finite"),
        (lambda: step_metrics([0.0, 1.0], [0.0, 1.0], 1.0, settle_band=2), "settle_band"),
        (lambda: simulate_loop(c2d([4.159], [1, 3.888], TS, "tustin"), PIController(TUNER, 0, 255), 1.0, 10), "b0 != 0"),
        (lambda: simulate_loop(ZOH, PIController(TUNER, 0, 255), 1.0, 0), "positive number of samples"),
    ],
)
def test_bad_inputs_raise_one_line_errors(call, needle):
    with pytest.raises(WncsError) as exc:
        call()
    assert needle in str(exc.value) and "\n" not in str(exc.value)


# --------------------------------------------------------------------------- loop_verdict


def _verdict_case(kind):
    """Two setpoint steps (100 then 150 rps at 5 s), 20 ms samples; the second step's response by kind."""
    t = np.arange(0, 10, 0.02)
    r = np.where(t < 5, 100.0, 150.0)
    y = np.where(t < 5, 100 * (1 - np.exp(-t / 0.3)), 100 + 50 * (1 - np.exp(-(t - 5) / 0.3)))
    after = t > 5
    if kind == "limit-cycle":      # a 10 rps swing at 2 Hz that never dies out
        y = y + np.where(after, 10 * np.sin(2 * np.pi * 2 * t), 0)
    elif kind == "diverging":      # a swing growing e-fold a second
        y = y + np.where(after, np.exp(t - 5) * np.sin(2 * np.pi * t), 0)
    elif kind == "slow":           # a 3 s time constant: not settled in 5 s, but no swing
        y = np.where(t < 5, 100 * (1 - np.exp(-t / 3)), 100 * (1 - np.exp(-5 / 3)) + 60 * (1 - np.exp(-(t - 5) / 3)))
    elif kind == "decaying":       # a 30 rps swing dying out in about a second
        y = y + np.where(after, 30 * np.exp(-3 * (t - 5)) * np.sin(2 * np.pi * 2 * (t - 5)), 0)
    elif kind == "dither":         # within one 2.5 rps encoder count of the setpoint: settled with quantum 2.5
        y = y + np.where(after, 2.0 * np.sign(np.sin(2 * np.pi * 3 * t)), 0)
    return t, y, r


@pytest.mark.parametrize("kind, quantum, expected", [
    ("good", 0.0, (True, False, False)),
    ("limit-cycle", 0.0, (False, True, False)),
    ("diverging", 0.0, (False, False, True)),
    ("slow", 0.0, (False, False, False)),
    ("decaying", 0.0, (True, False, False)),
    ("dither", 0.0, (False, True, False)),     # a 2 rps swing is outside a 1 rps band (2 % of 50 rps) ...
    ("dither", 2.5, (True, False, False)),     # ... and inside one count: what whole counts can hold
])
def test_loop_verdict(kind, quantum, expected):
    from wncs.design.metrics import loop_verdict

    t, y, r = _verdict_case(kind)
    v = loop_verdict(t, y, r, quantum=quantum)
    assert (v["settled"], v["limit_cycle"], v["diverging"]) == expected, v


def test_loop_verdict_leaves_out_a_run_stopped_just_after_a_step():
    """A run that ends 0.1 s into a new step has not failed to settle it: that segment is not judged."""
    from wncs.design.metrics import loop_verdict

    t, y, r = _verdict_case("good")
    t = np.r_[t, t[-1] + 0.02 * np.arange(1, 6)]
    y = np.r_[y, np.full(5, y[-1])]
    r = np.r_[r, np.full(5, 60.0)]
    assert loop_verdict(t, y, r)["settled"]
    assert not loop_verdict(t[:-5], np.r_[y[:-10], np.full(5, 120.0)], r[:-5])["settled"]
