"""wncs.design.ident: CSV loading, eq. 2.7/2.25, ARX (eq. 2.8-2.16), continuous output-error fits.

Reference data come from python-control 0.10.2 (ZOH discretisation and
forced responses), the simulator wncs.sim.plant, and the real recording in
tests/data/real-motor.
"""

import json
import math

import control as ct
import numpy as np
import pytest

from conftest import DATA, assert_raises_one_line
from wncs.errors import WncsError
from wncs.design.ident import (
    ORDER_RULE_POINTS,
    Scaling,
    TfModel,
    arx,
    load_csv,
    make_data,
    normalise,
    percent_fit,
    select_order,
    tfest,
    to_plant_json,
    validate,
)
from wncs.sim.plant import THESIS_DEN, THESIS_NUM, random_potentiometer, thesis_like_datasets

REAL = DATA / "real-motor" / "step_pwm255_20ms.csv"
TS = 0.02
K_TRUE = THESIS_NUM[0] / THESIS_DEN[1]  # 1.0697
TAU_TRUE = 1.0 / THESIS_DEN[1]  # 0.2572 s


def _data(exp, source="<sim>"):
    return make_data(exp.t, exp.duty, exp.rps, source=source)


@pytest.fixture(scope="module")
def thesis_data():
    ident, val = thesis_like_datasets(seed=0, noise=True)
    return _data(ident, "ident"), _data(val, "val")


def _zoh_response(num, den, u, ts, x0_speed=0.0, integrate=False):
    """python-control reference: ZOH samples y[k] (before u[k] acts) from an initial speed."""
    g = ct.tf(list(num), list(den))
    if integrate:
        g = g * ct.tf([1], [1, 0])
    sys = ct.c2d(ct.ss(g), ts, method="zoh")
    x0 = np.zeros(sys.nstates)
    if x0_speed:
        # a state with output x0_speed (least-norm; any such state starts a transient)
        x0 = np.linalg.pinv(np.atleast_2d(sys.C)) @ np.array([x0_speed])
    res = ct.forced_response(sys, T=np.arange(len(u)) * ts, U=u, X0=x0)
    return np.asarray(res.outputs)


# --------------------------------------------------------------------------- load_csv


def test_load_real_recording():
    d = load_csv(REAL)
    assert len(d) == 85
    assert d.names == {"time": "time_ms", "input": "pwm", "output": "rpm"}
    assert d.units == {"input": "pwm", "output": "rpm", "time": "s"}
    assert d.time_unit_detected == "ms" and "column name" in d.time_unit_reason
    assert d.ts == pytest.approx(0.020, abs=1e-15)
    assert d.t[0] == pytest.approx(0.32) and np.all(d.u == 255)


@pytest.mark.parametrize(
    "header, times, unit, reason",
    [
        ("t,pwm,rps", [0, 20, 40], "ms", "median step 20"),  # no suffix, step > 1: ms
        ("time,duty,speed", [0.0, 0.02, 0.04], "s", "median step 0.02"),
        ("time_s,u,y", [0.0, 0.02, 0.04], "s", "column name"),
        ("t_ms,input,output", [0, 20, 40], "ms", "column name"),
    ],
)
def test_time_unit_from_suffix_or_detected(tmp_path, header, times, unit, reason):
    step = times[1] - times[0]
    rows = [f"{i * step},{100},{2.5 * (i % 3)}" for i in range(30)]
    p = tmp_path / "d.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    d = load_csv(p)
    assert d.time_unit_detected == unit and reason in d.time_unit_reason
    assert d.ts == pytest.approx(0.02)


def test_explicit_columns_and_log_header(tmp_path):
    p = tmp_path / "odd.csv"
    p.write_text("stamp_ms,knob,omega_meas,extra\n" + "".join(f"{20 * i},{i},{i * 0.5},x\n" for i in range(25)))
    d = load_csv(p, time_col="stamp_ms", input_col="knob", output_col="omega_meas")
    assert d.names == {"time": "stamp_ms", "input": "knob", "output": "omega_meas"}
    assert d.y[4] == 2.0 and d.time_unit_detected == "ms"
    # a firmware log (docs/formats.md): header in the #wncs-log line, centi-rps converted to rps
    q = tmp_path / "log.csv"
    q.write_text("#wncs-log v1 role=plant fields=t_ms,duty,speed_crps\n" + "".join(f"{20 * i},{i},{250 * i}\n" for i in range(25)))
    d = load_csv(q)
    assert d.units["output"] == "rps" and d.y[3] == pytest.approx(7.5)


