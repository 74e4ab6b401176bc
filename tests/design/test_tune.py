"""The default PI design (wncs.design.tune) and the delay margin it is checked with.

The delay margin of the sampled loop is found two independent ways: from the
closed-loop poles of the fractional-delay ZOH state-space model
(``discrete_critical_delay``, whose cost grows with the delay) and from the
frequency response of the modified z-transform (``sampled_delay_margin``). Both
solve to better than 1e-7 s, so they must agree to 1e-6 s.
"""

import math

import control
import numpy as np
import pytest

from wncs.design import stability as st
from wncs.design.discretize import c2d
from wncs.design.pi import PIGains, loop_margins
from wncs.design.pipeline import build_design
from wncs.design.config import load_config
from wncs.design.tune import slowest_time_constant
from wncs.design.trueloop import sensed_plant

THESIS = control.tf([4.159], [1.0, 3.888])
K_THESIS = 4.159 / 3.888     # rps per PWM count


def test_sampled_delay_margin_matches_the_exact_method_on_the_thesis_loop():
    c = PIGains(1.69, 7.44, 0.02).tf()
    fast = st.sampled_delay_margin(THESIS, c, 0.02)
    exact = st.discrete_critical_delay(THESIS, c, 0.02)
    assert exact == pytest.approx(0.196, abs=0.0005)          # errata 23
    assert fast == pytest.approx(exact, abs=1e-6)


@pytest.mark.parametrize("num, den, kp, ki, theta", [
    ([4.159], [1.0, 3.888], 1.156, 12.83, 0.03),             # tuned thesis loop, 1.5 samples of dead time
    ([4.0], [0.05, 0.5, 1.0], 1.0, 3.0, 0.013),              # second order, fractional dead time
    ([4.0], [0.25, 1.0, 1.0], 1.0, 3.0, 0.04),               # repeated pole (no eigen-decomposition shortcut)
])
def test_sampled_delay_margin_with_dead_time_matches_the_exact_method(num, den, kp, ki, theta):
    plant, c = control.tf(num, den), PIGains(kp, ki, 0.02).tf()
    fast = st.sampled_delay_margin(plant, c, 0.02, dead_time=theta)
    exact = st.discrete_critical_delay(plant, c, 0.02) - theta
    assert fast == pytest.approx(exact, abs=1e-6)
    # just inside / outside the margin: the exact closed-loop poles agree
    assert st.closed_loop_spectral_radius(plant, c, 0.02, theta + fast - 1e-4) < 1.0
    assert st.closed_loop_spectral_radius(plant, c, 0.02, theta + fast + 1e-4) > 1.0


def test_modified_z_response_is_the_state_space_model():
    plant = control.tf([4.0], [0.05, 0.5, 1.0])
    w = np.array([0.5, 5.0, 50.0, 150.0])
    for tau in (0.0, 0.013, 0.04, 0.057):
        ref = control.frequency_response(st.zoh_delay_equivalent(plant, 0.02, tau), w).complex.ravel()
        assert np.max(np.abs(st.modified_z_response(plant, 0.02, tau, w) - ref)) < 1e-12


def test_c2d_with_dead_time():
    g0 = c2d([4.159], [1.0, 3.888], 0.02)
    g2 = c2d([4.159], [1.0, 3.888], 0.02, input_delay=0.04)       # two whole samples: z^-2 G(z)
    assert g2.num == (0.0, 0.0) + g0.num and g2.den == g0.den + (0.0, 0.0)
    g = c2d([4.159], [1.0, 3.888], 0.02, input_delay=0.03)         # modified z-transform, one more order
    assert g.order == 3 and g.dc_gain == pytest.approx(g0.dc_gain, rel=1e-12)
    w = np.array([1.0, 30.0])
    ref = st.modified_z_response(THESIS, 0.02, 0.03, w)
    assert np.max(np.abs(g(np.exp(1j * w * 0.02)) - ref)) < 1e-12


