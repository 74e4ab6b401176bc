"""The design's figures hold on the loop the generated firmware closes (wncs.design.trueloop).

For the motors of wncs.sim.catalog (time constants 30 ms .. 1 s, first and second order, dead
time, 11 .. 1000 slots) the default design's reported overshoot and settling time of the
mid-range step are held against the host emulator running the generated wired firmware on the
exact motor model with its whole-count encoder. Tolerances (the issue's): 3 points of overshoot,
10 % of the settling time. They cover what the design's simulation leaves out: the fixed-point PI
(its Q formats round the gains and the integral), the board's duty resolution, encoder edge noise
(one run). Measured here the two agree to 0.01 point and to the sample.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from wncs.design.config import load_config
from wncs.design.metrics import step_metrics
from wncs.design.pi import PIGains
from wncs.design.pipeline import build_design
from wncs.design.trueloop import sensed_plant
from wncs.registry import ControllerKind
from wncs.sim.catalog import RANGE_MOTORS, config_for
from wncs.sim.emulator import host_compiler_available
from wncs.sim.runner import emulated_step

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host gcc/g++")

MOTORS = RANGE_MOTORS


def _design(name):
    return build_design(config_for(MOTORS[name], load_config()))


def _emulated(design, tmp_path, board="due", noise=0.0):
    return emulated_step(design, board=board, motor_noise=noise, build_dir=str(tmp_path))


@pytest.mark.parametrize("name", list(MOTORS))
def test_reported_step_holds_on_the_emulated_firmware(name, tmp_path):
    d = _design(name)
    a = d["controller"]["achieved"]
    assert a["settled"] and a["settling_time_s"] is not None
    m = _emulated(d, tmp_path)
    assert abs(m.overshoot_pct - a["overshoot_percent"]) <= 3.0
    assert abs(m.settling_time - a["settling_time_s"]) <= 0.10 * a["settling_time_s"]


@pytest.mark.parametrize("name,board,noise", [("tau150-dead40", "uno", 0.0), ("second-order-dead40", "due", 0.05)])
def test_reported_step_holds_on_another_board_and_with_edge_noise(name, board, noise, tmp_path):
    d = _design(name)
    a = d["controller"]["achieved"]
    m = _emulated(d, tmp_path, board=board, noise=noise)
    assert abs(m.overshoot_pct - a["overshoot_percent"]) <= 3.0
    assert abs(m.settling_time - a["settling_time_s"]) <= 0.10 * a["settling_time_s"]


@pytest.mark.parametrize("name", list(MOTORS))
def test_default_anti_windup_keeps_the_linear_overshoot(name):
    """The saturating step overshoots at most 3 points more than the linear loop (no limits, no rounding)
    with the same gains on the same sensed plant: the default anti-windup adds no overshoot of its own."""
    d = _design(name)
    a, c = d["controller"]["achieved"], d["controller"]
    m = MOTORS[name]
    gains = PIGains(c["kp"], c["ki"], d["ts"])
    cl = control.feedback(gains.tf() * sensed_plant(m.num, m.den, d["ts"], m.dead_time).as_control(), 1)
    t = np.arange(400) * d["ts"]
    _, y = control.step_response(cl, t)
    linear = step_metrics(t, y, 1.0).overshoot_pct
    assert a["overshoot_percent"] <= linear + 3.0


@pytest.mark.parametrize("network,rtt", [("p2p", None), ("fixed:0.08", 0.08), ("fixed:0.3", 0.3)])
@pytest.mark.parametrize("name", ["thesis", "tau150-dead40", "tau40-11slots", "tau80-dead25", "tau1s-1000slots"])
def test_the_network_loop_is_the_designed_one_later_by_the_round_trip(name, network, rtt, tmp_path):
    """The adaptive Smith predictor (exact delay, its model the plant as the encoder measures it) over a link:
    a step taken after the RTT estimate has settled overshoots as the design's (within 3 points; measured within
    1.1) and settles the round trip later (within 10 %; measured within 6 %): ``achieved.network`` at delay.tau,
    and at any steady round trip."""
    d = _design(name)
    a = d["controller"]["achieved"]
    t_step = 1.0
    m = emulated_step(d, t_step, duration=t_step + max(3.0, 150 * d["ts"] + 0.5),
                      controller=ControllerKind.ADAPTIVE_SMITH, network=network, build_dir=str(tmp_path))
    rtt = d["delay"]["tau"] if rtt is None else rtt
    if rtt == d["delay"]["tau"]:
        assert a["network"]["settling_time_s"] == pytest.approx(a["settling_time_s"] + rtt)
    assert abs(m.overshoot_pct - a["overshoot_percent"]) <= 3.0
    assert abs(m.settling_time - (a["settling_time_s"] + rtt)) <= 0.10 * (a["settling_time_s"] + rtt)