def _rows(n=30, bad=None):
    """A good file of n samples; ``bad = (line number, text)`` replaces one line (header = line 1)."""
    lines = ["time_ms,pwm,rps"] + [f"{20 * i},100,{2.5 * (i % 4)}" for i in range(n)]
    if bad:
        lineno, text = bad
        lines[lineno - 1] = text
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "text, kwargs, needles",
    [
        # line k holds sample k-2 at time 20 (k-2) ms
        (_rows(bad=(6, "80,100,nan")), {}, ["line 6", "'rps'", "not a finite number"]),
        (_rows(bad=(8, "120,abc,1")), {}, ["line 8", "'pwm'", "'abc' is not a number"]),
        (_rows(bad=(10, "100,100,1")), {}, ["not increasing at line 10"]),
        (_rows(bad=(10, "165,100,1")), {}, ["uneven sampling at line 10", "10%"]),  # a 25 ms step
        (_rows(n=19), {}, ["only 19 samples", "at least 20"]),
        (_rows(bad=(4, "40,100")), {}, ["line 4 has 2 fields"]),
        (_rows(), {"output_col": "rpm"}, ["no output column 'rpm'", "available columns: time_ms, pwm, rps"]),
        ("stamp,knob,rps\n" + "0,1,2\n" * 25, {}, ["cannot find the time column", "available columns: stamp, knob, rps", "--time-col"]),
        ("", {}, ["empty"]),
    ],
    ids=["nan", "text", "not-increasing", "uneven", "short", "fields", "unknown-col", "no-time-col", "empty"],
)
def test_bad_csv_is_one_line_naming_the_problem(tmp_path, text, kwargs, needles):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    assert_raises_one_line(lambda: load_csv(p, **kwargs), *needles)


def test_missing_file(tmp_path):
    with pytest.raises(WncsError, match="does not exist"):
        load_csv(tmp_path / "nope.csv")


# --------------------------------------------------------------------------- eq. 2.7, 2.25


def test_normalise_eq_2_7_and_undo():
    x = np.array([10.0, 20.0, 60.0])
    xn, s = normalise(x)
    np.testing.assert_allclose(xn, [0.0, 0.2, 1.0], atol=1e-15)
    assert s == Scaling(10.0, 60.0)
    np.testing.assert_allclose(s.undo(xn), x, atol=1e-12)
    # a constant signal (the real recording's input) has no range: recorded fallback x/|x|
    xn, s = normalise(np.full(5, 255.0))
    assert s == Scaling(0.0, 255.0) and np.all(xn == 1.0)


def test_percent_fit_eq_2_25():
    y = np.array([1.0, 2.0, 3.0])
    assert percent_fit(y, y) == 100.0
    assert percent_fit(y, np.full(3, 2.0)) == pytest.approx(0.0, abs=1e-12)
    # ||err|| = 1, ||y - mean|| = sqrt(2): 100 (1 - 1/sqrt(2))
    assert percent_fit(y, np.array([1.0, 2.0, 4.0])) == pytest.approx(29.289321881, abs=1e-8)


# --------------------------------------------------------------------------- ARX


def test_arx_recovers_a_noise_free_arx221_system_exactly():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(300)
    a_true, b_true = [1.0, -1.5, 0.7], [0.0, 1.0, 0.5]  # eq. 2.12 with nk = 1
    import scipy.signal

    y = scipy.signal.lfilter(b_true, a_true, u)
    m = arx(u, y, 2, 2, 1)
    # noise-free data: least squares is exact up to rounding
    np.testing.assert_allclose(m.theta, [-1.5, 0.7, 1.0, 0.5], atol=1e-10)
    np.testing.assert_allclose(m.simulate(u), y, atol=1e-9)
    np.testing.assert_allclose(m.predict(u, y)[2:], y[2:], atol=1e-9)


def test_arx111_of_a_zoh_first_order_maps_to_k_and_tau():
    u = random_potentiometer(500, TS, seed=1).astype(float)
    y = _zoh_response(THESIS_NUM, THESIS_DEN, u, TS)
    m = arx(u, y, 1, 1, 1)
    z = -m.a[1]
    # ZOH pole z = exp(-ts/tau), gain b1/(1+a1)
    assert -TS / math.log(z) == pytest.approx(TAU_TRUE, rel=1e-9)
    assert m.b.sum() / m.a.sum() == pytest.approx(K_TRUE, rel=1e-9)


