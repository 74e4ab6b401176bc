"""The DC motor and its optical encoder: the one motor model of wncs.

The thesis (section 2.4) identifies the motor as a continuous transfer function
from PWM counts to speed and measures speed with a 20-slot optical encoder
counted over each sampling period (section 2.3.3). :class:`Motor` propagates
that plant exactly (zero-order hold over any step ``dt``) together with the
shaft angle, so encoder counts are the integer number of slot edges that
really passed. The identification experiments (:mod:`wncs.sim.plant`) and the
emulator's co-simulation (:mod:`wncs.sim.cosim`) both use it.

Units: input in PWM counts of the model (0..``pwm_max``), speed in rps
(revolutions per second), angle in revolutions, time in s.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import scipy.signal

from wncs.errors import WncsError
from wncs.registry import MODEL_FULL_SCALE

__all__ = ["Motor", "DeadTimeMotor", "positive_value"]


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


def positive_value(name, v, allow_zero=False):
    ok = isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or v < 0 or (v == 0 and not allow_zero):
        raise WncsError(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0 (got {v!r})")
    return float(v)


class Motor:
    """A DC motor with an optical slot encoder, simulated exactly in closed form.

    The plant is the continuous transfer function ``num/den`` from PWM counts
    to speed in rps (thesis eq. 2.23 by default in
    :func:`wncs.sim.plant.thesis_like_datasets`), realised in state space
    ``x' = A x + B u``, ``speed = C x + D u`` (``scipy.signal.tf2ss``), with
    the shaft angle ``theta' = speed`` (revolutions). In the modal
    coordinates ``w = V^-1 x`` of ``A = V diag(lambda) V^-1`` a step ``dt``
    with the duty held (zero-order hold) is closed form::

        w_i   <- phi_i w_i + psi_i beta_i u
        theta <- theta + sum_i gamma_i (psi_i w_i + chi_i beta_i u) + D u dt

    with ``phi = e^{lambda dt}``, ``psi = (phi - 1)/lambda``,
    ``chi = (phi - 1 - lambda dt)/lambda^2`` (series for ``|lambda dt| <
    1e-5``), ``beta = V^-1 B``, ``gamma = C V``. This equals the matrix
    exponential of the augmented system ``[[A, 0, B], [C, 0, D], [0, 0, 0]]``
    (tests/sim/test_motor.py checks it against ``scipy.linalg.expm`` and
    python-control to 1e-9), is exact for any ``dt`` -- two half steps equal
    one whole step -- and costs about a microsecond without a per-``dt``
    cache, which matters because the event times of a network co-simulation
    are arbitrary floats. Deliberate limit: a plant with (nearly) repeated
    poles has no modal form and is rejected.

    The encoder (thesis 2.3.3) has ``slots`` slots per revolution; it counts
    the slot edges that passed: :meth:`read_encoder` returns
    ``floor(accumulated slots + e)`` since the previous read and keeps the
    fraction, so counts over many reads add up to the true angle.

    The duty is a float in model PWM counts: :meth:`set_duty` clamps it to
    ``[0, pwm_max]`` and applies the dead zone but does *not* round it (the
    emulator's board layer has already quantised it; a Due's 12-bit duty is
    a fractional number of 8-bit counts); :meth:`hold` rounds it to an
    integer first, as an 8-bit PWM register holds it.

    Parameters
    ----------
    num, den : sequence of float
        Continuous transfer function, descending powers of s, PWM counts -> rps.
        Must be proper.
    ts : float
        Sampling period of the experiment the motor is used in (s); used by
        :func:`wncs.sim.plant.simulate_experiment` defaults only.
    slots : int
        Encoder slots per revolution (HC-020K disc: 20).
    pwm_max : int
        Largest duty (8-bit PWM: 255).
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

    def __init__(self, num, den, ts=0.02, slots=20, pwm_max=MODEL_FULL_SCALE, noise_std=0.0, deadzone=0.0, seed=None):
        num = _poly("numerator", num)
        den = _poly("denominator", den)
        if num.size > den.size:
            raise WncsError("motor transfer function is improper (numerator degree > denominator degree); "
                            "give a proper num/den")
        self.ts = positive_value("ts", ts)
        if isinstance(slots, bool) or not isinstance(slots, (int, np.integer)) or slots < 1:
            raise WncsError(f"slots must be an integer >= 1 (got {slots!r})")
        self.slots = int(slots)
        if isinstance(pwm_max, bool) or not isinstance(pwm_max, (int, np.integer)) or pwm_max < 1:
            raise WncsError(f"pwm_max must be an integer >= 1 (got {pwm_max!r})")
        self.pwm_max = int(pwm_max)
        self.noise_std = positive_value("noise_std", noise_std, allow_zero=True)
        self.deadzone = positive_value("deadzone", deadzone, allow_zero=True)
        self.num = num / den[0]
        self.den = den / den[0]
        A, B, C, D = scipy.signal.tf2ss(self.num, self.den)
        n = A.shape[0]
        self.order = n
        self._A, self._B, self._C = A, B[:, 0], C[0]
        self.D = float(D[0, 0]) if D.size else 0.0
        if n:
            lam, V = np.linalg.eig(A)
            if np.linalg.cond(V) > 1e8:
                raise WncsError("the motor model has (nearly) repeated poles, which the closed-form motor cannot "
                                "propagate; perturb a pole slightly (e.g. by 1e-6 relative)")
            Vi = np.linalg.inv(V)
            beta = Vi @ self._B
            gamma = self._C @ V
        else:
            lam = beta = gamma = Vi = np.zeros(0)
        self._Vi = Vi
        self._real = bool(np.all(np.imag(lam) == 0) and np.all(np.imag(beta * gamma) == 0))
        conv = float if self._real else complex
        pick = np.real if self._real else (lambda x: x)
        self._lam = [conv(pick(x)) for x in lam]
        self._beta = [conv(pick(x)) for x in beta]
        self._gamma = [conv(pick(x)) for x in gamma]
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros(0)
        self._ni = 0
        self.reset()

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
        J = positive_value("J", J)
        b = positive_value("b", b, allow_zero=True)
        K = positive_value("K", K)
        R = positive_value("R", R)
        L = positive_value("L", L, allow_zero=True)
        vpc = positive_value("volts_per_count", volts_per_count)
        den = np.polyadd(np.polymul([J, b], [L, R]), [K * K])
        num = [K * vpc / (2.0 * math.pi)]
        return cls(num, den, **kwargs)

    # -- state --------------------------------------------------------------

    def reset(self, speed=0.0):
        """Put the motor at rest at ``speed`` rps (an equilibrium), angle and encoder at 0, duty 0.

        The state is the equilibrium ``x = -A^-1 B u_eq`` of the duty
        ``u_eq = speed / G(0)`` that holds that speed (for a plant without a
        finite non-zero DC gain, the least-norm state with ``C x = speed``).
        """
        speed = float(speed)
        if not math.isfinite(speed):
            raise WncsError(f"reset speed must be a finite number (got {speed!r})")
        x = np.zeros(self.order)
        if speed != 0.0 and self.order:
            try:
                xu = -np.linalg.solve(self._A, self._B)  # equilibrium state per unit duty
                g0 = float(self._C @ xu) + self.D
                if abs(g0) < 1e-300:
                    raise np.linalg.LinAlgError
                x = xu * (speed / g0)
            except np.linalg.LinAlgError:
                x = np.linalg.pinv(self._C[None, :])[:, 0] * speed
        w = self._Vi @ x if self.order else np.zeros(0)
        self._w = [float(np.real(v)) if self._real else complex(v) for v in w]
        self.theta = 0.0
        self.u = 0.0
        self.time = 0.0

    def block(self) -> None:
        """A blocked rotor: speed and every state 0 now, the angle not yet counted and the duty kept."""
        self._w = [0.0 if self._real else 0j for _ in self._w]

    def duty_in(self, duty: float) -> float:
        """The input acting for a commanded duty (clamp to ``[0, pwm_max]``, dead zone; not rounded)."""
        if duty != duty:
            raise WncsError("motor duty is NaN; the controller must send a number of PWM counts")
        if duty <= 0.0:
            return 0.0
        if duty > self.pwm_max:
            duty = self.pwm_max
        return 0.0 if duty < self.deadzone else float(duty)

    def set_duty(self, duty: float) -> None:
        """Hold ``duty`` (model PWM counts, see :meth:`duty_in`) from now on."""
        self.u = self.duty_in(duty)

    def advance(self, dt: float) -> None:
        """Propagate ``dt`` seconds (>= 0) with the duty held (exact zero-order hold)."""
        if dt <= 0.0:
            if dt == 0.0:
                return
            raise WncsError(f"motor step dt must be >= 0 s (got {dt!r})")
        u = self.u
        w = self._w
        th = self.theta + self.D * u * dt
        ex = math.exp if self._real else cmath.exp
        acc = 0.0
        for i, lam in enumerate(self._lam):
            x = lam * dt
            phi = ex(x)
            if abs(x) > 1e-5:
                psi = (phi - 1.0) / lam
                chi = (phi - 1.0 - x) / (lam * lam)
            else:  # series: no cancellation for tiny steps
                psi = dt * (1.0 + x / 2.0 + x * x / 6.0)
                chi = dt * dt * (0.5 + x / 6.0 + x * x / 24.0)
            bu = self._beta[i] * u
            wi = w[i]
            acc += self._gamma[i] * (psi * wi + chi * bu)
            w[i] = phi * wi + psi * bu
        th += acc if self._real else acc.real
        self.theta = th
        self.time += dt

    def hold(self, duty, dt: float) -> None:
        """Hold an integer PWM duty for ``dt`` s: ``duty`` rounded (halves up), clamped, dead zone, then advanced.

        The thesis's logging experiment (2.4.5) writes an 8-bit PWM register,
        which holds whole counts.
        """
        if duty != duty:
            raise WncsError("motor duty is NaN; the controller must send a number of PWM counts")
        if dt < 0.0:
            raise WncsError(f"motor step dt must be >= 0 s (got {dt!r})")
        self.set_duty(float(math.floor(duty + 0.5)) if duty > 0 else 0.0)
        self.advance(dt)

    @property
    def duty(self) -> float:
        """The duty (PWM counts) acting on the motor after clamping and the dead zone."""
        return self.u

    @property
    def speed(self) -> float:
        """True shaft speed in rps, ``C x + D u``."""
        s = self.D * self.u
        for g, wi in zip(self._gamma, self._w):
            s += g * wi
        return s if self._real else float(s.real)

    @property
    def angle(self) -> float:
        """Shaft angle in revolutions not yet counted by :meth:`read_encoder`."""
        return self.theta

    def read_encoder(self) -> int:
        """Slot edges counted since the previous read (integer; thesis 2.3.3).

        Returns ``floor(theta * slots + e)`` where ``theta`` is the angle
        since the previous read's count and ``e`` the edge-position noise
        (drawn in blocks of 4096: the same sequence as one draw per read); the
        counted slots are removed from the angle and the fraction kept.
        """
        pos = self.theta * self.slots
        if self.noise_std:
            if self._ni >= self._noise.size:
                self._noise = self._rng.standard_normal(4096)
                self._ni = 0
            pos += self.noise_std * float(self._noise[self._ni])
            self._ni += 1
        n = math.floor(pos)
        if n:
            self.theta -= n / self.slots
        return int(n)

    def measured_rps(self, counts, dt):
        """Speed seen by the encoder: ``counts / slots / dt`` rps (thesis 2.3.3).

        At 20 slots and 20 ms that is 2.5 rps per count.
        """
        return counts / self.slots / dt

    def __repr__(self):
        return (f"Motor(num={self.num.tolist()}, den={self.den.tolist()}, slots={self.slots}, "
                f"pwm_max={self.pwm_max}, noise_std={self.noise_std}, deadzone={self.deadzone})")


