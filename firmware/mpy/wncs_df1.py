# SPDX-License-Identifier: MIT
"""wncs_df1 -- Direct-Form-I difference equation (thesis eq. 4.21-4.26), bit-exact with firmware/wncs_df1.c.

  y[k] = sum_{i=0..n} b_i x[k-i] - sum_{i=1..n} a_i y[k-i]      (a_0 = 1)

every product exact, every sum saturating in the accumulator, in the C order (b_0 x[k], b_1 x[k-1] ...
b_n x[k-n], then - a_1 y[k-1] ... - a_n y[k-n]), stored once with a rounding shift by coef_frac.
The history lives in preallocated arrays: ``step`` allocates nothing. On the 16-bit profile (the
MicroPython boards) the step runs in machine words (``@micropython.viper``, see wncs_fixed): its
int32 partial sums never become heap ints on a 31-bit small-int VM.
"""

from array import array

import wncs_fixed
from wncs_fixed import acc_add, acc_sub, ptr16, sat_add, sig_from_acc, uint  # noqa: F401 (viper's casts)

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401


__all__ = ["DF1", "step_w16"]


class DF1:
    """One filter (wncs_df1_t): order n, b_0..b_n, a_1..a_n with coef_frac fractional bits."""

    def __init__(self, order, b, a, coef_frac):
        self.order = order
        self.coef_frac = coef_frac
        if wncs_fixed.WORD_BITS == 16:  # int16 words in one array, the step in machine words
            # w = b_0..b_n, a_1..a_n, x[k-1]..x[k-n], y[k-1]..y[k-n]; b, a, x, y are views of it
            self.w = array("h", [0] * (4 * order + 1))
            m = memoryview(self.w)
            self.b = m[0:order + 1]
            self.a = m[order + 1:2 * order + 1]
            self.x = m[2 * order + 1:3 * order + 1]
            self.y = m[3 * order + 1:4 * order + 1]
            self.cfg = order | (coef_frac << 8)   # step_w16's second argument
            self.step = self.step16
        else:   # 32-bit words: exact Python ints (CPython, the Due's reference)
            self.b = [0] * (order + 1)
            self.a = [0] * order
            self.x = [0] * order
            self.y = [0] * order
            self.step = self.step32
        self.set_coeffs(b, a)

    def set_coeffs(self, b, a):
        """Replace the coefficients, keeping the history (the adaptive predictor's switch, thesis 4.8.2)."""
        for i in range(self.order + 1):
            self.b[i] = b[i]
        for i in range(self.order):
            self.a[i] = a[i]

    @micropython.native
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

    @micropython.viper
    def step16(self, x: int) -> int:
        """One sample of eq. 4.26 on the 16-bit profile (``step_w16`` of this filter's words)."""
        return int(step_w16(self.w, self.cfg, x))

    @micropython.native
    def step32(self, x):
        """One sample of eq. 4.26 in exact integers (32-bit words); returns y[k] and shifts x[k], y[k] into the history."""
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


@micropython.viper
def step_w16(w, cfg: int, x: int) -> int:
    """One sample of eq. 4.26 on the 16-bit profile (int16 words, int32 accumulator, as wncs_df1_step_k
    with W = 16) of the filter whose words are the array('h') ``w`` (b_0..b_n, a_1..a_n, x[k-1]..x[k-n],
    y[k-1]..y[k-n]) and ``cfg`` = n | coef_frac << 8: returns y[k] and shifts x[k], y[k] into the history.
    A module function, so that a caller in machine words (the Smith predictor) steps its filters without
    a method lookup."""
    n = cfg & 0xFF
    frac = cfg >> 8
    b = ptr16(w)
    a = n + 1       # a_1 .. a_n at w[a] ..
    hx = a + n      # x[k-1] .. at w[hx] ..
    hy = hx + n     # y[k-1] .. at w[hy] ..
    one = 1
    amax = (one << 31) - 1   # INT32_MAX, made at run time: a literal past 2^30 is an object
    amin = 0 - amax - 1
    sat = 0
    acc = ((b[0] ^ 0x8000) - 0x8000) * x
    i = 0
    while i < n:   # + b_{i+1} x[k-1-i], saturating (wncs_acc_add)
        t = ((b[i + 1] ^ 0x8000) - 0x8000) * ((b[hx + i] ^ 0x8000) - 0x8000)
        if t > 0 and acc > amax - t:
            acc = amax
            sat += 1
        elif t < 0 and acc < amin - t:
            acc = amin
            sat += 1
        else:
            acc = acc + t
        i += 1
    i = 0
    while i < n:   # - a_{i+1} y[k-1-i], saturating (wncs_acc_sub)
        t = ((b[a + i] ^ 0x8000) - 0x8000) * ((b[hy + i] ^ 0x8000) - 0x8000)
        if t < 0 and acc > amax + t:
            acc = amax
            sat += 1
        elif t > 0 and acc < amin + t:
            acc = amin
            sat += 1
        else:
            acc = acc - t
        i += 1
    y = acc   # wncs_sig_from_acc: round half away from zero on |acc| (unsigned), then saturate
    if frac > 0:
        half = uint(1) << uint(frac - 1)
        if acc >= 0:
            y = int((uint(acc) + half) >> uint(frac))
        else:
            y = 0 - int((uint(0) - uint(acc) + half) >> uint(frac))
    if y > 32767:
        y = 32767
        sat += 1
    elif y < -32768:
        y = -32768
        sat += 1
    i = n - 1
    while i > 0:
        b[hx + i] = b[hx + i - 1]
        b[hy + i] = b[hy + i - 1]
        i -= 1
    if n > 0:
        b[hx] = x
        b[hy] = y
    if sat:
        sat_add(sat)
    return y
