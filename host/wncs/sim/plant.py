"""The thesis identification experiments on the simulated motor (random potentiometer, logging).

The thesis (section 2.4) identifies the motor as a continuous transfer function
from PWM counts to speed and measures speed with a 20-slot optical encoder
counted over each 20 ms sampling period (section 2.3.3). This module is the
other side of that experiment, on the one motor model :class:`wncs.sim.motor.Motor`
(exact zero-order hold over any step, the shaft angle integrated with the speed,
so encoder counts are the integer number of slot edges that really passed).

Units: input in PWM counts (0..``pwm_max``), speed in rps (revolutions per
second), angle in revolutions, time in s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from wncs.errors import WncsError
from wncs.sim.motor import Motor, positive_value

__all__ = [
    "Experiment",
    "THESIS_NUM",
    "THESIS_DEN",
    "random_potentiometer",
    "simulate_experiment",
    "thesis_like_datasets",
]

#: The thesis' identified first-order model, eq. 2.23/2.26: G(s) = 4.159 / (s + 3.888),
#: PWM counts -> rps.
THESIS_NUM = (4.159,)
THESIS_DEN = (1.0, 3.888)

class Experiment(NamedTuple):
    """A logged experiment: sample times (s), duty (PWM counts), measured speed (rps)."""

    t: np.ndarray
    duty: np.ndarray
    rps: np.ndarray


def random_potentiometer(n, ts, lo=0, hi=255, seed=0):
    """A human turning a potentiometer: the input of the thesis experiment (2.4.5).

    Piecewise-constant levels, uniform in ``[lo, hi]``, each held for a random
    0.2-2 s, joined by short linear ramps (0.04-0.3 s), sampled every ``ts``
    and rounded to integer PWM counts.

    Parameters
    ----------
    n : int
        Number of samples.
    ts : float
        Sampling period (s).
    lo, hi : int
        Range of the knob in PWM counts.
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    numpy.ndarray of int
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise WncsError(f"number of samples must be an integer >= 1 (got {n!r})")
    ts = positive_value("ts", ts)
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise WncsError(f"potentiometer range must have hi > lo (got lo={lo!r}, hi={hi!r})")
    rng = np.random.default_rng(seed)
    t_end = n * ts
    times, levels = [0.0], [rng.uniform(lo, hi)]
    t = 0.0
    while t < t_end:
        t += rng.uniform(0.2, 2.0)  # hold
        times.append(t)
        levels.append(levels[-1])
        t += rng.uniform(0.04, 0.3)  # ramp to the next level
        times.append(t)
        levels.append(rng.uniform(lo, hi))
    x = np.interp(np.arange(n) * ts, times, levels)
    return np.clip(np.floor(x + 0.5), lo, hi).astype(int)


def simulate_experiment(motor, duty, ts=None):
    """Run the logging experiment of the thesis on a simulated motor (2.3.3, 2.4.5).

    At each sample instant ``t_k = k ts`` the logger reads the encoder counts
    of the period that just ended, records ``(t_k, duty_k, rps_k)`` with
    ``rps_k = counts / slots / ts`` (2.5 rps per count at 20 slots and 20 ms)
    and then applies ``duty_k`` for the next period. ``rps_0`` is the count of
    the period before the start (0 from a reset motor).

    Parameters
    ----------
    motor : Motor
        Used from its current state (call :meth:`Motor.reset` first).
    duty : array_like
        PWM counts, one per sample.
    ts : float, optional
        Sampling period (s); default ``motor.ts``.

    Returns
    -------
    Experiment
        ``(t, duty, rps)``; ``duty`` as applied (clamped, integer).
    """
    ts = motor.ts if ts is None else positive_value("ts", ts)
    duty = np.asarray(duty, dtype=float)
    if duty.ndim != 1 or duty.size == 0 or not np.all(np.isfinite(duty)):
        raise WncsError("duty must be a non-empty 1-D sequence of finite PWM counts")
    n = duty.size
    y = np.empty(n)
    applied = np.empty(n, dtype=int)
    for k in range(n):
        y[k] = motor.measured_rps(motor.read_encoder(), ts)
        motor.hold(duty[k], ts)
        applied[k] = int(motor.duty)
    return Experiment(np.arange(n) * ts, applied, y)


def thesis_like_datasets(seed=0, noise=True):
    """Identification and validation data like the thesis' (section 2.4.5).

    2500 identification and 998 validation samples at 20 ms from the thesis
    model G(s) = 4.159/(s + 3.888) (eq. 2.23), driven by independent random
    potentiometer inputs (:func:`random_potentiometer`), with the speed
    quantised by the 20-slot encoder counted over each period (2.5 rps per
    count). With ``noise`` the encoder edges jitter by 0.3 slot pitch (rms).

    Deliberate difference: the thesis' input is the driver voltage (0-12.5 V)
    but its model is used with PWM counts (0-255) throughout; we use PWM counts.

    Returns
    -------
    (Experiment, Experiment)
        Identification and validation experiments, each starting at rest.
    """
    out = []
    for i, n in enumerate((2500, 998)):
        motor = Motor(THESIS_NUM, THESIS_DEN, ts=0.02, slots=20, noise_std=0.3 if noise else 0.0,
                      seed=None if seed is None else seed * 2 + i + 1)
        u = random_potentiometer(n, 0.02, seed=None if seed is None else seed * 2 + i + 101)
        out.append(simulate_experiment(motor, u, 0.02))
    return out[0], out[1]
