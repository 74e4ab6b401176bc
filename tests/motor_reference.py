"""An independent reference for :class:`wncs.sim.motor.Motor`: the textbook state-space ZOH.

``scipy.signal.tf2ss`` of the plant, the shaft angle appended as an integrator of the output, and
the zero-order hold over each step from ``scipy.linalg.expm`` of the augmented matrix
``[[A, 0, B], [C, 0, D], [0, 0, 0]] dt`` (no cache: one expm per step). Used by
``tests/sim/test_motor.py`` (equality to 1e-9) and ``bench/bench_motor.py`` (the speed ratio).
"""

import numpy as np
import scipy.linalg
import scipy.signal

__all__ = ["ExpmMotor"]


class ExpmMotor:
    """State-space reference: z = [x; theta], z+ = Phi z + Gamma u per step (expm, no cache)."""

    def __init__(self, num, den):
        A, B, C, D = scipy.signal.tf2ss(num, den)
        n = A.shape[0]
        M = np.zeros((n + 2, n + 2))
        M[:n, :n] = A
        M[n, :n] = C[0]
        M[:n, n + 1] = B[:, 0]
        M[n, n + 1] = D[0, 0] if D.size else 0.0
        self.M, self.n, self.C, self.D = M, n, C[0], float(D[0, 0]) if D.size else 0.0
        self.z = np.zeros(n + 1)
        self.u = 0.0

    def step(self, u, dt):
        E = scipy.linalg.expm(self.M * dt)
        self.z = E[: self.n + 1, : self.n + 1] @ self.z + E[: self.n + 1, self.n + 1] * u
        self.u = u

    @property
    def speed(self):
        return float(self.C @ self.z[: self.n] + self.D * self.u)
