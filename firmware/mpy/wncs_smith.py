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

from array import array

import wncs_fixed
from wncs_df1 import DF1, step_w16
from wncs_fixed import ptr16, ptr32, sat_add, shl_sat, sig_from_acc, sig_sat  # noqa: F401 (viper's casts)

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401
from wncs_variants import SMITH_DFR, SMITH_EXACT, SMITH_PADE, SMITH_RING

try:
    from micropython import const
except ImportError:   # CPython
    def const(v):
        """Stand-in for micropython.const: the value."""
        return v


__all__ = ["EXACT", "PADE", "DFR", "RING", "Smith"]

EXACT = SMITH_EXACT
PADE = SMITH_PADE
DFR = SMITH_DFR
RING = SMITH_RING

# the predictor's signals in ``sg`` (array('h') on the 16-bit profile: viper reads them through ptr16 and
# sign-extends, as it does the ring; a ptr32 load zero-extends on a 64-bit VM)
_U_PREV = const(0)    # the duty sent at k-1, signal format
_YHAT = const(1)
_YHAT_D = const(2)
# its other words in ``st`` (array('i'), every one >= 0): state ...
_HEAD = const(0)      # the ring's newest slot
_N_INT = const(1)     # exact: whole samples of the delay
_W_FRAC = const(2)    # exact: the interpolation weight, Q(interp_frac)
_ENTRY = const(3)     # pade/dfr: the table entry in use (0: bypass; 0xFFFF: none yet)
_TAU = const(4)       # the delay set, ms (0xFFFF: none yet)
# ... and configuration
_EXACT = const(5)     # 1 for the exact delay
_SIG_FRAC = const(6)
_TS_MS = const(7)
_STEP_MS = const(8)   # the table's step, ms
_LEN = const(9)       # the table's entries
_IFRAC = const(10)    # interp_frac
_ONE = const(11)      # 1 << interp_frac
_MASK = const(12)     # RING - 1
_PLANT = const(13)    # Ghat's step_w16 configuration (order | frac << 8)
_DELAY = const(14)    # G_d's
_WORDS = const(15)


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

    State and configuration are the int32 words of ``st``, the delay ring and the table arrays, so that on
    the 16-bit profile (the MicroPython boards) ``feedback``, ``sent`` and ``set_tau`` run in machine words
    (``@micropython.viper``: no attribute lookup per field, no heap int) and step the two filters with
    ``wncs_df1.step_w16``; the 32-bit profile (CPython, the Due's reference) runs the same equations in exact
    integers. ``yhat``, ``yhat_d``, ``u_prev``, ``tau_ms`` and ``entry`` read the words.
    """

    def __init__(self, kind, sig_frac, plant_b, plant_a, plant_frac, ts_ms, table, table_step_ms, table_frac,
                 tau_ms):
        n = len(plant_a)
        if kind > DFR or ts_ms == 0 or n == 0 or plant_b[0] != 0:
            raise ValueError("wncs_smith: bad configuration")
        b = [plant_b[i + 1] for i in range(n)] + [0]
        self.plant = DF1(n, b, plant_a, plant_frac)
        self.kind = kind
        if kind != EXACT:
            if not table or len(table) < 2 or table_step_ms == 0:
                raise ValueError("wncs_smith: the pade/dfr delay needs its table")
            table_len = len(table) // 2
        else:
            table = [0, 0]
            table_len = 0
        # the coefficients in the profile's words (the 16-bit load is zero-extended: set_tau16 only stores it
        # into G_d's int16 words)
        self.table = array("h" if wncs_fixed.WORD_BITS == 16 else "i", table)
        self.delay = DF1(2, [0, 0, 1 << (0 if kind == EXACT else table_frac)], [0, 0],
                         0 if kind == EXACT else table_frac)
        interp_frac = wncs_fixed.WORD_BITS - 2
        code = "h" if wncs_fixed.WORD_BITS == 16 else "i"
        if RING < 8 or RING & (RING - 1):   # the ring's index is masked, reset16 zeroes it eight words at a time
            raise ValueError("wncs_smith: the ring (wncs_variants.SMITH_RING) must be a power of two, at least 8")
        self.ring = array(code, [0] * RING)
        self.sg = array(code, [0, 0, 0])
        st = array("i", [0] * _WORDS)
        st[_ENTRY] = 0xFFFF
        st[_EXACT] = 1 if kind == EXACT else 0
        st[_SIG_FRAC] = sig_frac
        st[_TS_MS] = ts_ms
        st[_STEP_MS] = table_step_ms
        st[_LEN] = table_len
        st[_IFRAC] = interp_frac
        st[_ONE] = 1 << interp_frac
        st[_MASK] = RING - 1
        self.st = st
        if wncs_fixed.WORD_BITS == 16:
            st[_PLANT] = self.plant.cfg
            st[_DELAY] = self.delay.cfg
            self.pw = self.plant.w
            self.dw = self.delay.w
            self.feedback = self.feedback16
            self.sent = self.sent16
            self.set_tau = self.set_tau16
            self.reset = self.reset16
        else:
            self.feedback = self.feedback32
            self.sent = self.sent32
            self.set_tau = self.set_tau32
            self.reset = self.reset32
        self.reset()
        st[_TAU] = 0xFFFF
        self.set_tau(tau_ms)

    @property
    def yhat(self):
        """Ghat's output of the last sample."""
        return self.sg[_YHAT]

    @property
    def yhat_d(self):
        """The delayed model output of the last sample."""
        return self.sg[_YHAT_D]

    @property
    def u_prev(self):
        """The duty sent at the last sample, signal format."""
        return self.sg[_U_PREV]

    @property
    def tau_ms(self):
        """The delay set, ms."""
        return self.st[_TAU]

    @property
    def entry(self):
        """The delay table's entry in use (pade/dfr)."""
        return self.st[_ENTRY]

    def reset32(self):
        """Zero Ghat and G_d histories, the ring and the last duty (delay setting kept): ``reset()`` on
        32-bit words (CPython)."""
        self.plant.reset()
        self.delay.reset()
        self.st[_HEAD] = 0
        for i in range(RING):
            self.ring[i] = 0
        for i in range(3):
            self.sg[i] = 0

    # -- 32-bit words, exact integers (CPython) -------------------------------------------------------

    def set_tau32(self, tau_ms):
        """The delay tau_m in ms (eq. 4.13/4.19/4.20); nothing to do if unchanged."""
        st = self.st
        if tau_ms == st[_TAU]:
            return
        st[_TAU] = tau_ms
        ts = st[_TS_MS]
        if st[_EXACT]:
            tmax = (RING - 1) * ts - 1
            if tau_ms > tmax:
                tau_ms = tmax
            st[_N_INT] = tau_ms // ts
            st[_W_FRAC] = (((tau_ms % ts) << st[_IFRAC]) + ts // 2) // ts
            return
        step = st[_STEP_MS]
        e = (tau_ms + step // 2) // step
        if e >= st[_LEN]:
            e = st[_LEN] - 1
        if e != st[_ENTRY]:
            st[_ENTRY] = e
            if e != 0:
                c1 = self.table[2 * e]
                c2 = self.table[2 * e + 1]
                self.delay.set_coeffs([c2, c1, self.delay.b[2]], [c1, c2])

    def feedback32(self, y_meas):
        """Advance Ghat with the duty sent at k-1, delay it, return y_fb[k] (fig. 4.17)."""
        st = self.st
        sg = self.sg
        yh = self.plant.step(sg[_U_PREV])
        if st[_EXACT]:   # the ring of past yhat feeds the exact delay only (pade/dfr keep theirs in G_d)
            head = (st[_HEAD] + 1) & (RING - 1)
            st[_HEAD] = head
            ring = self.ring
            ring[head] = yh
            w = st[_W_FRAC]
            y0 = ring[(head - st[_N_INT]) & (RING - 1)]
            y1 = ring[(head - st[_N_INT] - 1) & (RING - 1)]
            yd = sig_from_acc((st[_ONE] - w) * y0 + w * y1, st[_IFRAC])
        elif st[_ENTRY] == 0:
            yd = yh
            self.delay.push(yh, yd)
        else:
            yd = self.delay.step(yh)
        sg[_YHAT] = yh
        sg[_YHAT_D] = yd
        return sig_sat(y_meas + yh - yd)

    def sent32(self, duty):
        """Record the duty sent at sample k (board counts); it drives Ghat at k+1."""
        self.sg[_U_PREV] = sig_sat(shl_sat(duty, self.st[_SIG_FRAC]))

    # -- 16-bit profile, machine words (the MicroPython boards) ---------------------------------------

    @micropython.viper
    def set_tau16(self, tau_ms: int):
        """set_tau32 in machine words (every value below 2^31: tau and Ts in ms, rem 2^14)."""
        st = ptr32(self.st)
        if tau_ms == st[_TAU]:
            return
        st[_TAU] = tau_ms
        ts = st[_TS_MS]
        if st[_EXACT]:
            tmax = st[_MASK] * ts - 1
            if tau_ms > tmax:
                tau_ms = tmax
            n = tau_ms // ts   # tau >= 0: the remainder by a product, one division fewer (the M0+ has no divider)
            st[_N_INT] = n
            st[_W_FRAC] = (((tau_ms - n * ts) << st[_IFRAC]) + (ts >> 1)) // ts
            return
        step = st[_STEP_MS]
        e = (tau_ms + (step >> 1)) // step
        if e >= st[_LEN]:
            e = st[_LEN] - 1
        if e != st[_ENTRY]:
            st[_ENTRY] = e
            if e != 0:   # G_d's b = {c2, c1, 1.0}, a = {c1, c2} (step_w16's words of an order-2 filter)
                t = ptr16(self.table)
                c1 = t[2 * e]
                c2 = t[2 * e + 1]
                w = ptr16(self.dw)
                w[0] = c2
                w[1] = c1
                w[3] = c1
                w[4] = c2

    @micropython.viper
    def reset16(self):
        """reset32 in machine words: the histories of Ghat and G_d (the last 2n words of their step_w16
        arrays), the ring (exact delay) and the signals zeroed."""
        st = ptr32(self.st)
        st[_HEAD] = 0
        w = ptr16(self.pw)
        n = st[_PLANT] & 0xFF
        i = 2 * n + 1
        end = 4 * n
        while i <= end:
            w[i] = 0
            i += 1
        w = ptr16(self.dw)
        n = st[_DELAY] & 0xFF
        i = 2 * n + 1
        end = 4 * n
        while i <= end:
            w[i] = 0
            i += 1
        if st[_EXACT]:   # the ring is read by the exact delay only
            ring = ptr16(self.ring)
            i = 0
            end = st[_MASK]
            while i <= end:   # RING a power of two, at least 8
                ring[i] = 0
                ring[i + 1] = 0
                ring[i + 2] = 0
                ring[i + 3] = 0
                ring[i + 4] = 0
                ring[i + 5] = 0
                ring[i + 6] = 0
                ring[i + 7] = 0
                i += 8
        sg = ptr16(self.sg)
        sg[_U_PREV] = 0
        sg[_YHAT] = 0
        sg[_YHAT_D] = 0

    @micropython.viper
    def feedback16(self, y_meas: int) -> int:
        """feedback32 in machine words: the interpolation's products below 2^30 (weights summing to
        2^14, |y| <= 2^15)."""
        st = ptr32(self.st)
        sg = ptr16(self.sg)
        yh = int(step_w16(self.pw, st[_PLANT], (sg[_U_PREV] ^ 0x8000) - 0x8000))
        sat = 0
        if st[_EXACT]:   # the ring of past yhat feeds the exact delay only (pade/dfr keep theirs in G_d)
            m = st[_MASK]
            head = (st[_HEAD] + 1) & m
            st[_HEAD] = head
            ring = ptr16(self.ring)
            ring[head] = yh
            wf = st[_W_FRAC]
            k = head - st[_N_INT]
            acc = (st[_ONE] - wf) * ((ring[k & m] ^ 0x8000) - 0x8000) + wf * ((ring[(k - 1) & m] ^ 0x8000) - 0x8000)
            f = st[_IFRAC]   # wncs_sig_from_acc: round half away from zero, then saturate
            half = 1 << (f - 1)
            if acc >= 0:
                yd = (acc + half) >> f
            else:
                yd = 0 - ((half - acc) >> f)
            if yd > 32767:
                yd = 32767
                sat += 1
            elif yd < -32768:
                yd = -32768
                sat += 1
        elif st[_ENTRY] == 0:   # bypass: G_d's history shifted (x at w[5], w[6]; y at w[7], w[8])
            yd = yh
            h = ptr16(self.dw)
            h[6] = h[5]
            h[5] = yh
            h[8] = h[7]
            h[7] = yd
        else:
            yd = int(step_w16(self.dw, st[_DELAY], yh))
        sg[_YHAT] = yh
        sg[_YHAT_D] = yd
        v = y_meas + yh - yd
        if v > 32767:
            v = 32767
            sat += 1
        elif v < -32768:
            v = -32768
            sat += 1
        if sat:
            sat_add(sat)
        return v

    @micropython.viper
    def sent16(self, duty: int):
        """sent32 in machine words: duty 2^sig_frac tested against the int32 limits before the shift."""
        st = ptr32(self.st)
        n = st[_SIG_FRAC]
        one = 1
        amax = (one << 31) - 1   # INT32_MAX, made at run time: a literal past 2^30 is an object
        amin = 0 - amax - 1
        sat = 0
        if duty > (amax >> n):   # wncs_acc_shl_sat
            v = amax
            sat += 1
        elif duty < (amin >> n):
            v = amin
            sat += 1
        else:
            v = duty << n
        if v > 32767:   # wncs_sig_sat
            v = 32767
            sat += 1
        elif v < -32768:
            v = -32768
            sat += 1
        ptr16(self.sg)[_U_PREV] = v
        if sat:
            sat_add(sat)