# --------------------------------------------------------------------------- tfest


def test_tfest_thesis_like_data_recovers_the_thesis_model(thesis_data):
    ident, val = thesis_data
    m = tfest(ident, order=1)
    # acceptance: K within 2 %, tau within 3 %, validation fit >= 80 % (thesis: 83.75 %)
    assert m.gain == pytest.approx(K_TRUE, rel=0.02)
    assert m.time_constant == pytest.approx(TAU_TRUE, rel=0.03)
    assert validate(m, val) >= 80.0
    assert m.units == {"input": "pwm", "output": "rps", "time": "s"}
    # measured: K -0.00 %, tau +0.09 %; with 2500 samples of 2.5 rps quantisation the
    # estimate is far inside the acceptance band, which stays as the contract


def test_sample_sensor_model_biases_tau_by_half_a_period(thesis_data):
    """Encoder counts average the speed over the period; treating them as instant samples
    (MATLAB tfest) over-estimates tau by about ts/2, the averaging's group delay."""
    ident, _ = thesis_data
    bias = tfest(ident, order=1, sensor="sample").time_constant - TAU_TRUE
    assert 0.5 * TS / 2 < bias < 1.5 * TS / 2  # measured: +9.7 ms
    assert abs(tfest(ident, order=1).time_constant - TAU_TRUE) < 0.1 * bias


def test_tfest_exact_on_noise_free_data_from_python_control():
    u = random_potentiometer(400, TS, seed=2).astype(float)
    # sample sensor, starting mid-transient (initial speed 80 rps)
    y = _zoh_response(THESIS_NUM, THESIS_DEN, u, TS, x0_speed=80.0)
    m = tfest(make_data(np.arange(400) * TS, u, y), order=1, sensor="sample")
    # noise-free: the output-error optimum is the true model (solver tolerance ~1e-8)
    assert m.gain == pytest.approx(K_TRUE, rel=1e-6)
    assert m.time_constant == pytest.approx(TAU_TRUE, rel=1e-6)
    assert m.fit_percent == pytest.approx(100.0, abs=1e-4)
    # average sensor: mean speed over each period = angle difference / ts
    theta = _zoh_response(THESIS_NUM, THESIS_DEN, u, TS, integrate=True)
    ya = np.r_[0.0, np.diff(theta)] / TS
    m = tfest(make_data(np.arange(400) * TS, u, ya), order=1)
    assert m.gain == pytest.approx(K_TRUE, rel=1e-6)
    assert m.time_constant == pytest.approx(TAU_TRUE, rel=1e-6)


def test_tfest_fractional_input_delay():
    # delay 1.5 samples: simulate on a half-period grid with the input 3 half-periods late
    u = random_potentiometer(400, TS, seed=4).astype(float)
    uh = np.repeat(u, 2)
    uh = np.r_[np.full(3, uh[0]), uh[:-3]]
    y = _zoh_response(THESIS_NUM, THESIS_DEN, uh, TS / 2)[::2]
    m = tfest(make_data(np.arange(400) * TS, u, y), order=1, input_delay=True, sensor="sample")
    assert m.input_delay == pytest.approx(1.5 * TS, rel=1e-5)
    assert m.time_constant == pytest.approx(TAU_TRUE, rel=1e-5)


@pytest.mark.parametrize("num", [[400.0], [10.0, 400.0]])
def test_tfest_second_order_exact(num):
    den = [1.0, 30.0, 100.0]
    u = random_potentiometer(600, TS, seed=5).astype(float)
    y = _zoh_response(num, den, u, TS)
    m = tfest(make_data(np.arange(600) * TS, u, y), order=2, zero=len(num) == 2, sensor="sample")
    # noise-free: exact up to the optimiser's tolerance
    np.testing.assert_allclose(m.den, den, rtol=1e-5)
    np.testing.assert_allclose(m.num, num, rtol=1e-5)


def test_normalisation_changes_conditioning_not_the_model(thesis_data):
    ident, _ = thesis_data
    a = tfest(ident, order=1, normalise=True)
    b = tfest(ident, order=1, normalise=False)
    assert a.scaling_u == Scaling(float(ident.u.min()), float(ident.u.max()))
    assert b.scaling_u == Scaling(0.0, 1.0)
    # the same minimiser; optimiser tolerance ~1e-8 relative
    assert a.gain == pytest.approx(b.gain, rel=1e-6)
    assert a.time_constant == pytest.approx(b.time_constant, rel=1e-6)


