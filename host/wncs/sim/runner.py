"""Run one scenario in the emulator and score it: the one path ``wncs simulate`` and ``wncs reproduce`` share.

:func:`run_scenario` simulates a :class:`wncs.sim.cosim.SimConfig`
(:func:`wncs.sim.cosim.simulate`) and scores the result with
:func:`wncs.sim.scenarios.evaluate` on the setpoint profile that ran: over the
whole record, and from the second setpoint step on (which separates the
start-up transient: the adaptive predictors run on the estimator's initial 0
and its vacant-sampling ramp until the first echo returns, thesis 4.2); and
the eq. 4.16 bound's speed trace for plots (:func:`wncs.sim.scenarios.bound_speed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wncs.sim.cosim import SimConfig, simulate
from wncs.sim.scenarios import ScenarioMetrics, bound_speed, evaluate
from wncs.sim.simresult import SimResult

__all__ = ["ScenarioRun", "run_scenario"]


@dataclass
class ScenarioRun:
    """One scored run.

    Attributes
    ----------
    config : SimConfig
    profile : list of [t_s, rps]
        The setpoint profile that ran (the config's, else the design's).
    result : SimResult
    metrics : ScenarioMetrics
        Over the whole record.
    metrics_after_first_step : ScenarioMetrics or None
        From the second setpoint step on; None for a one-level profile or a
        second step later than two samples before the end.
    y_bound : numpy.ndarray
        The eq. 4.16 limit's speed at each sample (rps), for plots.
    """

    config: SimConfig
    profile: list
    result: SimResult
    metrics: ScenarioMetrics
    metrics_after_first_step: ScenarioMetrics | None
    y_bound: np.ndarray


def run_scenario(cfg: SimConfig, simulator=None) -> ScenarioRun:
    """Simulate ``cfg`` and score it (see the module docstring).

    ``simulator`` runs the loop (default :func:`wncs.sim.cosim.simulate`, the host emulator;
    :func:`wncs.sim.simavr.simulate_simavr` runs the Uno ELFs on simavr).

    Raises
    ------
    WncsError
        Bad configuration (from :func:`wncs.sim.cosim.simulate`) or a run too short to score.
    """
    res = (simulator or simulate)(cfg)
    design = cfg.design
    profile = [list(p) for p in (cfg.setpoint if cfg.setpoint is not None else design["setpoint"]["profile"])]
    m = evaluate(res, design, profile)
    m2 = None
    if len(profile) > 1 and profile[1][0] < float(cfg.duration) - 2 * float(design["ts"]):
        m2 = evaluate(res, design, profile, t_from=profile[1][0])
    return ScenarioRun(cfg, profile, res, m, m2, bound_speed(res.t, res.rtt_true, design, profile))
