"""wncs.sim.scenarios: the thesis experiments in the emulator, and the issue's "must show" list.

The emulated runs are shortened to keep CI fast: the profile steps every
:data:`PERIOD` s (100 -> 150 -> 60 -> 120 rps) instead of 5 s. Every
assertion states its tolerance and why. The numbers measured when these
tests were written are in the comments (seed 0, board due).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from wncs.sim import scenarios
from wncs.design.pipeline import load_design
from wncs.errors import WncsError
from wncs.design.metrics import profile_metrics
from wncs.sim.runner import run_scenario

#: Seconds per setpoint level in the emulated tests (the loop settles in ~1 s delay-free; PI at 400 ms rings longer).
PERIOD = 2.5
DURATION = PERIOD * 4


@pytest.fixture(scope="module")
def design():
    return load_design(None)


# --------------------------------------------------------------------------- registry and profiles (no emulator)


def test_profile_steps_up_and_down_within_the_motor_range():
    p = scenarios.THESIS_PROFILE
    levels = [v for _, v in p]
    assert levels == [100.0, 150.0, 60.0, 120.0]
    assert all(0 <= v <= 200 for v in levels)
    assert np.all(np.diff(levels) != 0) and np.any(np.diff(levels) > 0) and np.any(np.diff(levels) < 0)
    assert [t for t, _ in p] == [0.0, 5.0, 10.0, 15.0]
    assert scenarios.DEFAULT_DURATION_S == 20.0
    t = np.array([0.0, 4.999, 5.0, 10.0 - 1e-12, 14.0, 19.0])
    # a sample within 1e-9 s of a step time counts as after it (k*Ts rounding)
    assert scenarios.setpoint_at(p, t).tolist() == [100.0, 100.0, 150.0, 60.0, 60.0, 120.0]
    assert scenarios.setpoint_at([[1.0, 50.0]], [0.5, 1.0]).tolist() == [0.0, 50.0]
    with pytest.raises(WncsError, match="0..200 rps"):
        scenarios.step_profile([100, 250])


def test_every_thesis_experiment_is_a_named_scenario():
    names = {s.name for s in scenarios.list_scenarios()}
    need = {"wired-pi", "pi-80", "pi-240", "pi-300", "pi-400", "smith-80", "smith-240", "smith-300", "smith-400",
            "smith60-relay-1", "smith60-relay-2", "adaptive-dfr-240", "adaptive-dfr-300", "adaptive-dfr-400",
            "adaptive-pade-240", "adaptive-pade-300", "adaptive-pade-400", "adaptive-dfr-relay",
            "adaptive-pade-relay", "adaptive-exact-relay", "pi-relay"}
    assert need <= names
    figs = {s.name: s.figure for s in scenarios.list_scenarios()}
    assert figs["wired-pi"] == "2.26" and figs["pi-400"] == "3.22" and figs["smith-240"] == "4.30"
    assert figs["adaptive-dfr-300"] == "4.34" and figs["adaptive-pade-400"] == "4.38"
    # network and predictor delay as the brief fixes them
    assert scenarios.get("pi-80").network == "p2p" and scenarios.get("pi-300").network == "fixed:0.3"
    s = scenarios.get("smith-400")
    assert (s.controller, s.delay, s.network) == ("smith", 0.4, "fixed:0.4")
    s = scenarios.get("smith60-relay-2")
    assert (s.controller, s.delay, s.network) == ("smith", 0.06, "relay") and s.seed != scenarios.get("smith60-relay-1").seed
    s = scenarios.get("adaptive-pade-relay")
    assert (s.controller, s.delay_model, s.delay, s.network) == ("adaptive-smith", "pade", None, "relay")
    assert scenarios.get("wired-pi").fields()["controller"] == "wired"


def test_unknown_scenario_is_one_line_naming_the_list():
    with pytest.raises(WncsError) as ei:
        scenarios.get("smith-999")
    msg = str(ei.value)
    assert "\n" not in msg and "smith-999" in msg and "--list" in msg


def test_iae_bound_of_a_perfectly_delayed_delay_free_loop_is_its_own_iae(design):
    # A result that IS eq. 4.16 (delay-free loop shifted by a constant 300 ms) has iae_ratio 1.
    prof = scenarios.step_profile(period=2.0)
    tf, yf = scenarios.delay_free_response(design, prof, 8.0)
    tau = 0.30
    y = np.where(tf - tau <= 0, 0.0, np.interp(tf - tau, tf, yf))
    r = scenarios.setpoint_at(prof, tf)
    res = SimpleNamespace(t=tf, r=r, y=y, duty=np.zeros_like(tf), rtt_true=np.full(tf.size, tau),
                          rtt_est=np.full(tf.size, tau))
    m = scenarios.evaluate(res, design, prof)
    assert m.iae_ratio == pytest.approx(1.0, abs=1e-12)  # the same arrays: only rounding
    # and the bound grows by exactly (sum of |steps|) * tau over the delay-free IAE: each step's error
    # is held at its full size for tau longer (the loop has settled before each step, 2 s >> 0.42 s)
    free = profile_metrics(tf, yf, r).iae
    steps = 100 + 50 + 90 + 60
    assert m.iae_bound - free == pytest.approx(steps * tau, rel=1e-3)  # 1e-3: residual of settling tails
    assert m.rtt_error_max_ms == 0.0 or math.isnan(m.rtt_error_max_ms)


def test_rtt_errors_start_at_the_first_measurement():
    ts = 0.02
    est = np.array([0.0, 0.02, 0.04, 0.06, 0.25, 0.27, 0.25])   # vacant growth, then measurements
    tru = np.full(est.size, 0.25)
    mean, mx = scenarios.rtt_errors(est, tru, ts=ts)
    assert mx == pytest.approx(20.0, abs=1e-9) and mean == pytest.approx(20.0 / 3, abs=1e-9)
    # a pure vacant-sampling ramp has had no measurement: nan, not an error of 300 ms
    assert all(math.isnan(x) for x in scenarios.rtt_errors(np.arange(5) * ts, np.full(5, 0.3), ts=ts))
    # an explicit mask wins
    mean, mx = scenarios.rtt_errors(est, tru, measured=[0, 0, 0, 0, 0, 0, 1])
    assert (mean, mx) == (pytest.approx(0.0), pytest.approx(0.0))


# --------------------------------------------------------------------------- the "must show" list (emulated)

_RUNS: dict = {}


def run(name, design, **over):
    """Emulate a scenario on the short profile with the one runner (cached per module); returns (result, metrics)."""
    return _run(name, design, **over).result, _run(name, design, **over).metrics


def _run(name, design, **over):
    key = (name, tuple(sorted(over.items())))
    if key not in _RUNS:
        prof = scenarios.step_profile(period=PERIOD)
        _RUNS[key] = run_scenario(scenarios.sim_config(name, design, duration=DURATION, setpoint=prof, **over))
    return _RUNS[key]


def after_start(name, design, **over):
    """Metrics from the second setpoint step on (the start-up transient excluded)."""
    m2 = _run(name, design, **over).metrics_after_first_step
    res, _ = run(name, design, **over)
    # the runner's figure is evaluate() from the second step (t = PERIOD) on
    assert m2 == scenarios.evaluate(res, design, scenarios.step_profile(period=PERIOD), t_from=PERIOD)
    return m2


def test_1_pi_alone_degrades_with_delay_and_is_unstable_at_400ms(design):
    m = {n: run(n, design)[1] for n in ("wired-pi", "pi-80", "pi-240", "pi-400")}
    # measured IAE 40.3, 68.9, 524.6, 702.7 rps s; iae_ratio 0.97, 1.06, 4.60, 4.34
    assert m["wired-pi"].iae < m["pi-80"].iae < m["pi-240"].iae < m["pi-400"].iae
    # 80 ms is well inside the PI loop's 196 ms delay margin: a mild degradation, more overshoot than wired
    assert m["pi-80"].iae_ratio < 1.3 and m["pi-80"].overshoot_percent > m["wired-pi"].overshoot_percent + 5
    # beyond the delay margin the loop is unstable and the actuator limits turn it into a limit cycle:
    # no step settles within its 2.5 s and the speed swings past the setpoint by more than the step
    for n in ("pi-240", "pi-400"):
        assert math.isnan(m[n].settling_time_s), n
        assert m[n].overshoot_percent > 100.0, n  # measured 1033 % and 958 % (of a 50 rps step)
        assert m[n].iae_ratio > 3.0, n
    # the design's own delay margin agrees: 196 ms (exact sampled-data analysis), between 80 and 240 ms
    assert 0.08 < design["margins"]["delay_margin_s"] < 0.24


def test_2_classical_smith_with_the_right_delay_is_close_to_the_wired_loop(design):
    wired = run("wired-pi", design)[1]
    for n in ("smith-240", "smith-400"):
        m = run(n, design)[1]
        # measured iae_ratio 1.013 (240 ms) and 1.020 (400 ms): eq. 4.16 holds to 2 %. Tolerance 1.10: the
        # encoder measures the mean speed over the sample, Ghat models the speed at the tick (a half-sample
        # model error the predictor cannot remove); the wired loop itself sits at 0.97 of its bound.
        assert m.iae_ratio < 1.10, (n, m.iae_ratio)
        # the wired loop's worst overshoot is 18.3 % (the 150 -> 60 rps step saturates at 0); within 5 points
        # (measured 21.5 % and 19.1 %)
        assert m.overshoot_percent < wired.overshoot_percent + 5.0, (n, m.overshoot_percent)
    # and far better than PI alone at the same delay (measured IAE 165.4 against 702.7)
    assert run("smith-400", design)[1].iae < 0.3 * run("pi-400", design)[1].iae


def test_3_classical_smith_fixed_at_60ms_degrades_on_the_relay_network(design):
    good = run("adaptive-dfr-relay", design)[1]
    for n in ("smith60-relay-1", "smith60-relay-2"):
        m = run(n, design)[1]
        # measured: run 1 (seed 0) iae_ratio 2.32, overshoot 110 %; run 2 (seed 1) 3.32, overshoot 316 %:
        # the predictor is 100-340 ms short of the round trip. Tolerance: > 1.5x the bound, > 1.5x the
        # adaptive predictor's IAE on the same network, and 20 points more overshoot; the same holds from
        # the second step on (not only a start-up effect).
        assert m.iae_ratio > 1.5, (n, m.iae_ratio)
        assert after_start(n, design).iae_ratio > 1.5, n
        assert m.overshoot_percent > good.overshoot_percent + 20.0, n
    assert run("smith60-relay-1", design)[1].iae > 1.5 * good.iae


def test_4_adaptive_smith_on_the_relay_network_restores_performance(design):
    pi, ad = run("pi-relay", design)[1], run("adaptive-dfr-relay", design)[1]
    # measured iae_ratio 1.092 (seed 0; 1.04-1.14 over seeds 0-3): within the 1.3 requirement and the
    # 1.15 goal
    assert ad.iae_ratio < 1.15
    # >= 2x better than PI alone on the same network and seed (measured 494.6 / 121.8 = 4.1x)
    assert pi.iae >= 2.0 * ad.iae


def test_5_rtt_estimator_tracks_the_true_round_trip_on_the_relay_network(design):
    res, m = run("adaptive-dfr-relay", design)
    # measured: mean 15.4 ms, max 68.8 ms (seed 0) while the true round trip spans ~160..330 ms.
    # The estimate is the echo of an exchange one round trip old, and grows by Ts = 20 ms on each vacant
    # sample (~17 % of the samples on this network); so the mean error is about one sample period and the
    # max a few. Tolerances: mean < 20 ms (Ts), max < 100 ms (a quarter of the largest round trip).
    assert m.rtt_error_mean_ms < 20.0 and m.rtt_error_max_ms < 100.0
    assert m.rtt_true_max_ms - m.rtt_true_min_ms > 100.0  # the delay really varies (else the test is empty)
    # an estimate fixed at the classical 60 ms would be off by > 100 ms on average
    assert np.mean(np.abs(res.rtt_true - 0.06)) * 1e3 > 100.0


def test_6_dfr_pade_and_exact_delay_models_compared(design):
    ms = {k: run(f"adaptive-{k}-relay", design)[1] for k in ("dfr", "pade", "exact")}
    # measured IAE 123.9 (DFR), 117.8 (exact), iae_ratio within 1.15 (seed 0; 121.8 and 118.1 before the
    # controller predicted overdue frames: the relay's jitter makes ~4 % of its frames overdue, answered
    # with the duty in use, which the all-pass models take a little worse than the exact delay).
    # All three within the 1.15 goal; the two all-pass models differ by < 1 % and the exact ring buffer is
    # at most 6 % better: at Ts = 20 ms the loop barely sees the models' phase error above crossover.
    for k, m in ms.items():
        assert m.iae_ratio < 1.15, k
    assert abs(ms["dfr"].iae - ms["pade"].iae) < 0.01 * ms["exact"].iae
    assert abs(ms["dfr"].iae - ms["exact"].iae) < 0.06 * ms["exact"].iae


# --------------------------------------------------------------------------- a user's own design


def test_bound_follows_the_profile_as_the_firmware_repeats_it(design):
    """simulate --duration 60: the C controller repeats the profile; so must the eq. 4.16 bound.

    Before the fix the bound held the last setpoint after the profile's end (ratio 0.267 at 60 s).
    """
    from wncs.sim.emulator import SimConfig, simulate

    prof = scenarios.step_profile(period=1.0)       # 4 levels, period 4.001 s (last level 1 s + 1 ms)
    assert scenarios.profile_period(prof) == pytest.approx(4.001, abs=1e-12)
    assert scenarios.profile_period([[0.0, 10.0]]) == pytest.approx(0.001, abs=1e-12)
    res = simulate(SimConfig(design=design, controller="wired", network="wired", duration=13.0, setpoint=prof))
    # the setpoint the generated C logged at every sample equals the Python mirror (exact: whole rps levels)
    assert np.array_equal(scenarios.setpoint_at(prof, res.t), res.r)
    held = scenarios.setpoint_at(prof, res.t, repeat=False)
    assert not np.array_equal(held, res.r)          # the old rule differs after the first period
    # the wired loop is the delay-free loop up to encoder quantisation: ratio 1 within 0.15 over three
    # periods (the 20 s thesis-profile wired run measures 1.0-1.1), where holding the last level gave ~0.3
    m = scenarios.evaluate(res, design, prof)
    assert 0.85 < m.iae_ratio < 1.15, m.iae_ratio


def test_duplicate_sample_times_from_a_bunched_delivery_are_metrics_not_errors(design):
    """A heavy outage delivers queued frames in the same millisecond. The controller steps (and logs) only
    the first of a bunch, so its sample times do not repeat; a log that has them (another controller, a
    recording) still gives the bound: here the same run with every 50th sample repeated."""
    from wncs.sim.emulator import SimConfig, simulate

    run_ = simulate(SimConfig(design=design, controller="smith", delay=0.06, network="relay+outage=3:1",
                              duration=6.0, setpoint=scenarios.step_profile(period=1.5)))
    assert np.all(np.diff(run_.t) > 0)
    idx = np.sort(np.concatenate([np.arange(run_.t.size), np.arange(0, run_.t.size, 50)]))
    res = type("R", (), {"t": run_.t[idx], "r": run_.r[idx], "rtt_true": run_.rtt_true[idx]})
    dt = np.diff(res.t)
    assert np.any(dt == 0) and np.all(dt >= 0)      # repeats, never goes back
    keep = scenarios.distinct_times(res.t)
    assert np.all(np.diff(res.t[keep]) > 0) and keep[-1]
    iae, yb = scenarios.iae_bound(res.t, res.r, res.rtt_true, design, scenarios.step_profile(period=1.5))
    assert yb.shape == res.t.shape and np.all(np.isfinite(yb))
    # the same IAE as on the de-duplicated samples (equal times carry zero duration): exact
    iae2, _ = scenarios.iae_bound(res.t[keep], res.r[keep], res.rtt_true[keep], design,
                                  scenarios.step_profile(period=1.5), float(res.t[0]))
    assert iae == iae2 and iae > 0
    with pytest.raises(WncsError, match="non-decreasing"):
        scenarios.distinct_times([0.0, 0.02, 0.01])
