# SPDX-License-Identifier: MIT
"""wncs_df1 -- Direct-Form-I difference equation (thesis eq. 4.21-4.26), bit-exact with firmware/wncs_df1.c.

  y[k] = sum_{i=0..n} b_i x[k-i] - sum_{i=1..n} a_i y[k-i]      (a_0 = 1)

every product exact, every sum saturating in the accumulator, in the C order (b_0 x[k], b_1 x[k-1] ...
b_n x[k-n], then - a_1 y[k-1] ... - a_n y[k-n]), stored once with a rounding shift by coef_frac.
The history lives in preallocated lists: ``step`` allocates nothing.
"""

from wncs_fixed import acc_add, acc_sub, sig_from_acc

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401


__all__ = ["DF1"]


class DF1:
    """One filter (wncs_df1_t): order n, b_0..b_n, a_1..a_n with coef_frac fractional bits."""

    def __init__(self, order, b, a, coef_frac):
        self.order = order
        self.coef_frac = coef_frac
        self.b = [0] * (order + 1)
        self.a = [0] * order
        self.x = [0] * order
        self.y = [0] * order
        self.set_coeffs(b, a)

    def set_coeffs(self, b, a):
        """Replace the coefficients, keeping the history (the adaptive predictor's switch, thesis 4.8.2)."""
        for i in range(self.order + 1):
            self.b[i] = b[i]
        for i in range(self.order):
            self.a[i] = a[i]

    def reset(self):
        """Zero history (coefficients kept)."""
        for i in range(self.order):
            self.x[i] = 0
            self.y[i] = 0

    @micropython.native
    def push(self, x, y):
        """Shift (x, y) into the history without evaluating (a bypassed block stays consistent)."""
        n = self.order
        if n == 0:
            return
        hx = self.x
        hy = self.y
        i = n - 1
        while i > 0:
            hx[i] = hx[i - 1]
            hy[i] = hy[i - 1]
            i -= 1
        hx[0] = x
        hy[0] = y

    @micropython.native
    def step(self, x):
        """One sample of eq. 4.26; returns y[k] and shifts x[k], y[k] into the history."""
        b = self.b
        a = self.a
        hx = self.x
        hy = self.y
        acc = b[0] * x
        for i in range(self.order):
            acc = acc_add(acc, b[i + 1] * hx[i])
        for i in range(self.order):
            acc = acc_sub(acc, a[i] * hy[i])
        y = sig_from_acc(acc, self.coef_frac)
        self.push(x, y)
        return y
