# SPDX-License-Identifier: MIT
"""wncs_smith -- classical and adaptive digital Smith predictor (thesis fig. 4.17/4.24, eq. 4.13, 4.17-4.20),
bit-exact with firmware/wncs_smith.c.

  yhat[k]   = Ghat(z) applied to the duty actually sent
  yhat_d[k] = G_d(z) applied to yhat
  y_fb[k]   = sat(y_meas[k] + yhat[k] - yhat_d[k])

Delay realisations: EXACT (ring of past yhat, linear interpolation with a Q(W-2) weight),
PADE / DFR (2nd-order Tustin all-pass whose {c1, c2} come from the generated table, indexed by
round(tau / step); entry 0 is a bypass). Per sample: ``y_fb = s.feedback(y)``;
``duty = pi.step(r, y_fb)``; send; ``s.sent(duty)``.
"""

import wncs_fixed
from wncs_df1 import DF1
from wncs_fixed import shl_sat, sig_from_acc, sig_sat

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401
from wncs_variants import SMITH_DFR, SMITH_EXACT, SMITH_PADE, SMITH_RING


__all__ = ["EXACT", "PADE", "DFR", "RING", "Smith"]

EXACT = SMITH_EXACT
PADE = SMITH_PADE
DFR = SMITH_DFR
RING = SMITH_RING


class Smith:
    """The predictor (wncs_smith_t).

    Parameters
    ----------
    kind : int
        EXACT, PADE or DFR.
    sig_frac : int
    plant_b, plant_a : sequence of int
        Ghat's b_0 (= 0) .. b_n and a_1 .. a_n with plant_frac fractional bits.
    ts_ms : int
    table : sequence of int or None
        {c1, c2} per entry (pade/dfr), table_frac fractional bits, entries tau = 0, step, 2 step ...
    tau_ms : int
        Initial (classical: the fixed) delay.
    """

    def __init__(self, kind, sig_frac, plant_b, plant_a, plant_frac, ts_ms, table, table_step_ms, table_frac,
                 tau_ms):
        n = len(plant_a)
        if kind > DFR or ts_ms == 0 or n == 0 or plant_b[0] != 0:
            raise ValueError("wncs_smith: bad configuration")
        b = [plant_b[i + 1] for i in range(n)] + [0]
        self.plant = DF1(n, b, plant_a, plant_frac)
        self.kind = kind
        self.sig_frac = sig_frac
        self.ts_ms = ts_ms
        self.table = table
        if kind != EXACT:
            if not table or table_step_ms == 0:
                raise ValueError("wncs_smith: the pade/dfr delay needs its table")
            self.table_len = len(table) // 2
        else:
            self.table_len = 0
        self.table_step_ms = table_step_ms
        self.delay = DF1(2, [0, 0, 0], [0, 0], 0 if kind == EXACT else table_frac)
        self._b3 = [0, 0, 1 << (0 if kind == EXACT else table_frac)]
        self._a2 = [0, 0]
        self.interp_frac = wncs_fixed.WORD_BITS - 2
        self.one = 1 << self.interp_frac
        self.ring = [0] * RING
        self.entry = 0xFFFF
        self.w_frac = 0
        self.n_int = 0
        self.reset()
        self.tau_ms = 0xFFFF
        self.set_tau(tau_ms)

    def reset(self):
        """Zero Ghat and G_d histories, the ring and the last duty (delay setting kept)."""
        self.plant.reset()
        self.delay.reset()
        for i in range(RING):
            self.ring[i] = 0
        self.head = 0
        self.u_prev = 0
        self.yhat = 0
        self.yhat_d = 0

    def _load_entry(self, e):
        c1 = self.table[2 * e]
        c2 = self.table[2 * e + 1]
        b = self._b3
        a = self._a2
        a[0] = c1
        a[1] = c2
        b[0] = c2
        b[1] = c1
        self.delay.set_coeffs(b, a)

    @micropython.native
    def set_tau(self, tau_ms):
        """The delay tau_m in ms (eq. 4.13/4.19/4.20); nothing to do if unchanged."""
        if tau_ms == self.tau_ms:
            return
        self.tau_ms = tau_ms
        if self.kind == EXACT:
            tmax = (RING - 1) * self.ts_ms - 1
            if tau_ms > tmax:
                tau_ms = tmax
            self.n_int = tau_ms // self.ts_ms
            rem = tau_ms % self.ts_ms
            self.w_frac = ((rem << self.interp_frac) + self.ts_ms // 2) // self.ts_ms
            return
        e = (tau_ms + self.table_step_ms // 2) // self.table_step_ms
        if e >= self.table_len:
            e = self.table_len - 1
        if e != self.entry:
            self.entry = e
            if e != 0:
                self._load_entry(e)

    @micropython.native
    def feedback(self, y_meas):
        """Advance Ghat with the duty sent at k-1, delay it, return y_fb[k] (fig. 4.17)."""
        yh = self.plant.step(self.u_prev)
        self.head = (self.head + 1) & (RING - 1)
        ring = self.ring
        ring[self.head] = yh
        if self.kind == EXACT:
            y0 = ring[(self.head - self.n_int) & (RING - 1)]
            y1 = ring[(self.head - self.n_int - 1) & (RING - 1)]
            yd = sig_from_acc((self.one - self.w_frac) * y0 + self.w_frac * y1, self.interp_frac)
        elif self.entry == 0:
            yd = yh
            self.delay.push(yh, yd)
        else:
            yd = self.delay.step(yh)
        self.yhat = yh
        self.yhat_d = yd
        return sig_sat(y_meas + yh - yd)

    @micropython.native
    def sent(self, duty):
        """Record the duty sent at sample k (board counts); it drives Ghat at k+1."""
        self.u_prev = sig_sat(shl_sat(duty, self.sig_frac))