def test_real_motor_recording_first_order_fit():
    d = load_csv(REAL)
    m = tfest(d, order=1)
    assert m.fit_percent >= 85.0  # measured 89.09 %
    # plausible: the steady-state level K*255 matches the mean of the settled second
    # (quantisation alternates +-19 rpm around it), and tau is a few 100 ms
    assert m.gain * 255 == pytest.approx(d.y[-40:].mean(), rel=0.02)
    assert 0.1 < m.time_constant < 0.5  # measured 0.229 s
    assert m.units["output"] == "rpm"
    r = m.in_units("rps")
    assert r.gain == pytest.approx(m.gain / 60, rel=1e-12) and r.time_constant == m.time_constant
    # the recording starts mid-rise: the estimated initial condition explains the first sample
    yhat, _ = m.response(d)
    assert abs(yhat[0] - d.y[0]) < 15.0  # within ~1.5 encoder steps (9.5 rpm)


def test_reported_initial_state_reproduces_the_fit():
    d = load_csv(REAL)
    for order in (1, 2):
        m = tfest(d, order=order)
        y_est, x0 = m.response(d)
        np.testing.assert_allclose(x0, m.x0, rtol=1e-6, atol=1e-9)
        # x0 is the state of the realisation tf2ss(num, den): simulating from it gives the fit
        y_x0, _ = m.response(d, x0=m.x0)
        np.testing.assert_allclose(y_x0, y_est, rtol=1e-9, atol=1e-6)
        r = m.in_units("rps")
        np.testing.assert_allclose(r.response(d, x0=r.x0)[0], y_est / 60, rtol=1e-9, atol=1e-6)


def test_validation_starts_from_its_own_initial_condition(thesis_data):
    ident, val = thesis_data
    m = tfest(ident, order=1)
    cut = make_data(val.t[37:], val.u[37:], val.y[37:])  # starts mid-transient
    assert validate(m, cut) >= 80.0
    assert validate(m.in_units("rpm"), cut) == pytest.approx(validate(m, cut), abs=1e-9)


# --------------------------------------------------------------------------- thesis errata


def test_errata_eq_2_27_time_constant_is_1_over_3888():
    # eq. 2.27 says tau = 0.2577 s for G(s) = 4.159/(s + 3.888); the pole gives 0.2572 s
    tau = -1.0 / float(np.real(ct.poles(ct.tf(list(THESIS_NUM), list(THESIS_DEN)))[0]))
    assert tau == pytest.approx(0.25720, abs=5e-6)
    assert abs(tau - 0.2577) > 4e-4
    assert float(ct.dcgain(ct.tf(list(THESIS_NUM), list(THESIS_DEN)))) == pytest.approx(1.0697, abs=5e-5)


def test_errata_eq_2_24_is_not_similar_to_eq_2_23(thesis_data):
    """Section 2.4.10 says G'(s) of eq. 2.24 fits like G(s); its DC gain is 15x smaller."""
    _, val = thesis_data
    units = {"input": "pwm", "output": "rps", "time": "s"}
    s = Scaling(0.0, 1.0)

    def model(order, num, den):
        return TfModel(order, np.array(num), np.array(den), 0.0, TS, np.zeros(order), 0.0, s, s, units)

    g = model(1, [4.159], [1.0, 3.888])
    g2 = model(2, [10.84], [1.0, 338.6, 155.5])
    assert g2.gain == pytest.approx(10.84 / 155.5) and g2.gain < g.gain / 15
    assert validate(g, val) > 90.0
    assert validate(g2, val) < 0.0  # worse than the mean of the data


# --------------------------------------------------------------------------- selection, plant.json


def _fake(order, fit):
    s = Scaling(0.0, 1.0)
    return TfModel(order, np.array([1.0]), np.array([1.0] + [1.0] * order), 0.0, TS, np.zeros(order), fit, s, s,
                   {"input": "pwm", "output": "rps", "time": "s"})


@pytest.mark.parametrize("f1, f2, chosen", [(85.0, 86.9, 1), (85.0, 85.0 + ORDER_RULE_POINTS, 1), (85.0, 87.1, 2), (90.0, 80.0, 1)])
def test_select_order_rule_2_4_10(f1, f2, chosen):
    m, table = select_order([_fake(1, f1), _fake(2, f2)], rule="thesis")
    assert m.order == chosen
    assert f"{f1:.2f}" in table and f"{f2:.2f}" in table and "chosen" in table


