"""The thesis experiments as named emulator scenarios, and the metrics of a run.

A :class:`Scenario` is a named set of :class:`wncs.sim.emulator.SimConfig` fields
(controller, delay model, classical fixed delay, network, duration, setpoint
profile, seed) that reproduces one experiment of the thesis:

========================  ===============================================  ======================
scenario                  what                                             thesis
========================  ===============================================  ======================
``wired-pi``              PI on one board, no link                         fig. 2.26
``pi-80``                 PI over the point-to-point link (80 ms)          fig. 3.19, 4.18
``pi-240/300/400``        PI with a software-added round trip              fig. 3.20-3.22
``pi-relay``              PI over the two-relay link (160-400 ms)          (3.10.1; not plotted)
``smith-80/240/300/400``  classical Smith, predictor delay = true delay    fig. 4.29-4.32
``smith60-p2p``           classical Smith fixed at 60 ms, p2p link         fig. 4.19
``smith60-relay-1/-2``    classical Smith fixed at 60 ms, relay link       fig. 4.20-4.23 (1st, 2nd time)
``adaptive-dfr-...``      adaptive Smith, DFR delay model                  fig. 4.33-4.35, 4.27-4.28
``adaptive-pade-...``     adaptive Smith, 2nd-order Pade delay model       fig. 4.36-4.38, 4.25-4.26
``adaptive-exact-...``    adaptive Smith, exact (ring-buffer) delay        (not in the thesis)
========================  ===============================================  ======================

The adaptive scenarios exist at 240, 300 and 400 ms (``fixed:S`` network) and
on the relay network (``-relay``).

Where the scenarios differ from the thesis
------------------------------------------
* The classical predictor's delay model is ``exact`` (the ring buffer): the
  thesis's eq. 4.18 is a fitted model of MATLAB's transport-delay block
  (``0.9971 z^-3`` plus residues), i.e. a pure delay of 3 samples.
* Thesis section 4.8 calls the point-to-point delay 60 ms, section 3.10.1 and
  4.3 measure 80 ms; the ``p2p`` network is 80 ms (wncs.sim.network) and the
  classical 60 ms predictor therefore runs 20 ms short on it (fig. 4.19).
* The setpoint profile (:data:`THESIS_PROFILE`) is a stand-in for the
  thesis's hand-operated steps: 0 -> 100 -> 150 -> 60 -> 120 rps every 5 s.

Metrics (:func:`evaluate`): the step metrics of :func:`wncs.design.metrics.profile_metrics`
on the whole record; the RTT estimator's error against the true round trip
after its first measurement; and ``iae_bound``, the limit eq. 4.16 sets for a
Smith predictor with a perfect model and delay estimate: the delay-free
closed loop (same discrete plant model and PI, float, with the actuator
limits) on the same setpoints, delayed by the true round trip at each
instant. ``iae_ratio = iae / iae_bound``; 1 is the best any predictor can do.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from wncs.design.config import THESIS_POT_FULL_RPS
from wncs.design.discretize import DiscreteTF
from wncs.design.metrics import profile_metrics, simulate_loop
from wncs.design.pi import PIController, PIGains
from wncs.design.pipeline import pot_full_rps
from wncs.design.setpoint import profile_period, setpoint_at  # noqa: F401 (re-exported)
from wncs.errors import WncsError
from wncs.registry import ControllerKind, DelayModel, NetworkPreset, SmithMode
from wncs.sim.cosim import SimConfig

__all__ = [
    "THESIS_PROFILE",
    "PROFILE_PERIOD_S",
    "DEFAULT_DURATION_S",
    "Scenario",
    "ScenarioMetrics",
    "step_profile",
    "setpoint_at",
    "profile_period",
    "distinct_times",
    "for_design",
    "list_scenarios",
    "get",
    "sim_config",
    "delay_free_response",
    "iae_bound",
    "bound_speed",
    "rtt_errors",
    "evaluate",
    "METRIC_KEYS",
]

#: Steps within 0..200 rps, up and down (the levels of the thesis's figures).
PROFILE_LEVELS = (100.0, 150.0, 60.0, 120.0)
#: Seconds between setpoint changes: long enough for the PI loop at 400 ms to ring down.
PROFILE_PERIOD_S = 5.0
#: Default scenario length (one period per level).
DEFAULT_DURATION_S = PROFILE_PERIOD_S * len(PROFILE_LEVELS)

#: Report family of the classical predictor fixed at the thesis's 60 ms (fig. 4.19-4.23).
_CLASSICAL_60 = f"{SmithMode.CLASSICAL}-60"


def step_profile(levels=PROFILE_LEVELS, period: float = PROFILE_PERIOD_S, start: float = 0.0) -> list[list[float]]:
    """A piecewise-constant setpoint profile ``[[t_s, rps], ...]``.

    Parameters
    ----------
    levels : sequence of float
        Setpoints (rps), each within 0..200 rps (the motor's range, thesis 3.10).
    period : float
        Seconds each level is held (> 0).
    start : float
        Time of the first level (s, >= 0); the motor is at rest before.

    Returns
    -------
    list of [float, float]
    """
    if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
        raise WncsError(f"profile period must be a number of seconds > 0 (got {period!r})")
    if not (isinstance(start, (int, float)) and math.isfinite(start) and start >= 0):
        raise WncsError(f"profile start must be a number of seconds >= 0 (got {start!r})")
    out = []
    for i, v in enumerate(levels):
        if not (isinstance(v, (int, float)) and 0.0 <= v <= 200.0):
            raise WncsError(f"setpoint {v!r} is outside the motor's range 0..200 rps")
        out.append([float(start + i * period), float(v)])
    if not out:
        raise WncsError("a setpoint profile needs at least one level")
    return out


#: The default profile: 0 -> 100 -> 150 -> 60 -> 120 rps, a step every 5 s.
THESIS_PROFILE = step_profile()


def for_design(profile, design: dict) -> list[list[float]]:
    """A thesis-scale profile (levels within the thesis's 0..200 rps pot) scaled to a design's pot full scale.

    The scenarios' levels are the thesis's (100, 150, 60, 120 rps of a 200 rps
    pot); for another motor they are the same fractions of *its* pot full scale
    (``setpoint.pot_full_rps`` of ``design.json``, from its reachable range). For
    the thesis design the factor is exactly 1 and the profile is unchanged.
    """

    k = pot_full_rps(design) / THESIS_POT_FULL_RPS
    return [[float(t), float(r) * k] for t, r in profile]




@dataclass(frozen=True)
class Scenario:
    """One named experiment: the :class:`wncs.sim.emulator.SimConfig` fields it sets.

    Attributes
    ----------
    name : str
    title : str
        One line, for plots and tables.
    figure : str
        The thesis figure(s) it reproduces ("" if none).
    controller : ControllerKind
        One of :data:`wncs.registry.EMULATED_CONTROLLERS`.
    delay_model : DelayModel
        The predictor's delay model, one of :data:`wncs.registry.FIRMWARE_DELAY_MODELS` (ignored by
        ``pi`` and ``wired``).
    delay : float or None
        Classical predictor's fixed delay (s); None = the design's ``smith.tau_fixed``.
    network : str
        A :func:`wncs.sim.network.network_from_spec` spec.
    duration : float
        s.
    setpoint : list of [t_s, rps]
    seed : int
    group : str
        Family for the reproduce report's tables (``pi``, ``classical``, ``adaptive``, ...).
    nominal_rtt_s : float or None
        The round trip the experiment is about (s), for tables; None for a varying delay.
    """

    name: str
    title: str
    figure: str
    controller: ControllerKind
    delay_model: DelayModel = DelayModel.EXACT
    delay: float | None = None
    network: str = NetworkPreset.WIRED
    duration: float = DEFAULT_DURATION_S
    setpoint: list = field(default_factory=lambda: [list(p) for p in THESIS_PROFILE])
    seed: int = 0
    group: str = ""
    nominal_rtt_s: float | None = None

    def fields(self) -> dict:
        """The SimConfig keyword arguments (without ``design`` and ``board``)."""
        return {
            "controller": self.controller,
            "delay_model": self.delay_model,
            "delay": self.delay,
            "network": self.network,
            "duration": float(self.duration),
            "setpoint": [list(p) for p in self.setpoint],
            "seed": int(self.seed),
        }


def _net(rtt_ms: int) -> str:
    # the point-to-point link is 80 ms by itself; the larger delays were added in software (thesis 3.11)
    return NetworkPreset.P2P if rtt_ms == 80 else f"fixed:{rtt_ms / 1000:g}"


def _build() -> dict[str, Scenario]:
    wired, pi, smith, adaptive = (ControllerKind.WIRED, ControllerKind.PI, ControllerKind.SMITH,
                                  ControllerKind.ADAPTIVE_SMITH)
    exact, relay = DelayModel.EXACT, NetworkPreset.RELAY
    sc: list[Scenario] = [
        Scenario(f"{wired}-{pi}", "PI controller, wired (no link)", "2.26", wired, network=NetworkPreset.WIRED,
                 group=wired, nominal_rtt_s=0.0),
    ]
    pi_figs = {80: "3.19", 240: "3.20", 300: "3.21", 400: "3.22"}
    sm_figs = {80: "4.29", 240: "4.30", 300: "4.31", 400: "4.32"}
    dfr_figs = {240: "4.33", 300: "4.34", 400: "4.35"}
    pade_figs = {240: "4.36", 300: "4.37", 400: "4.38"}
    for ms in (80, 240, 300, 400):
        where = "point-to-point link" if ms == 80 else "fixed round trip"
        sc.append(Scenario(f"{pi}-{ms}", f"PI alone, {where} {ms} ms", pi_figs[ms], pi, network=_net(ms),
                           group=pi, nominal_rtt_s=ms / 1000))
    sc.append(Scenario(f"{pi}-{relay}", "PI alone, relay network (160-400 ms)", "", pi, network=relay, group=pi))
    for ms in (80, 240, 300, 400):
        sc.append(Scenario(f"{smith}-{ms}", f"classical Smith (delay {ms} ms, exact), round trip {ms} ms", sm_figs[ms],
                           smith, exact, ms / 1000, _net(ms), group=SmithMode.CLASSICAL, nominal_rtt_s=ms / 1000))
    sc.append(Scenario(f"{smith}60-{NetworkPreset.P2P}", "classical Smith fixed at 60 ms, point-to-point link (80 ms)",
                       "4.19", smith, exact, 0.06, NetworkPreset.P2P, group=_CLASSICAL_60, nominal_rtt_s=0.08))
    sc.append(Scenario(f"{smith}60-{relay}-1", "classical Smith fixed at 60 ms, relay network (1st run)", "4.20-4.21",
                       smith, exact, 0.06, relay, seed=0, group=_CLASSICAL_60))
    sc.append(Scenario(f"{smith}60-{relay}-2", "classical Smith fixed at 60 ms, relay network (2nd run)", "4.22-4.23",
                       smith, exact, 0.06, relay, seed=1, group=_CLASSICAL_60))
    for model, figs, relay_fig, label in ((DelayModel.DFR, dfr_figs, "4.27-4.28", "DFR"),
                                          (DelayModel.PADE, pade_figs, "4.25-4.26", "Pade"),
                                          (exact, {}, "", "exact delay")):
        for ms in (240, 300, 400):
            sc.append(Scenario(f"{SmithMode.ADAPTIVE}-{model}-{ms}", f"adaptive Smith ({label}), fixed round trip {ms} ms",
                               figs.get(ms, ""), adaptive, model, None, _net(ms), group=SmithMode.ADAPTIVE,
                               nominal_rtt_s=ms / 1000))
        sc.append(Scenario(f"{SmithMode.ADAPTIVE}-{model}-{relay}", f"adaptive Smith ({label}), relay network (160-400 ms)",
                           relay_fig, adaptive, model, None, relay, group=SmithMode.ADAPTIVE))
    return {s.name: s for s in sc}


_SCENARIOS = _build()


def list_scenarios() -> list[Scenario]:
    """Every named scenario, in the order of the thesis."""
    return list(_SCENARIOS.values())


def get(name: str) -> Scenario:
    """The scenario called ``name``; a one-line :class:`WncsError` listing the names otherwise."""
    try:
        return _SCENARIOS[name]
    except (KeyError, TypeError):
        raise WncsError(f"unknown scenario {name!r}; `wncs simulate --list` lists them "
                        f"({', '.join(_SCENARIOS)})") from None


def sim_config(scenario: Scenario | str, design: dict, board: str = "due", **overrides):
    """A :class:`wncs.sim.emulator.SimConfig` for a scenario; keyword overrides replace its fields."""
    sc = get(scenario) if isinstance(scenario, str) else scenario
    kw = sc.fields()
    bad = set(overrides) - set(kw) - {"reference"}
    if bad:
        raise WncsError(f"unknown scenario override(s) {', '.join(sorted(bad))}")
    kw["setpoint"] = for_design(kw["setpoint"], design)
    kw.update(overrides)
    return SimConfig(design=design, board=board, **kw)


# --------------------------------------------------------------------------- metrics

#: Keys of :meth:`ScenarioMetrics.to_dict` that every report and ``--json`` carries.
METRIC_KEYS = ("iae", "ise", "overshoot_percent", "settling_time_s", "steady_state_error", "control_effort",
               "rtt_error_mean_ms", "rtt_error_max_ms", "iae_bound", "iae_ratio")


@dataclass(frozen=True)
class ScenarioMetrics:
    """Figures of one run (see the module docstring).

    Attributes
    ----------
    iae, ise : float
        rps s and rps^2 s over the whole record.
    overshoot_percent : float
        Worst segment, % of its step.
    settling_time_s : float
        Worst segment (2 % band); nan if a segment never settles.
    steady_state_error : float
        Largest absolute segment steady-state error, rps.
    control_effort : float
        ``int duty^2 dt``, PWM counts^2 s.
    rtt_error_mean_ms, rtt_error_max_ms : float
        ``|rtt_est - rtt_true|`` after the estimator's first measurement (nan
        if the run has no estimator or no measurement).
    iae_bound : float
        IAE of the eq. 4.16 limit (rps s).
    iae_ratio : float
    rtt_true_min_ms, rtt_true_max_ms : float
        Range of the true round trip during the run.
    iae_measured : float
        IAE on the measured (encoder) speed instead of the true speed.
    duty_ref_max_diff : float
        Largest ``|duty - duty_ref|`` (model PWM counts) of the C controller
        against the float reference, nan without reference.
    """

    iae: float
    ise: float
    overshoot_percent: float
    settling_time_s: float
    steady_state_error: float
    control_effort: float
    rtt_error_mean_ms: float
    rtt_error_max_ms: float
    iae_bound: float
    iae_ratio: float
    rtt_true_min_ms: float = math.nan
    rtt_true_max_ms: float = math.nan
    iae_measured: float = math.nan
    duty_ref_max_diff: float = math.nan

    def to_dict(self) -> dict:
        """JSON-able: nan and inf become None."""
        return {k: (float(v) if v is not None and math.isfinite(v) else None) for k, v in asdict(self).items()}


def _arr(res, name, n=None):
    v = getattr(res, name, None)
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if n is not None and a.shape != (n,):
        raise WncsError(f"result field {name} has shape {a.shape}, expected ({n},)")
    return a


def delay_free_response(design: dict, profile, duration: float, ts: float | None = None, t0: float = 0.0):
    """The delay-free closed loop of eq. 4.16 on a setpoint profile.

    The design's discrete plant model ``plant_discrete`` and its PI (float,
    unrounded output, with the actuator limits and the anti-windup mode) run
    by :func:`wncs.design.metrics.simulate_loop` at the design's ``Ts``, starting at
    rest at ``t0`` with the setpoints ``r(t0 + k Ts)``.

    Returns
    -------
    t, y : numpy.ndarray
        Sample times ``t0 + k Ts`` (s) up to ``duration`` and the plant output (rps).
    """
    ts = float(design["ts"]) if ts is None else float(ts)
    pd = design["plant_discrete"]
    g = DiscreteTF(tuple(pd["num"]), tuple(pd["den"]), ts)
    c = design["controller"]
    ctrl = PIController(PIGains(c["kp"], c["ki"], ts), c["u_min"], c["u_max"], anti_windup=c["anti_windup"],
                        integral_threshold=c.get("integral_threshold"), backcalc_gain=c.get("backcalc_gain", 1.0))
    n = int(math.floor(max(duration - t0, 0.0) / ts + 1e-9)) + 1
    t = t0 + np.arange(n) * ts
    lr = simulate_loop(g, ctrl, setpoint_at(profile, t), max(n, 2), rounding=False)
    return t0 + lr.t, lr.y


def iae_bound(t, r, rtt_true, design: dict, profile, t_start: float | None = None) -> tuple[float, np.ndarray]:
    """IAE of ``r`` against the delay-free loop delayed by the true round trip (eq. 4.16).

    ``y_b(t_k) = y_free(t_k - rtt_true[k])`` with ``y_free`` from
    :func:`delay_free_response` linearly interpolated between its samples
    (0 before it starts); the IAE uses the same rule as
    :func:`wncs.design.metrics.profile_metrics`. The delay-free loop starts at the
    run's first sample ``t[0]`` (``t_start``): a networked controller cannot
    act before its first sensor frame has arrived (one uplink delay after the
    plant's first tick), and eq. 4.16 is the loop delayed from that instant.

    Parameters
    ----------
    t, r, rtt_true : array_like
        The run's sample times (s), setpoints (rps) and true round trips (s).
    design : dict
    profile : list of [t_s, rps]
        The setpoints the delay-free loop follows.
    t_start : float, optional
        When the delay-free loop starts (s); default ``t[0]``.

    Returns
    -------
    iae : float
    y_bound : numpy.ndarray
    """
    t = np.asarray(t, dtype=float)
    yb = bound_speed(t, rtt_true, design, profile, t_start)
    keep = distinct_times(t)  # samples sharing a millisecond last zero time
    return profile_metrics(t[keep], yb[keep], np.asarray(r, dtype=float)[keep]).iae, yb


def bound_speed(t, rtt_true, design: dict, profile, t_start: float | None = None) -> np.ndarray:
    """The speed of the eq. 4.16 limit at the run's samples: ``y_free(t_k - rtt_true[k])`` (see :func:`iae_bound`).

    Unlike the IAE it needs no strictly increasing ``t`` (two frames may share a millisecond), so
    plots of any run can show it.
    """
    t = np.asarray(t, dtype=float)
    rtt = np.nan_to_num(np.asarray(rtt_true, dtype=float), nan=0.0)
    t0 = float(t[0]) if t_start is None else float(t_start)
    tf, yf = delay_free_response(design, profile, float(t[-1]) + 1.0, t0=t0)
    tq = t - rtt
    return np.where(tq <= t0, 0.0, np.interp(tq, tf, yf))


def distinct_times(t) -> np.ndarray:
    """Mask of the samples that stay in force: the last of each group with the same time.

    Two sensor frames can reach the controller in the same millisecond (a
    bunched delivery after the relay's delay drops or an outage ends: the
    controller then runs one step per frame at the same ``millis()``), so an
    emulator result's ``t`` is non-decreasing, not strictly increasing. The
    duty of the later step is the one in force; the earlier ones last zero
    time and contribute nothing to an integral over time. The metrics
    (:func:`wncs.design.metrics.profile_metrics`) need strictly increasing
    times, so every metric here is taken on these samples.

    Raises
    ------
    WncsError
        If ``t`` decreases anywhere (not a run's time base).
    """
    t = np.asarray(t, dtype=float)
    d = np.diff(t)
    if np.any(d < 0) or not np.all(np.isfinite(t)):
        raise WncsError("sample times must be finite and non-decreasing (a run's controller clock)")
    return np.append(d > 0, True)


def rtt_errors(rtt_est, rtt_true, measured=None, ts: float = 0.02) -> tuple[float, float]:
    """Mean and max ``|rtt_est - rtt_true|`` (ms) from the estimator's first measurement on.

    Parameters
    ----------
    rtt_est, rtt_true : array_like
        s, one per sample.
    measured : array_like of bool, optional
        Whether a measurement had arrived by each sample. Default: detected
        from the estimate itself: before its first measurement the estimator
        holds its initial 0 and then grows by exactly ``ts`` per sample
        (vacant sampling, docs/formats.md), so the first sample whose
        estimate is neither 0 nor the previous one plus ``ts`` is the first
        measurement. (A measurement that equals the ramp to 1 us is taken
        one sample late, which can only drop an exact sample.)
    ts : float
        Sampling period (s).

    Returns
    -------
    mean_ms, max_ms : float
        nan if there is no measurement.
    """
    est = np.asarray(rtt_est, dtype=float)
    tru = np.asarray(rtt_true, dtype=float)
    if est.size == 0:
        return math.nan, math.nan
    if measured is not None:
        idx = np.flatnonzero(np.asarray(measured, dtype=bool))
    else:
        prev = np.concatenate([[0.0], est[:-1]])
        on_ramp = (np.abs(est) <= 1e-6) | (np.abs(est - prev - float(ts)) <= 1e-6)
        idx = np.flatnonzero(~on_ramp)
    if not idx.size:
        return math.nan, math.nan
    k0 = int(idx[0])
    err = np.abs(est[k0:] - tru[k0:])
    err = err[np.isfinite(err)]
    if not err.size:
        return math.nan, math.nan
    return float(np.mean(err) * 1e3), float(np.max(err) * 1e3)


class _Sub:
    """A sliced result: attributes only."""

    def __init__(self, **kw):
        self.__dict__.update(kw)


def evaluate(res, design: dict, profile=None, t_from: float | None = None) -> ScenarioMetrics:
    """The metrics of an emulator result (see the module docstring).

    The step metrics and the IAE are taken on the *true* motor speed at each
    sample's plant tick (``res.speed_true``), on the controller's time base
    ``res.t`` (the speed measured at the tick reaches the controller one
    uplink delay later, so that is the speed the controller's setpoint is
    answered with, as in eq. 4.16). The measured speed ``res.y`` carries the
    encoder's quantisation (2.5 rps per count at 20 slots, 20 ms) and its
    averaging over the sample, which no controller can remove: on the wired
    loop they add 15-20 % to the IAE against the float model. Its IAE is
    reported as ``iae_measured``. A result without ``speed_true`` is
    evaluated on ``y``.

    Parameters
    ----------
    res : wncs.sim.emulator.SimResult or any object with ``t``, ``r``, ``y``, ``duty``
        (and optionally ``speed_true``, ``rtt_true``, ``rtt_est``, ``duty_ref``).
    design : dict
        The design that ran (for ``iae_bound``).
    profile : list of [t_s, rps], optional
        The setpoint profile; default rebuilt from ``res.r``.
    t_from : float, optional
        Evaluate only the samples at ``t >= t_from`` (s), e.g. from the
        second setpoint step on, to separate the start-up transient (the
        delay-free loop still runs from ``t = 0``). RTT errors then count
        from ``t_from`` too.
    """
    t = _arr(res, "t")
    if t is None or t.ndim != 1 or t.size < 2:
        raise WncsError("the result has fewer than 2 samples; simulate for longer (--duration)")
    n = t.size
    names = ("t", "r", "y", "duty", "speed_true", "rtt_true", "rtt_est", "duty_ref", "rtt_measured")
    if np.any(np.diff(t) <= 0):
        # samples at the same controller millisecond: keep the later one, whose duty is in force
        last = distinct_times(t)
        sub = {k: np.asarray(getattr(res, k))[last] for k in names
               if getattr(res, k, None) is not None and np.shape(getattr(res, k)) == (n,)}
        if getattr(res, "t_start", None) is not None:
            sub["t_start"] = res.t_start
        return evaluate(_Sub(**sub), design, profile, t_from)
    if t_from is not None:
        keep = t >= float(t_from) - 1e-9
        if np.count_nonzero(keep) < 2:
            raise WncsError(f"fewer than 2 samples after t_from = {t_from} s")
        sub = {k: np.asarray(getattr(res, k))[keep] for k in names
               if getattr(res, k, None) is not None and np.shape(getattr(res, k)) == (n,)}
        if profile is None:
            profile = [[float(t[0]), float(np.asarray(res.r)[0])]] + [
                [float(t[i]), float(np.asarray(res.r)[i])] for i in np.flatnonzero(np.diff(np.asarray(res.r)) != 0) + 1]
        sub["t_start"] = float(t[0])
        sub_res = _Sub(**sub)
        m = evaluate(sub_res, design, profile)
        if "rtt_est" in sub and "rtt_true" in sub:
            # the estimator measured long before t_from: every sample counts
            err = np.abs(sub["rtt_est"] - sub["rtt_true"]) * 1e3
            err = err[np.isfinite(err)]
            if err.size:
                m = replace(m, rtt_error_mean_ms=float(err.mean()), rtt_error_max_ms=float(err.max()))
        return m
    r, y_meas, duty = _arr(res, "r", n), _arr(res, "y", n), _arr(res, "duty", n)
    y_true = _arr(res, "speed_true", n)
    y = y_meas if y_true is None else y_true
    pm = profile_metrics(t, y, r, duty)
    iae_meas = profile_metrics(t, y_meas, r).iae
    rtt_true = _arr(res, "rtt_true", n)
    rtt_est = _arr(res, "rtt_est", n)
    if rtt_true is None:
        rtt_true = np.zeros(n)
    if profile is None:
        ch = np.flatnonzero(np.diff(r) != 0) + 1
        profile = [[float(t[0]), float(r[0])]] + [[float(t[i]), float(r[i])] for i in ch]
    bound, _ = iae_bound(t, r, rtt_true, design, profile, getattr(res, "t_start", None))
    measured = getattr(res, "rtt_measured", None)
    if rtt_est is not None and np.any(np.isfinite(rtt_est)):
        e_mean, e_max = rtt_errors(rtt_est, rtt_true, measured, float(design["ts"]))
    else:
        e_mean = e_max = math.nan
    dref = _arr(res, "duty_ref", n)
    dd = np.abs(duty - dref) if dref is not None else np.array([])
    dd = dd[np.isfinite(dd)]
    finite_rtt = rtt_true[np.isfinite(rtt_true)]
    return ScenarioMetrics(
        iae=pm.iae,
        ise=pm.ise,
        overshoot_percent=pm.overshoot_pct_max,
        settling_time_s=pm.settling_time_max,
        steady_state_error=pm.steady_state_error_max_abs,
        control_effort=pm.control_effort,
        rtt_error_mean_ms=e_mean,
        rtt_error_max_ms=e_max,
        iae_bound=bound,
        iae_ratio=pm.iae / bound if bound > 0 else math.nan,
        rtt_true_min_ms=float(finite_rtt.min() * 1e3) if finite_rtt.size else math.nan,
        rtt_true_max_ms=float(finite_rtt.max() * 1e3) if finite_rtt.size else math.nan,
        iae_measured=iae_meas,
        duty_ref_max_diff=float(dd.max()) if dd.size else math.nan,
    )