class DeadTimeMotor:
    """A motor whose duty acts ``dead_time`` seconds after it is set (the plant's ``input_delay``).

    Wraps a :class:`Motor`: :meth:`set_duty` queues the change, :meth:`advance` splits the step
    at every queued change that falls inside it (so the zero-order-hold propagation stays exact),
    everything else (``speed``, ``read_encoder``, ...) is the wrapped motor's.
    """

    def __init__(self, motor: Motor, dead_time: float):
        self._m = motor
        self.dead_time = positive_value("plant dead time", dead_time, allow_zero=True)
        self._queue: list = []
        self._t = 0.0

    def set_duty(self, duty: float) -> None:
        """The duty the motor will see ``dead_time`` from now."""
        self._queue.append((self._t + self.dead_time, duty))

    def advance(self, dt: float) -> None:
        """Propagate ``dt`` seconds (>= 0), applying each queued duty at its time."""
        if dt < 0.0:
            raise WncsError(f"motor step dt must be >= 0 s (got {dt!r})")
        end = self._t + dt
        q = self._queue
        while q and q[0][0] <= end:
            tc, duty = q.pop(0)
            if tc > self._t:
                self._m.advance(tc - self._t)
                self._t = tc
            self._m.set_duty(duty)
        if end > self._t:
            self._m.advance(end - self._t)
        self._t = end

    def __getattr__(self, name):
        return getattr(self._m, name)
