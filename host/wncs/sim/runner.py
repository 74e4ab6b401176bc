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

from wncs.design.metrics import StepMetrics, step_metrics
from wncs.design.trueloop import settle_band
from wncs.registry import ControllerKind, NetworkPreset
from wncs.sim.cosim import SimConfig, simulate
from wncs.sim.scenarios import ScenarioMetrics, bound_speed, evaluate
from wncs.sim.simresult import SimResult

__all__ = ["ScenarioRun", "run_scenario", "emulated_step"]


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


def emulated_step(design: dict, t_step: float = 0.0, duration: float | None = None,
                  controller=ControllerKind.WIRED, network=NetworkPreset.P2P, **sim) -> StepMetrics:
    """The generated firmware's step to the design's ``achieved.step_rps``, scored as the design scores its own.

    :func:`wncs.design.metrics.step_metrics` of the motor's speed at the ticks, with the band of
    :func:`wncs.design.trueloop.settle_band`. ``t_step = 0``: the step from rest at the start, timed from
    the node's first sample (the design's sample 0); ``t_step > 0``: the setpoint is 0 until then (an
    adaptive predictor's RTT estimate settles first) and the step is timed from it. ``duration`` defaults to
    ``t_step + max(3 s, 150 Ts)``; ``sim`` goes to :class:`wncs.sim.cosim.SimConfig` (``board``, ``motor``,
    ``motor_noise``, ``build_dir``, ...).
    """
    r, ts = design["controller"]["achieved"]["step_rps"], float(design["ts"])
    if duration is None:
        duration = t_step + max(3.0, 150 * ts)
    profile = [[0.0, r]] if t_step == 0 else [[0.0, 0.0], [t_step, r], [20.0, r]]
    res = simulate(SimConfig(design, controller=controller, network=network, duration=duration, setpoint=profile,
                             **sim))
    band = settle_band(r, int(design["sensor"]["slots"]), ts)
    if t_step == 0:
        return step_metrics(res.t - res.t[0], res.speed_true, r, settle_band=band / r)
    k = res.t >= t_step
    return step_metrics(res.t[k] - t_step, res.speed_true[k], r, settle_band=band / r)
