"""The loop the firmware closes (wncs.design.trueloop) and the averaging sensor of the sampled models."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal

from wncs.design.discretize import c2d
from wncs.design.pi import PIGains
from wncs.design.stability import discrete_critical_delay, sampled_delay_margin
from wncs.design.trueloop import (margin_warnings, perturbed_plants, sensed_plant, true_loop, worst_case)
from wncs.errors import WncsError
from wncs.sim.motor import DeadTimeMotor, Motor

TS = 0.02
SECOND = ([0.4 / (0.6 * 0.04)], [1.0, 1 / 0.6 + 1 / 0.04, 1 / (0.6 * 0.04)])


@pytest.mark.parametrize("num,den,theta", [([4.159], [1.0, 3.888], 0.0), ([4.159], [1.0, 3.888], 0.033),
                                           (*SECOND, 0.04), ([2.0, 10.0], [1.0, 7.0, 10.0], 0.011)])
def test_sensed_plant_is_the_mean_speed_of_the_exact_motor(num, den, theta):
    """Against the motor model's exact angle (an independent closed form, tests/sim/test_motor.py): the
    mean speed over each period of a random held duty, to round-off."""
    g = sensed_plant(num, den, TS, theta)
    m = Motor(num, den)
    plant = DeadTimeMotor(m, theta) if theta else m
    u = np.random.default_rng(1).uniform(0, 255, 200)
    mean = []
    for k in range(200):
        a0 = m.angle
        plant.set_duty(u[k])
        plant.advance(TS)
        mean.append((m.angle - a0) / TS)
    y = scipy.signal.lfilter(g.num, g.den, u)
    # y[k + 1] is the mean over [k Ts, (k+1) Ts), the period u[k] was held
    assert np.max(np.abs(np.array(mean[:-1]) - y[1:])) <= 1e-12 * np.max(np.abs(mean))
    assert g.dc_gain == pytest.approx(num[-1] / den[-1], rel=1e-12)
    assert g.order == c2d(num, den, TS, input_delay=theta).order + 1


def test_averaging_needs_zoh():
    with pytest.raises(WncsError, match="averaging sensor needs discretization"):
        c2d([1.0], [1.0, 1.0], TS, method="tustin", sensor="average")


def test_delay_margin_with_the_averaging_sensor_matches_the_pole_scan():
    """The frequency-domain margin (sampled_delay_margin) and the closed-loop pole scan
    (discrete_critical_delay), two computations of one model; the mean speed's half sample of lag
    costs the thesis gains about 10 ms of delay margin."""
    plant = control.tf([4.159], [1.0, 3.888])
    c = PIGains(1.69, 7.44, TS).tf()
    fd = sampled_delay_margin(plant, c, TS, sensor="average")
    scan = discrete_critical_delay(plant, c, TS, sensor="average")
    assert fd == pytest.approx(scan, abs=1e-6)
    assert sampled_delay_margin(plant, c, TS) - fd == pytest.approx(0.0098, abs=0.001)
    p2, c2 = control.tf(*SECOND), PIGains(4.0, 10.0, TS).tf()
    assert sampled_delay_margin(p2, c2, TS, dead_time=0.04, sensor="average") == pytest.approx(
        discrete_critical_delay(p2, c2, TS, sensor="average") - 0.04, abs=1e-6)


def test_true_loop_of_the_thesis_gains():
    tl = true_loop([4.159], [1.0, 3.888], 0.0, PIGains(1.69, 7.44, TS), 0.0, 255.0, "clamp", 20, 136.4, 3.0)
    assert tl.settled and not tl.limit_cycle
    assert tl.phase_margin_deg == pytest.approx(79.55, abs=0.05)
    assert tl.settle_band_rps == pytest.approx(2.728)
    assert tl.overshoot_percent < 1.0 and 0.3 < tl.settling_time_s < 0.5


def test_an_aggressive_pi_is_flagged():
    """Gains three times the thesis's on a motor with 60 ms dead time: below both margins, and said so."""
    tl = true_loop([4.159], [1.0, 3.888], 0.06, PIGains(5.0, 40.0, TS), 0.0, 255.0, "clamp", 20, 136.4, 6.0)
    assert tl.gain_margin < 2.0 and tl.phase_margin_deg < 30.0
    w = margin_warnings(tl.to_dict(), "the loop")
    assert any("gain margin" in x for x in w) and any("phase margin" in x for x in w)


def test_perturbed_plants_are_the_interval_corners():
    unc = {"gain": {"value": 1.0, "std": 0.05, "ci95": [0.9, 1.1]},
           "time_constant": {"value": 0.25, "std": 0.01, "ci95": [0.23, 0.27]},
           "input_delay": {"value": 0.01, "std": 0.01, "ci95": [0.0, 0.03]}}
    corners = perturbed_plants([4.0], [1.0, 4.0], 0.01, unc)
    assert len(corners) == 8
    gains = sorted({round(n[0] / d[1], 9) for n, d, _ in corners})
    taus = sorted({round(1 / d[1], 9) for _, d, _ in corners})
    assert gains == pytest.approx([0.9, 1.1]) and taus == pytest.approx([0.23, 0.27])
    assert sorted({th for *_, th in corners}) == [0.0, 0.03]
    assert len(perturbed_plants(*SECOND, 0.0, {"gain": unc["gain"]})) == 2   # second order: the gain only
    assert perturbed_plants([4.0], [1.0, 4.0], 0.0, None) == []


def test_worst_case_takes_the_worst_of_each_figure():
    g = PIGains(1.69, 7.44, TS)
    loops = [true_loop([k * 4.159], [1.0, 3.888], 0.0, g, 0.0, 255.0, "clamp", 20, 136.4, 3.0) for k in (0.8, 1.25)]
    w = worst_case(loops)
    assert w["phase_margin_deg"] == min(x.phase_margin_deg for x in loops)
    assert w["gain_margin"] == min(x.gain_margin for x in loops)
    assert w["settling_time_s"] == max(x.settling_time_s for x in loops)
    assert w["plants"] == 2 and w["settled"]
    assert worst_case([]) is None
    assert math.isfinite(w["delay_margin_s"])