def test_plant_json_follows_docs_formats(thesis_data):
    ident, val = thesis_data
    m1, m2 = tfest(ident, order=1), tfest(ident, order=2)
    f1, f2 = validate(m1, val), validate(m2, val)
    doc = to_plant_json(m1, validation_fit=f1, candidates=[(m1, f1), (m2, f2)], validation_source="val")
    assert set(doc) == {"wncs_plant", "order", "num", "den", "gain", "time_constant", "input_delay", "fit_percent",
                        "fit_estimation_percent", "units", "normalisation", "source", "candidates", "uncertainty"}
    assert set(doc["uncertainty"]) == {"gain", "time_constant"}   # no delay estimated: none reported
    g = doc["uncertainty"]["gain"]
    assert g["value"] == doc["gain"] and g["ci95"][0] < g["value"] < g["ci95"][1] and g["std"] > 0
    assert doc["wncs_plant"] == 1 and doc["order"] == 1
    assert doc["gain"] == pytest.approx(doc["num"][0] / doc["den"][1])
    assert doc["fit_percent"] == f1 and doc["fit_estimation_percent"] == m1.fit_percent
    assert set(doc["normalisation"]) == {"u_min", "u_max", "y_min", "y_max"}
    assert doc["source"] == {"data": "ident", "validation": "val", "samples": 2500, "ts": pytest.approx(TS),
                             "time_unit_detected": "s"}
    assert doc["candidates"] == [{"order": 1, "fit_percent": f1}, {"order": 2, "fit_percent": f2}]
    json.dumps(doc)  # plain JSON types only
    doc2 = to_plant_json(m2)
    assert "gain" not in doc2 and "time_constant" not in doc2 and len(doc2["den"]) == 3
    assert set(doc2["uncertainty"]) == {"gain"}


def test_tfest_bad_arguments(thesis_data):
    ident, _ = thesis_data
    with pytest.raises(WncsError, match="order must be 1 or 2"):
        tfest(ident, order=3)
    with pytest.raises(WncsError, match="sensor must be"):
        tfest(ident, sensor="peak")
    flat = make_data(ident.t, ident.u, np.zeros(len(ident)))
    with pytest.raises(WncsError, match="constant"):
        tfest(flat)


# --------------------------------------------------------------------------- parameter uncertainty


def test_the_reported_uncertainty_is_the_spread_of_refits():
    """Monte Carlo check of the delta method: the thesis motor behind a 40 ms dead time (the logged duty
    reaches it two samples late; an interior delay, not one on the bound at 0) with its averaged response
    (a 10^6-slot encoder: no quantisation to speak of) plus white noise of 1 rps, 40 realisations on one
    input. The spread (std) of the fitted K, tau and delay agrees with the std that tfest reports within
    35 % (the std of 40 samples has a relative standard error of 11 %: 35 % is three of those)."""
    from wncs.design.ident import uncertainty_table
    from wncs.sim.motor import Motor
    from wncs.sim.plant import simulate_experiment

    duty = random_potentiometer(1500, TS, seed=5)
    m = Motor(THESIS_NUM, THESIS_DEN, ts=TS, slots=10**6)
    m.reset()
    exp = simulate_experiment(m, np.r_[duty[:1], duty[:1], duty[:-2]])
    rng = np.random.default_rng(11)
    fits = []
    for _ in range(40):
        y = exp.rps + rng.normal(0.0, 1.0, exp.rps.size)
        fits.append(tfest(make_data(exp.t, duty, y), order=1, input_delay=True))
    assert np.mean([f.input_delay for f in fits]) == pytest.approx(0.04, abs=0.002)
    for name, value in (("gain", lambda f: f.gain), ("time_constant", lambda f: f.time_constant),
                        ("input_delay", lambda f: f.input_delay)):
        spread = float(np.std([value(f) for f in fits], ddof=1))
        reported = float(np.mean([f.uncertainty[name] for f in fits]))
        assert reported == pytest.approx(spread, rel=0.35), (name, reported, spread)
    t = uncertainty_table(fits[0])
    k = t["gain"]
    assert k["ci95"][0] < K_TRUE < k["ci95"][1] or abs(k["value"] - K_TRUE) < 3 * k["std"]
    assert t["input_delay"]["ci95"][0] >= 0.0
