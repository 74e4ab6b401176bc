"""The loop the firmware closes, and the figures a design reports for it.

The thesis (2.6.3, chapter 5) analyses the PI on the ZOH model of the plant
with a perfect speed sensor. The loop a node closes is not that one:

* the node computes the speed from the whole encoder counts of one period, so
  the feedback is the *mean* speed over the period before each tick
  (:func:`wncs.design.discretize.c2d` with ``sensor="average"``:
  ``(1 - z^-1)/Ts`` times the ZOH model of ``G(s) e^{-s theta}/s``, one order
  more than the thesis's model, and a half-sample more lag);
* the counts are whole numbers: the measurement moves in steps of one count
  per period, ``1 / (slots Ts)`` rps;
* the duty is a whole PWM count, limited to the actuator's range, and the PI
  runs its anti-windup rule (:class:`wncs.design.pi.PIController`).

:func:`true_loop` gives the margins of that loop (linear part) and the step of
the whole nonlinear loop, simulated sample by sample on the exact sampled
motor: its angle (``G(s)/s``, ZOH, the dead time) gives the counts, its speed at
the ticks the response. :func:`worst_case` repeats them over the corners of
the identified parameters' 95 % intervals (``plant.json`` ``uncertainty``).
The emulator running the generated firmware reproduces these figures
(tests/sim/test_true_loop.py).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass

import control
import numpy as np

from wncs.design.discretize import c2d
from wncs.design.metrics import loop_verdict, step_metrics
from wncs.design.pi import PIController, PIGains, loop_margins
from wncs.design.stability import sampled_delay_margin
from wncs.errors import WncsError

__all__ = ["SENSOR", "TrueLoop", "sensed_plant", "encoder_step", "true_loop", "perturbed_plants", "worst_case",
           "settle_band", "MIN_GAIN_MARGIN", "MIN_PHASE_MARGIN_DEG", "margin_warnings"]

#: What an encoder node's speed sample is (:data:`wncs.design.stability.SENSORS`): the mean over the period.
SENSOR = "average"
#: Below these the design warns: the true loop is close to instability.
MIN_GAIN_MARGIN = 2.0
MIN_PHASE_MARGIN_DEG = 30.0
#: The settling band, a fraction of the step (MATLAB ``stepinfo``), never narrower than one count per period.
SETTLE_FRACTION = 0.02


def sensed_plant(num, den, ts: float, input_delay: float = 0.0):
    """The sampled plant as the node measures it: duty held over each period -> mean speed over the period.

    :func:`wncs.design.discretize.c2d` with ``sensor="average"``. Order ``n + 1`` (+ the delay samples).
    """
    return c2d(num, den, ts, input_delay=input_delay, sensor=SENSOR)


def settle_band(step_rps: float, slots: int, ts: float) -> float:
    """The settling band (rps): :data:`SETTLE_FRACTION` of the step, at least one count per period."""
    return max(SETTLE_FRACTION * abs(step_rps), 1.0 / (slots * ts))


@dataclass(frozen=True)
class TrueLoop:
    """Figures of the loop the firmware closes (module docstring).

    Attributes
    ----------
    phase_margin_deg, gain_margin, crossover_rad_s : float or None
        Of ``C(z)`` with the sensed plant; None where a figure does not exist.
    delay_margin_s : float or None
        Loop delay beyond the plant's dead time at which the PI loop without a predictor loses
        stability (:func:`wncs.design.stability.sampled_delay_margin` with the averaging sensor).
    step_rps : float
        The step simulated (from rest).
    overshoot_percent, rise_time_s, settling_time_s : float or None
        Of the motor's speed at the ticks; the settling time is None when the run does not settle.
    settle_band_rps : float
    settled, limit_cycle : bool
        :func:`wncs.design.metrics.loop_verdict` of the step.
    """

    phase_margin_deg: float | None
    gain_margin: float | None
    crossover_rad_s: float | None
    delay_margin_s: float | None
    step_rps: float
    overshoot_percent: float | None
    rise_time_s: float | None
    settling_time_s: float | None
    settle_band_rps: float
    settled: bool
    limit_cycle: bool

    def to_dict(self) -> dict:
        return asdict(self)


def _finite(v):
    return float(v) if v is not None and math.isfinite(float(v)) else None


def _df1(num, den):
    """A direct-form-I filter of a causal ``G(z^-1)`` as a closure ``step(v) -> y``: ``y[k]`` from inputs
    up to ``k - 1`` (``num[0] = 0``), at rest."""
    b, a = np.asarray(num, float), np.asarray(den, float)
    n = len(a) - 1
    if b[0] != 0:
        raise WncsError("the sampled plant has a direct feedthrough; a sampled loop measures before it acts")
    vs, ys = [0.0] * n, [0.0] * n

    def out():
        return float(sum(b[i + 1] * vs[i] - a[i + 1] * ys[i] for i in range(n)))

    def push(v, y):
        vs.insert(0, v)
        vs.pop()
        ys.insert(0, y)
        ys.pop()

    return out, push


def encoder_step(num, den, input_delay: float, ts: float, slots: int, controller, r: float, n: int):
    """The nonlinear loop of the node, sample by sample: ``(t, speed, measured, duty)`` arrays.

    At tick ``k`` the counts of the period before it are ``floor(slots p[k]) - floor(slots p[k-1])``
    (``p`` the exact sampled angle in revolutions, as the motor model's encoder counts whole slots),
    the node's speed ``counts / (slots Ts)``; ``controller.step(r, speed)`` gives the duty held until
    ``k + 1``. ``speed`` is the motor's speed at the tick (the exact ZOH model with the dead time).
    """
    pos = c2d(num, np.polymul(den, [1.0, 0.0]), ts, input_delay=input_delay)
    spd = c2d(num, den, ts, input_delay=input_delay)
    pos_out, pos_push = _df1(pos.num, pos.den)
    spd_out, spd_push = _df1(spd.num, spd.den)
    controller.reset()
    t = np.arange(n) * ts
    speed, meas, duty = np.zeros(n), np.zeros(n), np.zeros(n)
    prev = 0
    for k in range(n):
        p, w = pos_out(), spd_out()
        c = math.floor(slots * p + 1e-9)
        meas[k] = (c - prev) / (slots * ts)
        prev = c
        speed[k] = w
        _, duty[k] = controller.step(r, meas[k])
        pos_push(duty[k], p)
        spd_push(duty[k], w)
    return t, speed, meas, duty


def true_loop(num, den, input_delay: float, gains: PIGains, u_min: float, u_max: float, anti_windup: str,
              slots: int, step_rps: float, duration_s: float, integral_threshold: float | None = None,
              backcalc_gain: float = 1.0) -> TrueLoop:
    """The margins and the step of the loop the firmware closes (module docstring).

    Parameters
    ----------
    num, den : sequence of float
        Continuous plant (PWM counts -> rps) without its dead time.
    input_delay : float
        Its dead time, s.
    gains : PIGains
    u_min, u_max, anti_windup, integral_threshold, backcalc_gain
        The controller's limits and anti-windup (:class:`wncs.design.pi.PIController`).
    slots : int
        Encoder counts per revolution.
    step_rps : float
        The setpoint step, from rest.
    duration_s : float
        How long the step is simulated.
    """
    ts = gains.ts
    gm = sensed_plant(num, den, ts, input_delay)
    m = loop_margins(gains.tf() * gm.as_control())
    dm = sampled_delay_margin(control.tf(list(num), list(den)), gains.tf(), ts, dead_time=input_delay,
                              xtol=1e-6, sensor=SENSOR)
    ctrl = PIController(gains, u_min, u_max, anti_windup=anti_windup, integral_threshold=integral_threshold,
                        backcalc_gain=backcalc_gain)
    n = max(int(math.ceil(duration_s / ts)), 10)
    t, speed, _, _ = encoder_step(num, den, input_delay, ts, slots, ctrl, step_rps, n)
    # an encoder too coarse for the step (one count per period above half of it: the design warns)
    # still gets figures, with the band capped at half the step
    band = min(settle_band(step_rps, slots, ts), 0.5 * abs(step_rps))
    sm = step_metrics(t, speed, step_rps, settle_band=band / abs(step_rps))
    v = loop_verdict(t, speed, np.full(n, step_rps), settle_band=SETTLE_FRACTION, quantum=band)
    settling = _finite(sm.settling_time) if v["settled"] else None
    return TrueLoop(_finite(m.phase_margin_deg), _finite(m.gain_margin), _finite(m.crossover_rad_s), _finite(dm),
                    float(step_rps), _finite(sm.overshoot_pct), _finite(sm.rise_time), settling, band,
                    bool(v["settled"]), bool(v["limit_cycle"]))


def perturbed_plants(num, den, input_delay: float, uncertainty: dict | None):
    """The plants at the corners of the 95 % intervals of ``uncertainty`` (``plant.json``): ``[(num, den, delay)]``.

    The gain scales the numerator (``ci95`` relative to ``value``, so the file's output unit does not
    matter); a first-order plant's time constant moves its pole with the DC gain kept; the dead time
    takes its interval's ends. Empty without an uncertainty.
    """
    if not uncertainty:
        return []
    num, den = np.asarray(num, float), np.asarray(den, float)
    axes = []
    g = uncertainty.get("gain")
    axes.append([hi / g["value"] for hi in g["ci95"]] if g else [1.0])
    tc = uncertainty.get("time_constant") if len(den) == 2 else None
    axes.append(list(tc["ci95"]) if tc else [None])
    d = uncertainty.get("input_delay")
    axes.append(list(d["ci95"]) if d else [input_delay])
    out = []
    for kg, tau, theta in itertools.product(*axes):
        n_, d_ = num * kg, den
        if tau is not None:
            k_dc = n_[-1] / den[-1]
            d_ = np.array([1.0, 1.0 / tau])
            n_ = np.array([k_dc / tau])
        out.append(([float(x) for x in n_], [float(x) for x in d_], float(max(theta, 0.0))))
    return out


def worst_case(loops) -> dict | None:
    """The worst of several :class:`TrueLoop`: smallest margins, largest overshoot and settling time.

    A loop that does not settle makes the settling time None and ``settled`` False.
    """
    loops = list(loops)
    if not loops:
        return None

    def lo(key):
        vals = [getattr(x, key) for x in loops]
        return None if any(v is None for v in vals) else min(vals)

    def hi(key):
        vals = [getattr(x, key) for x in loops]
        return None if any(v is None for v in vals) else max(vals)

    return {"phase_margin_deg": lo("phase_margin_deg"), "gain_margin": lo("gain_margin"),
            "delay_margin_s": lo("delay_margin_s"), "overshoot_percent": hi("overshoot_percent"),
            "settling_time_s": hi("settling_time_s"), "settled": all(x.settled for x in loops),
            "limit_cycle": any(x.limit_cycle for x in loops), "plants": len(loops)}


def margin_warnings(figures: dict, what: str) -> list[str]:
    """One line each where ``figures`` (a :class:`TrueLoop` dict or :func:`worst_case`) is below the
    :data:`MIN_GAIN_MARGIN` / :data:`MIN_PHASE_MARGIN_DEG` or does not settle."""
    out = []
    pm, gm = figures.get("phase_margin_deg"), figures.get("gain_margin")
    if pm is not None and pm < MIN_PHASE_MARGIN_DEG:
        out.append(f"{what}: phase margin {pm:.1f} deg is below {MIN_PHASE_MARGIN_DEG:g} deg; lower "
                   "controller.phase_margin_deg's crossover or the gains")
    if gm is not None and gm < MIN_GAIN_MARGIN:
        out.append(f"{what}: gain margin {gm:.2f} is below {MIN_GAIN_MARGIN:g}; lower the gains")
    if not figures.get("settled", True):
        out.append(f"{what}: the step does not settle within its band"
                   + (" (a limit cycle)" if figures.get("limit_cycle") else ""))
    return out
