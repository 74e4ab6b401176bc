"""wncs.sim.motor and wncs.sim.plant: the exact motor simulator, its encoder and the thesis-like experiments.

Independent references: python-control 0.10.2 (ZOH discretisation, forced
responses, feedback interconnection) and plain arithmetic.
"""

import math

import control as ct
import numpy as np
import pytest

from wncs.errors import WncsError
from wncs.sim.motor import Motor
from wncs.sim.plant import (
    THESIS_DEN,
    THESIS_NUM,
    random_potentiometer,
    simulate_experiment,
    thesis_like_datasets,
)

TS = 0.02
K_THESIS = THESIS_NUM[0] / THESIS_DEN[1]  # 1.0697 rps per PWM count (eq. 2.27)


def _zoh_reference(num, den, duty, dt, integrate=False):
    """Speed (or angle, with an extra integrator) after each held step, by python-control."""
    g = ct.tf(list(num), list(den))
    if integrate:
        g = g * ct.tf([1], [1, 0])
    gd = ct.c2d(ct.ss(g), dt, method="zoh")
    n = len(duty)
    # forced_response gives y[k] before input k acts; one more sample gives the state after the last
    res = ct.forced_response(gd, T=np.arange(n + 1) * dt, U=np.r_[duty, 0.0])
    return np.asarray(res.outputs)[1:]


@pytest.mark.parametrize("den", [list(THESIS_DEN), [1.0, 30.0, 100.0], [1.0, 12.0, 47.0, 60.0]])
def test_advance_is_exact_zoh_like_python_control(den):
    num = [4.159 * den[-1] / 3.888]  # the thesis' static gain, whatever the order
    rng = np.random.default_rng(1)
    duty = rng.integers(0, 256, size=200)
    m = Motor(num, den)
    speeds = []
    for d in duty:
        m.hold(int(d), TS)
        speeds.append(m.speed)
    ref = _zoh_reference(num, den, duty.astype(float), TS)
    # both are exact ZOH; only rounding differs (speeds up to ~270 rps, double precision)
    np.testing.assert_allclose(speeds, ref, rtol=0, atol=1e-9)


def test_angle_is_the_exact_integral_of_the_speed():
    rng = np.random.default_rng(2)
    duty = rng.integers(0, 256, size=300).astype(float)
    m = Motor(THESIS_NUM, THESIS_DEN, slots=20)
    counts = 0
    for d in duty:
        m.hold(d, TS)
        counts += m.read_encoder()
    theta = _zoh_reference(THESIS_NUM, THESIS_DEN, duty, TS, integrate=True)[-1]
    # counts read so far + the uncounted remainder = the exact angle, in slots
    assert counts + m.angle * 20 == pytest.approx(theta * 20, abs=1e-7)
    # an ideal encoder counts every edge that passed: floor of the total slots
    assert counts == math.floor(theta * 20)


@pytest.mark.parametrize("den", [list(THESIS_DEN), [1.0, 30.0, 100.0]])
def test_two_half_steps_equal_one_step(den):
    a, b = Motor([4.0], den), Motor([4.0], den)
    for d in (255, 17, 130, 0, 90):
        a.hold(d, TS)
        b.hold(d, TS / 2)
        b.hold(d, TS / 2)
    # exact propagation: the semigroup property holds to rounding (values ~100)
    assert b.speed == pytest.approx(a.speed, rel=1e-12)
    assert b.angle == pytest.approx(a.angle, rel=1e-12)


def test_steady_state_speed_is_k_times_duty_within_one_count():
    m = Motor(THESIS_NUM, THESIS_DEN, slots=20)
    exp = simulate_experiment(m, np.full(600, 100), TS)
    settled = exp.rps[200:]  # 4 s = 15 time constants after the step
    assert m.speed == pytest.approx(K_THESIS * 100, rel=1e-9)
    # encoder resolution at 20 slots / 20 ms: one count = 2.5 rps
    assert np.all(np.abs(settled - K_THESIS * 100) < 2.5)


def test_mean_counts_per_period_is_speed_over_2_5():
    m = Motor(THESIS_NUM, THESIS_DEN, slots=20)
    m.reset(speed=K_THESIS * 100)  # equilibrium of duty 100
    n = 500
    counts = []
    for _ in range(n):
        m.hold(100, TS)
        counts.append(m.read_encoder())
    # one count is 1/20 rev in 20 ms = 2.5 rps (thesis 2.3.3's final value; its
    # intermediate "(x/(20*20))*100" would give 0.25 rps per count)
    rps_per_count = (1 / 20) / TS
    assert rps_per_count == pytest.approx(2.5)
    assert m.measured_rps(1, TS) == pytest.approx(rps_per_count)
    # counts never drift: the total is within one count of the exact angle, so the mean is
    # within 1/n count of speed/2.5
    assert np.mean(counts) == pytest.approx(m.speed / 2.5, abs=1.0 / n)
    assert set(counts) <= {42, 43}  # 106.97 rps = 42.79 counts per period


