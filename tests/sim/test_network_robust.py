"""The default design holds its IAE goal over the relay and p2p networks for motors across the range.

The adaptive Smith predictor (the generated C controller and plant nodes in the emulator, the online
RTT estimator, the networks' jitter) on the seven motors of wncs.sim.catalog: the thesis's, 30 ms .. 1 s, second order, dead
time, 11 .. 1000 slots. Goal (the worst of three seeds): IAE at most 1.5 times the eq. 4.16 bound on
the relay (160-400 ms, varying) and 1.2 times on p2p. Measured: relay 1.02-1.10, p2p 0.98-1.01 (1.01-1.15 and 1.00-1.12 with the
tick-sampled predictor model; below 1 where the bound's own loop is slower than the one that runs). The
default delay model is exact; a rational one (the thesis's DFR) on the same fast motors runs at
3.3-8.4 times the bound on the relay, which the design's small-gain check (wncs.design.predictor)
refuses.
"""

from __future__ import annotations

import pytest

from conftest import assert_one_line_error
from wncs.design.config import load_config
from wncs.design.pipeline import build_design
from wncs.errors import WncsError
from wncs.registry import ControllerKind, DelayModel, NetworkPreset
from wncs.sim.catalog import RANGE_MOTORS, config_for
from wncs.sim.cosim import SimConfig
from wncs.sim.emulator import host_compiler_available
from wncs.sim.runner import run_scenario

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host gcc/g++")

MOTORS = RANGE_MOTORS
GOAL = {NetworkPreset.RELAY: 1.5, NetworkPreset.P2P: 1.2}
SEEDS = (0, 1, 2)


def _cfg(name, model=None):
    cfg = config_for(MOTORS[name], load_config())
    if model is not None:
        cfg["delay"]["model"] = model
    return cfg


def _worst(design, network, tmp_path):
    return max(run_scenario(SimConfig(design, controller=ControllerKind.ADAPTIVE_SMITH, network=network, seed=s,
                                      duration=20.0, build_dir=str(tmp_path))).metrics.iae_ratio for s in SEEDS)


@pytest.mark.parametrize("name", list(MOTORS))
def test_the_default_design_meets_the_iae_goal_on_relay_and_p2p(name, tmp_path):
    d = build_design(_cfg(name))
    assert d["delay"]["model"] == DelayModel.EXACT and d["delay"]["robustness"]["small_gain"] < 0.2
    for network, goal in GOAL.items():
        assert _worst(d, network, tmp_path) <= goal, network


def test_a_rational_delay_model_the_relay_breaks_is_refused(tmp_path):
    """The 40 ms motor with the thesis's DFR: the small-gain figure is 1.48 at the relay's 400 ms, the design
    refuses it in one line; forced, it is written with the warning, and the emulator bears the check out."""
    with pytest.raises(WncsError, match=r"delay model dfr is not robustly stable over round trips of 60-400 ms"):
        build_design(_cfg("tau40-11slots", DelayModel.DFR))
    d = build_design(_cfg("tau40-11slots", DelayModel.DFR), force=True)
    assert d["delay"]["robustness"]["small_gain"] > 1.0
    assert any("(written with --force)" in n for n in d["notes"])
    assert _worst(d, NetworkPreset.RELAY, tmp_path) > 3.0
    # the p2p link alone is within the model's reach: no refusal
    cfg = _cfg("tau40-11slots", DelayModel.DFR)
    cfg["delay"]["rtt_range_s"] = [0.06, 0.08]
    assert build_design(cfg)["delay"]["robustness"]["small_gain"] < 0.2


def test_cli_refuses_in_one_line_and_forces(run_cli, tmp_path):
    (tmp_path / "wncs.toml").write_text('[plant]\nnum = [26.75]\nden = [1.0, 25.0]\n[sensor]\nslots = 11\n'
                                        '[delay]\nmodel = "dfr"\n')
    assert_one_line_error(run_cli("design", "--config", "wncs.toml", "-o", "d.json"),
                          "not robustly stable", "--force")
    assert not (tmp_path / "d.json").exists()
    res = run_cli("design", "--config", "wncs.toml", "--force", "-o", "d.json")
    assert res.rc == 0 and "warning: the adaptive Smith predictor's delay model dfr" in res.stdout