def _motors():
    """The issue's target range: gain 0.01x..10x the thesis's, time constants 0.1..1 s, first and
    second order, dead time 0..2 samples (20 ms)."""
    out = []
    for kf in (0.01, 1.0, 10.0):
        for taus in ((0.1,), (0.3,), (1.0,), (0.1, 0.1), (1.0, 0.1), (0.5, 0.2), (1.0, 1.0)):
            for theta in (0.0, 0.03, 0.04):
                if kf == 1.0 and theta == 0.03:
                    continue
                den = [1.0]
                for t in taus:
                    den = list(np.polymul(den, [t, 1.0]))
                out.append((kf, taus, theta, [K_THESIS * kf], [float(x) for x in den]))
    return out


@pytest.mark.parametrize("kf, taus, theta, num, den", _motors(),
                         ids=[f"K{m[0]:g}-tau{'-'.join(map(str, m[1]))}-theta{m[2]:g}" for m in _motors()])
def test_tuned_design_meets_the_targets_over_the_range(kf, taus, theta, num, den):
    """PM 50..70 deg, crossover no slower than the open-loop pole, stable with the 80 ms p2p round trip."""
    plant = {"num": num, "den": den, "input_delay": theta, "units": {"input": "pwm", "output": "rps"}}
    d = build_design(load_config(), plant, "grid")
    c, a = d["controller"], d["controller"]["achieved"]
    assert c["design"] == "tuner"
    assert 50.0 <= a["phase_margin_deg"] <= 70.0
    w_pole = 1.0 / slowest_time_constant(num, den)
    # 0.1 %: the brentq tolerance of the crossover; slower only where the phase lag forbids it, and said
    assert a["crossover_rad_s"] >= w_pole * (1 - 1e-3) or any("slower than the open-loop pole" in n for n in d["notes"])
    assert d["margins"]["delay_margin_s"] > 0.08
    # independently: the closed-loop poles of the exact sampled loop with dead time + 80 ms round trip
    pc = control.tf(num, den)
    ctl = PIGains(c["kp"], c["ki"], d["ts"]).tf()
    assert st.closed_loop_spectral_radius(pc, ctl, d["ts"], theta + 0.08, sensor="average") < 1.0
    # and the PM is python-control's on the plant as the node measures it (the encoder's mean speed)
    gm = sensed_plant(num, den, d["ts"], theta).as_control()
    assert loop_margins(ctl * gm).phase_margin_deg == pytest.approx(a["phase_margin_deg"], abs=1e-6)
    # the setpoints are reachable: every level below the steady speed at full duty
    y_full = num[0] / den[-1] * c["u_max"]
    assert max(r for _, r in d["setpoint"]["profile"]) < y_full
    assert d["setpoint"]["pot_full_rps"] == pytest.approx(0.75 * y_full, rel=5e-3)   # 3 significant digits


def test_delay_margin_requirement_follows_delay_tau(tmp_path):
    """A longer round trip (300 ms) asks for a slower crossover; where 1.25 x 300 ms cannot be had at 60 deg
    (the PI tends to a pure integrator, whose delay margin stops growing) the most robust crossover is used
    and the design says so, still stable at the round trip itself."""
    p = tmp_path / "wncs.toml"
    p.write_text("[delay]\ntau = 0.3\n")
    d = build_design(load_config(p))
    assert d["margins"]["required_delay_margin_s"] == pytest.approx(1.25 * 0.3)
    dm = d["margins"]["delay_margin_s"]
    assert 0.3 < dm < 0.38
    assert d["controller"]["achieved"]["crossover_rad_s"] < 3.888
    assert math.isclose(d["controller"]["achieved"]["phase_margin_deg"], 60.0, abs_tol=0.01)
    assert dm >= 0.375 - 1e-3 or any("no crossover keeps a delay margin of 375 ms" in n for n in d["notes"])
    assert any("slower than the open-loop pole" in n for n in d["notes"])
