"""The float Smith predictor and the float reference of the controller node (wncs.sim.smith)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wncs.design import delay as delay_mod
from wncs.design.config import load_config
from wncs.design.pipeline import build_design, thesis_design
from wncs.design.discretize import c2d
from wncs.errors import WncsError
from wncs.design.pi import PIController, PIGains
from wncs.sim.plant import THESIS_DEN, THESIS_NUM
from wncs.registry import SMITH_RING as RING
from wncs.sim.smith import ReferenceController, SmithPredictor

TS = 0.02
G = c2d(THESIS_NUM, THESIS_DEN, TS, "zoh")  # thesis eq. 2.26 discretised (ZOH): 0.0800 z^-1 / (1 - 0.9252 z^-1)


@pytest.fixture(scope="module")
def design():
    return thesis_design()


def _filter_step(b, a, xs, ys, x):
    """One step of y[k] = sum b_i x[k-i] - sum a_i y[k-i], histories newest first (independent of wncs.sim.smith)."""
    xs.insert(0, x)
    xs.pop()
    y = sum(bi * xi for bi, xi in zip(b, xs)) - sum(ai * yi for ai, yi in zip(a[1:], ys))
    ys.insert(0, y)
    ys.pop()
    return y


def _loops(kind, tau, n=400):
    """Smith loop on plant G followed by the true delay G_d (= the model's), and the delay-free PI loop."""
    gains = PIGains(1.69, 7.44, TS)
    b, a = list(G.num), list(G.den)
    db, da = delay_mod.discrete(kind, tau, TS)
    db, da = list(db), list(da)
    r = [0.0 if k < 5 else (100.0 if k < 200 else 60.0) for k in range(n)]
    # delay-free loop: y0[k] = G u0 (u0[k] depends on y0[k], G strictly proper)
    pi0 = PIController(gains, -math.inf, math.inf, anti_windup="none")
    ux, uy = [0.0] * len(b), [0.0] * len(b)
    u0, y0 = [], []
    u_prev = 0.0
    for k in range(n):
        y = sum(bi * xi for bi, xi in zip(b[1:], [u_prev] + ux[:-1])) - sum(ai * yi for ai, yi in zip(a[1:], uy))
        ux = [u_prev] + ux[:-1]
        uy = [y] + uy[:-1]
        u, _ = pi0.step(r[k], y)
        u0.append(u)
        y0.append(y)
        u_prev = u
    # Smith loop: plant = G then G_d (the true delay), predictor with the perfect model
    sp = SmithPredictor(G, kind, tau)
    pi1 = PIController(gains, -math.inf, math.inf, anti_windup="none")
    gx, gy = [0.0] * len(b), [0.0] * len(b)
    dx, dy = [0.0] * len(db), [0.0] * max(len(da) - 1, 1)
    u1, y1 = [], []
    u_prev = 0.0
    for k in range(n):
        yg = sum(bi * xi for bi, xi in zip(b[1:], [u_prev] + gx[:-1])) - sum(ai * yi for ai, yi in zip(a[1:], gy))
        gx = [u_prev] + gx[:-1]
        gy = [yg] + gy[:-1]
        y = _filter_step(db, da, dx, dy, yg)
        u, _ = pi1.step(r[k], sp.feedback(y))
        sp.sent(u)
        u1.append(u)
        y1.append(y)
        u_prev = u
    return np.array(u0), np.array(y0), np.array(u1), np.array(y1), (db, da)


def test_perfect_model_integer_delay_is_delay_free_loop_shifted():
    """Eq. 4.16: with Ghat = G and G_d = z^-d the loop is the delay-free loop followed by z^-d.

    Tolerance 1e-9 rps: float round-off of ~400 recursive steps on values ~100 (1e-14 relative).
    """
    d = 4
    u0, y0, u1, y1, _ = _loops("exact", d * TS)
    assert np.max(np.abs(u1 - u0)) < 1e-9
    assert np.max(np.abs(y1[d:] - y0[:-d])) < 1e-9
    assert np.all(y1[:d] == 0.0)
    assert y0[150] == pytest.approx(100.0, abs=0.5)  # the delay-free loop settled: the comparison is not trivial


@pytest.mark.parametrize("kind, tau", [("exact", 0.07), ("pade", 0.08), ("dfr", 0.3)])
def test_perfect_model_any_delay_model(kind, tau):
    """Same for a fractional exact delay and the Tustin all-passes: y = G_d applied to the delay-free output."""
    u0, y0, u1, y1, (db, da) = _loops(kind, tau)
    assert np.max(np.abs(u1 - u0)) < 1e-9
    xs, ys = [0.0] * len(db), [0.0] * max(len(da) - 1, 1)
    y0d = np.array([_filter_step(db, da, xs, ys, v) for v in y0])
    assert np.max(np.abs(y1 - y0d)) < 1e-9


def test_lost_sample_steps_model_with_held_duty():
    """feedback() without sent() in between steps Ghat on with the same duty (the plant held it)."""
    sp = SmithPredictor(G, "exact", 0.0)
    sp.sent(100.0)
    sp.feedback(0.0)
    sp.feedback(0.0)
    b1, a1 = G.num[1], G.den[1]
    y1 = b1 * 100.0
    y2 = b1 * 100.0 - a1 * y1
    assert sp.yhat == pytest.approx(y2, rel=1e-15)
    assert sp.yhat_d == pytest.approx(y2, rel=1e-15)  # tau = 0: no delay


def test_exact_delay_clamped_to_ring():
    sp = SmithPredictor(G, "exact", 5.0)
    assert sp.tau == pytest.approx((RING - 1) * TS - 1e-3)


def test_bad_inputs():
    with pytest.raises(WncsError, match="strictly proper"):
        SmithPredictor(([1.0, 0.5], [1.0, -0.9]), "exact", 0.0, TS)
    with pytest.raises(WncsError, match="delay model"):
        SmithPredictor(G, "marshall", 0.0)
    with pytest.raises(WncsError, match=">= 0"):
        SmithPredictor(G, "dfr", -0.1)
    with pytest.raises(WncsError, match="unknown controller"):
        ReferenceController(thesis_design(), "lqr")


def test_reference_setpoint_profile_repeats(design):
    ref = ReferenceController(design, "pi", board="due")
    prof = design["setpoint"]["profile"]
    last_ms = int(round(prof[-1][0] * 1000))
    period = last_ms + (last_ms - int(round(prof[-2][0] * 1000))) + 1  # as wncs_setpoint_init (firmware/wncs_node.c): last + (last - prev) + 1 ms
    assert ref.setpoint(0) == prof[0][1]
    assert ref.setpoint(last_ms) == prof[-1][1]
    assert ref.setpoint(period) == prof[0][1]
    assert ref.setpoint(period - 1) == prof[-1][1]


def test_reference_watchdog_restarts_the_loop(design):
    """After missed_frames_stop * Ts of silence the next frame restarts PI and predictor (wncs_ctrl_on_loop, firmware/wncs_node.c)."""
    ref = ReferenceController(design, "adaptive-smith", board="uno")
    for k in range(10):
        ref.on_sensor(k, 0, 0, 0, 0, 20 * (k + 1))
    assert ref.pi.I > 0
    quiet = design["link"]["missed_frames_stop"] * 20
    ref.on_loop(200 + quiet)          # exactly the limit: still up
    assert ref.link_up
    ref.on_loop(200 + quiet + 1)
    assert not ref.link_up
    duty = ref.on_sensor(10, 40, 0, 0, 0, 400)
    # restarted: I = ki_ts * e of this one sample only, y = 40 * 2.5 = 100 rps = the setpoint -> e = 0, duty 0
    assert duty == 0 and ref.pi.I == 0.0


def test_reference_scales_to_board_counts(design):
    """Gains and limits x pwm_max/255 of the board (wncs.firmware.fixeddesign); the first duty is kp*s*e + ki_ts*s*e, rounded."""
    from wncs.firmware.boards import load_board

    ref = ReferenceController(design, "pi", board="due")
    pwm_max = load_board("due").pwm_max
    s = pwm_max / 255
    c = design["controller"]
    r = design["setpoint"]["profile"][0][1]
    duty = ref.on_sensor(0, 0, 0, 0, 1, 20)
    assert duty == min(round((c["kp"] + c["ki_ts"]) * s * r), pwm_max)