def test_encoder_noise_jitters_counts_without_drift():
    ideal = Motor(THESIS_NUM, THESIS_DEN, noise_std=0.0)
    noisy = Motor(THESIS_NUM, THESIS_DEN, noise_std=0.3, seed=5)
    ci, cn = [], []
    for m, c in ((ideal, ci), (noisy, cn)):
        m.reset(speed=50.0)
        for _ in range(1000):
            m.hold(50.0 / K_THESIS, TS)
            c.append(m.read_encoder())
    # edge noise of 0.3 slot rms moves single counts by +-1 (a few, with 4-sigma margin,
    # +-2) but cannot accumulate: the totals differ by at most 2 counts
    assert abs(sum(cn) - sum(ci)) <= 2
    assert max(abs(a - b) for a, b in zip(cn, ci)) <= 2
    assert np.std(cn) > 1.5 * np.std(ci)


def test_deadzone_clamping_and_rounding():
    m = Motor(THESIS_NUM, THESIS_DEN, deadzone=30)
    m.hold(29, 1.0)
    assert m.speed == 0.0 and m.duty == 0.0
    m.hold(30, 1.0)
    assert m.speed > 0 and m.duty == 30.0
    for given, acts in ((300, 255.0), (-5, 0.0), (100.5, 101.0), (100.4, 100.0)):
        m.hold(given, TS)
        assert m.duty == acts


def test_reset_puts_the_motor_in_equilibrium():
    m = Motor([400.0], [1.0, 30.0, 100.0])  # G(0) = 4
    m.reset(speed=60.0)
    assert m.speed == pytest.approx(60.0, rel=1e-12)
    m.hold(15, 1.0)  # the duty that holds 60 rps
    assert m.speed == pytest.approx(60.0, rel=1e-9)
    assert m.read_encoder() == 60 * 20  # 60 rev in 1 s, from an angle of 0


def test_from_physical_matches_python_control_interconnection():
    J, b, K, R, L, vpc = 0.01, 0.1, 0.01, 1.0, 0.5, 12.0 / 255
    m = Motor.from_physical(J, b, K, R, L, vpc)
    # eq. 2.20/2.21 as a block diagram: V -> 1/(Ls+R) -> K -> 1/(Js+b) -> w, back-emf K w
    loop = ct.feedback(ct.tf([1], [L, R]) * K * ct.tf([1], [J, b]), K)
    ref = loop * vpc / (2 * math.pi)  # rad/s -> rps
    np.testing.assert_allclose(np.sort_complex(np.roots(m.den)), np.sort_complex(ct.poles(ref)), rtol=1e-12)
    assert float(np.polyval(m.num, 0) / np.polyval(m.den, 0)) == pytest.approx(float(ct.dcgain(ref)), rel=1e-12)
    # L = 0 leaves the first-order model K/(J R s + b R + K^2)
    m1 = Motor.from_physical(J, b, K, R, 0.0, vpc)
    assert len(m1.den) == 2
    assert m1.den[1] == pytest.approx((b * R + K * K) / (J * R), rel=1e-12)


def test_random_potentiometer_looks_like_a_hand_on_a_knob():
    u = random_potentiometer(2500, TS, seed=3)
    assert u.dtype.kind == "i" and u.min() >= 0 and u.max() <= 255 and u.size == 2500
    # run lengths of constant levels: holds last 0.2-2 s (10-100 samples, +1 for sampling)
    change = np.flatnonzero(np.diff(u) != 0)
    runs = np.diff(np.r_[-1, change, u.size - 1])
    assert runs.max() <= 101
    long_runs = runs[runs >= 9]
    assert long_runs.sum() > 0.6 * u.size  # mostly holds, short ramps between
    assert np.unique(u).size > 20  # many levels over 50 s
    assert np.array_equal(u, random_potentiometer(2500, TS, seed=3))
    assert not np.array_equal(u, random_potentiometer(2500, TS, seed=4))


def test_thesis_like_datasets_are_quantised_like_the_thesis():
    ident, val = thesis_like_datasets(seed=0)
    assert ident.t.size == 2500 and val.t.size == 998
    assert np.allclose(np.diff(ident.t), TS)
    for e in (ident, val):
        counts = e.rps / 2.5
        assert np.allclose(counts, np.round(counts))  # whole encoder counts
        assert e.duty.dtype.kind == "i" and 0 <= e.duty.min() and e.duty.max() <= 255
        assert e.rps[0] == 0.0  # starts at rest
    assert not np.array_equal(ident.duty[:998], val.duty)  # independent experiments


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(num=[1.0, 2.0, 3.0], den=[1.0, 2.0]), "improper"),
        (dict(num=[1.0], den=[0.0]), "must not be all zeros"),
        (dict(num=["a"], den=[1.0, 1.0]), "list of numbers"),
        (dict(num=[1.0], den=[1.0, 1.0], slots=0), "slots must be an integer >= 1"),
        (dict(num=[1.0], den=[1.0, 1.0], noise_std=-1), "noise_std must be"),
    ],
)
def test_bad_motor_parameters(kwargs, needle):
    with pytest.raises(WncsError, match=needle):
        Motor(**kwargs)


def test_bad_steps():
    m = Motor(THESIS_NUM, THESIS_DEN)
    with pytest.raises(WncsError, match="dt must be >= 0"):
        m.hold(10, -0.01)
    with pytest.raises(WncsError, match="NaN"):
        m.hold(float("nan"), 0.01)
    with pytest.raises(WncsError, match="J must be"):
        Motor.from_physical(0, 0.1, 0.01, 1, 0.5, 0.05)
