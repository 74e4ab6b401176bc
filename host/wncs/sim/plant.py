"""The DC-motor simulator: an LTI plant, its optical encoder and the thesis experiments.

The thesis (section 2.4) identifies the motor as a continuous transfer function
from PWM counts to speed and measures speed with a 20-slot optical encoder
counted over each 20 ms sampling period (section 2.3.3). This module is the
other side of that experiment: :class:`Motor` propagates the continuous plant
exactly (zero-order hold over any step ``dt``) together with the shaft angle,
so encoder counts are the integer number of slot edges that really passed.

Units: input in PWM counts (0..``pwm_max``), speed in rps (revolutions per
second), angle in revolutions, time in s.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import scipy.linalg
import scipy.signal

from wncs.errors import WncsError

__all__ = [
    "Motor",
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

_CACHE_MAX = 4096  # distinct step sizes kept by Motor (an emulator uses a handful)


def _poly(name, p):
    try:
        a = np.atleast_1d(np.asarray(p, dtype=float))
    except (TypeError, ValueError):
        raise WncsError(f"motor {name} must be a list of numbers (descending powers of s)") from None
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise WncsError(f"motor {name} must be a non-empty list of finite numbers (descending powers of s)")
    nz = np.flatnonzero(a)
    if nz.size == 0:
        raise WncsError(f"motor {name} must not be all zeros")
    return a[nz[0]:]


def _positive(name, v, allow_zero=False):
    ok = isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or v < 0 or (v == 0 and not allow_zero):
        raise WncsError(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0 (got {v!r})")
    return float(v)


class Motor:
    """A DC motor with an optical slot encoder, simulated exactly.

    The plant is the continuous transfer function ``num/den`` from PWM counts to
    speed in rps (thesis eq. 2.23 by default in :func:`thesis_like_datasets`),
    realised in state space ``x' = A x + B u``, ``speed = C x + D u``. The state
    is augmented with the shaft angle ``theta' = speed`` (revolutions) so the
    angle is integrated exactly along with the speed. Over a step ``dt`` with
    the duty held (zero-order hold) the augmented state ``z = [x; theta]``
    advances by

    .. math:: z^+ = \\Phi z + \\Gamma u, \\qquad
              \\exp\\left(\\begin{bmatrix} A_a & B_a \\\\ 0 & 0 \\end{bmatrix} dt\\right)
              = \\begin{bmatrix} \\Phi & \\Gamma \\\\ 0 & 1 \\end{bmatrix}

    (``scipy.linalg.expm``; ``Phi`` and ``Gamma`` are cached per ``dt``), which is
    exact for any ``dt``, so two half steps equal one whole step.

    The encoder (thesis 2.3.3) has ``slots`` slots per revolution; it counts
    the slot edges that passed: :meth:`read_encoder` returns
    ``floor(accumulated slots)`` since the previous read and keeps the
    fraction, so counts over many reads add up to the true angle.

    Parameters
    ----------
    num, den : sequence of float
        Continuous transfer function, descending powers of s, PWM counts -> rps.
        Must be proper.
    ts : float
        Sampling period of the experiment the motor is used in (s); used by
        :func:`simulate_experiment` defaults only.
    slots : int
        Encoder slots per revolution (HC-020K disc: 20).
    pwm_max : int
        Largest duty (8-bit PWM: 255). Duties are clamped to ``[0, pwm_max]``.
    noise_std : float
        Standard deviation of the encoder edge position error, in slot pitches
        (0: ideal encoder). Each read sees the angle ``theta*slots + e`` with
        ``e ~ N(0, noise_std^2)`` drawn afresh, so an edge near a sampling
        instant may be counted in the neighbouring period: counts jitter by
        +-1 without drifting (the error does not accumulate).
    deadzone : float
        Static-friction dead zone in PWM counts: a duty below it acts as 0.
    seed : int, optional
        Seed of the noise generator (``numpy.random.default_rng``).
    """

    def __init__(self, num, den, ts=0.02, slots=20, pwm_max=255, noise_std=0.0, deadzone=0.0, seed=None):
        num = _poly("numerator", num)
        den = _poly("denominator", den)
        if num.size > den.size:
            raise WncsError("motor transfer function is improper (numerator degree > denominator degree); "
                            "give a proper num/den")
        self.ts = _positive("ts", ts)
        if isinstance(slots, bool) or not isinstance(slots, (int, np.integer)) or slots < 1:
            raise WncsError(f"slots must be an integer >= 1 (got {slots!r})")
        self.slots = int(slots)
        if isinstance(pwm_max, bool) or not isinstance(pwm_max, (int, np.integer)) or pwm_max < 1:
            raise WncsError(f"pwm_max must be an integer >= 1 (got {pwm_max!r})")
        self.pwm_max = int(pwm_max)
        self.noise_std = _positive("noise_std", noise_std, allow_zero=True)
        self.deadzone = _positive("deadzone", deadzone, allow_zero=True)
        self.num = num / den[0]
        self.den = den / den[0]
        A, B, C, D = scipy.signal.tf2ss(self.num, self.den)
        n = A.shape[0]
        self._n = n
        self._A, self._B, self._C, self._D = A, B[:, 0], C[0], float(D[0, 0]) if D.size else 0.0
        # augmented (speed state, angle) continuous system
        Aa = np.zeros((n + 1, n + 1))
        Aa[:n, :n] = A
        Aa[n, :n] = self._C
        Ba = np.zeros(n + 1)
        Ba[:n] = self._B
        Ba[n] = self._D
        M = np.zeros((n + 2, n + 2))
        M[: n + 1, : n + 1] = Aa
        M[: n + 1, n + 1] = Ba
        self._M = M
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._rng = np.random.default_rng(seed)
        self._Cl = self._C.tolist()
        self._z = [0.0] * (n + 1)
        self._u = 0.0
        self._t = 0.0

    # -- construction -------------------------------------------------------

    @classmethod
    def from_physical(cls, J, b, K, R, L, volts_per_count, **kwargs):
        """A motor from its physical constants, thesis eq. 2.20-2.22.

        ``J w' + b w = K i`` (eq. 2.20) and ``L i' + R i = V - K w`` (eq. 2.21)
        give ``w/V = K / ((J s + b)(L s + R) + K^2)`` (eq. 2.22) with ``w`` in
        rad/s (``K = K_t = K_e`` holds only in SI units). The duty drives
        ``V = volts_per_count * duty`` and the result is converted to rps
        (``/(2 pi)``), the unit of this package.

        Parameters
        ----------
        J : float
            Rotor inertia, kg m^2 (> 0).
        b : float
            Viscous friction, N m s/rad (>= 0).
        K : float
            Torque / back-emf constant, N m/A = V s/rad (> 0).
        R : float
            Armature resistance, ohm (> 0).
        L : float
            Armature inductance, H (>= 0; 0 gives the first-order model).
        volts_per_count : float
            Armature volts per PWM count (e.g. 12/255).
        **kwargs
            Passed to :class:`Motor` (``ts``, ``slots``, ``noise_std``, ...).
        """
        J = _positive("J", J)
        b = _positive("b", b, allow_zero=True)
        K = _positive("K", K)
        R = _positive("R", R)
        L = _positive("L", L, allow_zero=True)
        vpc = _positive("volts_per_count", volts_per_count)
        den = np.polyadd(np.polymul([J, b], [L, R]), [K * K])
        num = [K * vpc / (2.0 * math.pi)]
        return cls(num, den, **kwargs)

    # -- state --------------------------------------------------------------

    def _matrices(self, dt):
        m = self._cache.get(dt)
        if m is None:
            E = scipy.linalg.expm(self._M * dt)
            n1 = self._n + 1
            # plain-float tuples: for these 2..4-state systems Python arithmetic is
            # cheaper than numpy's per-call overhead
            m = (tuple(tuple(r) for r in E[:n1, :n1].tolist()), tuple(E[:n1, n1].tolist()))
            if len(self._cache) >= _CACHE_MAX:
                self._cache.clear()
            self._cache[dt] = m
        return m

    def reset(self, speed=0.0):
        """Put the motor at rest at ``speed`` rps (an equilibrium), angle and encoder at 0.

        The state is the equilibrium ``x = -A^-1 B u_eq`` of the duty
        ``u_eq = speed / G(0)`` that holds that speed (for a plant without a
        finite non-zero DC gain, the least-norm state with ``C x = speed``).
        The remembered duty is set to 0.
        """
        speed = float(speed)
        if not math.isfinite(speed):
            raise WncsError(f"reset speed must be a finite number (got {speed!r})")
        x = np.zeros(self._n)
        if speed != 0.0 and self._n:
            try:
                xu = -np.linalg.solve(self._A, self._B)  # equilibrium state per unit duty
                g0 = float(self._C @ xu) + self._D
                if abs(g0) < 1e-300:
                    raise np.linalg.LinAlgError
                x = xu * (speed / g0)
            except np.linalg.LinAlgError:
                x = np.linalg.pinv(self._C[None, :])[:, 0] * speed
        self._z = [float(v) for v in x] + [0.0]
        self._u = 0.0
        self._t = 0.0

    def advance(self, duty, dt):
        """Hold ``duty`` for ``dt`` seconds (exact zero-order-hold propagation).

        Parameters
        ----------
        duty : int or float
            PWM counts; clamped to ``[0, pwm_max]`` and rounded to the nearest
            integer (halves away from zero), as a PWM register holds it. A duty
            below ``deadzone`` acts as 0 (static friction).
        dt : float
            Step in s (>= 0). Matrices are cached per distinct ``dt``.
        """
        if duty != duty:
            raise WncsError("motor duty is NaN; the controller must send a number of PWM counts")
        if dt <= 0.0:
            if dt == 0.0:
                return
            raise WncsError(f"motor step dt must be >= 0 s (got {dt!r})")
        if duty <= 0:
            u = 0.0
        else:
            if duty > self.pwm_max:
                duty = self.pwm_max
            u = float(math.floor(duty + 0.5))
            if u < self.deadzone:
                u = 0.0
        Phi, Gam = self._matrices(dt)
        z = self._z
        if self._n == 1:  # first-order plant + angle, unrolled (the common case)
            (p00, p01), (p10, p11) = Phi
            g0, g1 = Gam
            z0, z1 = z
            self._z = [p00 * z0 + p01 * z1 + g0 * u, p10 * z0 + p11 * z1 + g1 * u]
        elif self._n == 2:  # second-order plant (eq. 2.22) + angle
            (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = Phi
            g0, g1, g2 = Gam
            z0, z1, z2 = z
            self._z = [p00 * z0 + p01 * z1 + p02 * z2 + g0 * u,
                       p10 * z0 + p11 * z1 + p12 * z2 + g1 * u,
                       p20 * z0 + p21 * z1 + p22 * z2 + g2 * u]
        else:
            self._z = [sum(p * v for p, v in zip(row, z)) + g * u for row, g in zip(Phi, Gam)]
        self._u = u
        self._t += dt

    @property
    def duty(self):
        """The duty (PWM counts) acting on the motor after clamping and the dead zone."""
        return self._u

    @property
    def time(self):
        """Seconds simulated since the last :meth:`reset`."""
        return self._t

    @property
    def speed(self):
        """True shaft speed in rps, ``C x + D u``."""
        z = self._z
        s = self._D * self._u
        for c, v in zip(self._Cl, z):
            s += c * v
        return s

    @property
    def angle(self):
        """Shaft angle in revolutions not yet counted by :meth:`read_encoder`."""
        return float(self._z[self._n])

    def read_encoder(self):
        """Slot edges counted since the previous read (integer; thesis 2.3.3).

        Returns ``floor(theta * slots + e)`` where ``theta`` is the angle
        since the previous read's count and ``e`` the edge-position noise; the
        counted slots are removed from the angle and the fraction kept.
        """
        pos = self._z[self._n] * self.slots
        if self.noise_std:
            pos += self.noise_std * self._rng.standard_normal()
        n = math.floor(pos)
        if n:
            self._z[self._n] -= n / self.slots
        return int(n)

    def measured_rps(self, counts, dt):
        """Speed seen by the encoder: ``counts / slots / dt`` rps (thesis 2.3.3).

        At 20 slots and 20 ms that is 2.5 rps per count.
        """
        return counts / self.slots / dt

    def __repr__(self):
        return (f"Motor(num={self.num.tolist()}, den={self.den.tolist()}, slots={self.slots}, "
                f"pwm_max={self.pwm_max}, noise_std={self.noise_std}, deadzone={self.deadzone})")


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
    ts = _positive("ts", ts)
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
    ts = motor.ts if ts is None else _positive("ts", ts)
    duty = np.asarray(duty, dtype=float)
    if duty.ndim != 1 or duty.size == 0 or not np.all(np.isfinite(duty)):
        raise WncsError("duty must be a non-empty 1-D sequence of finite PWM counts")
    n = duty.size
    y = np.empty(n)
    applied = np.empty(n, dtype=int)
    for k in range(n):
        y[k] = motor.measured_rps(motor.read_encoder(), ts)
        motor.advance(duty[k], ts)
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
