# SPDX-License-Identifier: MIT
"""wncs_pi -- the discrete PI position algorithm (thesis eq. 2.70, section 2.7), bit-exact with firmware/wncs_pi.c.

  e = sat(r - y_fb);  I_new = sat(I + align(ki_ts e));  p = align(kp e);  u_raw = sat(p + I_new)
  anti-windup: 0 none, 1 thesis (step 8: I = threshold above u_max, u_min below), 2 clamp, 3 backcalc
  duty = round_half_away(u / 2^i_frac), clamped to [u_min, u_max]   (board PWM counts)

The configuration tuple is the C ``wncs_pi_config_t`` initialiser (kp, ki_ts, kb, kp_frac, ki_frac,
kb_frac, sig_frac, i_frac, mode, u_min, u_max, threshold); ``PI.from_design`` takes it from the
generated ``wncs_design`` (its PI_* values).
Integers only; ``step`` allocates nothing. On the 16-bit profile (the MicroPython boards) it runs in
machine words (``@micropython.viper``, see wncs_fixed), with the integral and the limits (int32) kept as
16-bit halves in an array: ``k`` holds (hi, lo) of umin_i, umax_i, thr_i, integ, then the gains, formats and
limits the step reads (int16 words: one attribute load a step).
"""

from array import array

import wncs_fixed
from wncs_fixed import acc_add, acc_sub, align, ptr16, rshift_round, shl_sat, sig_from_acc, sig_sub, uint  # noqa: F401

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401
from wncs_variants import AW_BACKCALC, AW_CLAMP, AW_NONE, AW_THESIS

try:
    from micropython import const
except ImportError:   # CPython
    def const(v):
        """Stand-in for micropython.const: the value."""
        return v


__all__ = ["AW_NONE", "AW_THESIS", "AW_CLAMP", "AW_BACKCALC", "PI"]

# the 16-bit step's configuration words in ``k`` (after the four int32 halves pairs)
_KP = const(8)
_KI_TS = const(9)
_KB = const(10)
_I_FRAC = const(11)
_SIG_FRAC = const(12)
_MODE = const(13)
_I_SHIFT = const(14)
_P_SHIFT = const(15)
_B_SHIFT = const(16)
_U_MIN = const(17)
_U_MAX = const(18)



class PI:
    """One PI controller (wncs_pi_t); ``cfg`` as the C config initialiser (see the module docstring)."""

    def __init__(self, cfg):
        (self.kp, self.ki_ts, self.kb, self.kp_frac, self.ki_frac, self.kb_frac, self.sig_frac, self.i_frac,
         self.mode, self.u_min, self.u_max, self.threshold) = cfg
        if self.mode > AW_BACKCALC or self.u_min > self.u_max or self.i_frac < self.sig_frac:
            raise ValueError("wncs_pi: bad configuration")
        self.p_shift_from = self.kp_frac + self.sig_frac
        self.i_shift_from = self.ki_frac + self.sig_frac
        self.b_shift_from = self.kb_frac + self.sig_frac
        self.umin_i = shl_sat(self.u_min, self.i_frac)
        self.umax_i = shl_sat(self.u_max, self.i_frac)
        self.thr_i = shl_sat(self.threshold, self.i_frac)
        self.integ = 0
        if wncs_fixed.WORD_BITS == 16:
            # int32 values as (hi, lo) halves: umin_i, umax_i, thr_i, integ (k[6], k[7]); then the int16
            # configuration step16 reads (_KP ...), one word array: one attribute load a step
            cfg16 = (self.kp, self.ki_ts, self.kb, self.i_frac, self.sig_frac, self.mode, self.i_shift_from,
                     self.p_shift_from, self.b_shift_from, self.u_min, self.u_max)
            if any(not -0x8000 <= v <= 0x7FFF for v in cfg16):
                raise ValueError("wncs_pi: a gain or limit does not fit the 16-bit profile's int16 words")
            self.k = array("h", [0] * 8 + list(cfg16))
            for j, v in enumerate((self.umin_i, self.umax_i, self.thr_i)):
                self._put(j, v)
            self.step = self.step16
            self.reset = self.reset16
        else:
            self.step = self.step32
            self.reset = self.reset32

    def _put(self, j, v):
        """k[2j], k[2j + 1] = the halves of the int32 v."""
        self.k[2 * j] = v >> 16
        lo = v & 0xFFFF
        self.k[2 * j + 1] = lo - 0x10000 if lo & 0x8000 else lo

    @classmethod
    def from_design(cls, d):
        """The PI of a generated ``wncs_design`` (its PI_* values, the design ABI)."""
        return cls((d.PI_KP, d.PI_KI_TS, d.PI_KB, d.PI_KP_FRAC, d.PI_KI_FRAC, d.PI_KB_FRAC, d.PI_SIG_FRAC, d.PI_I_FRAC,
                    d.PI_MODE, d.PI_U_MIN, d.PI_U_MAX, d.PI_THRESHOLD))

    def reset32(self):
        """I = 0 (thesis step 2)."""
        self.integ = 0

    @micropython.viper
    def reset16(self):
        """I = 0 (thesis step 2) on the 16-bit profile: its halves in ``k``."""
        k = ptr16(self.k)
        k[6] = 0
        k[7] = 0

    @micropython.native
    def _clamp(self, u):
        if u > self.umax_i:
            return self.umax_i
        if u < self.umin_i:
            return self.umin_i
        return u

    @micropython.viper
    def step16(self, r: int, y_fb: int) -> int:
        """One sample of eq. 2.70 on the 16-bit profile (int16 signals, int32 accumulator, as wncs_pi_step
        with W = 16): the duty in board PWM counts.

        The three gain products (ki Ts e, kp e, and kb d for the back-calculation) go through one
        wncs_mul_align in a loop over j: viper inlines nothing, and a call would box the int32 results."""
        k = ptr16(self.k)
        one = 1
        amax = (one << 31) - 1   # INT32_MAX, made at run time: a literal past 2^30 is an object
        amin = 0 - amax - 1
        umin = (((k[0] ^ 0x8000) - 0x8000) << 16) | k[1]
        umax = (((k[2] ^ 0x8000) - 0x8000) << 16) | k[3]
        integ = (((k[6] ^ 0x8000) - 0x8000) << 16) | k[7]
        i_frac = k[_I_FRAC]
        sig_frac = k[_SIG_FRAC]
        mode = k[_MODE]
        sat = 0
        e = r - y_fb   # wncs_sig_sub
        if e > 32767:
            e = 32767
            sat += 1
        elif e < -32768:
            e = -32768
            sat += 1
        ti = 0
        p = 0
        i_new = 0
        u_raw = 0
        u = 0
        dd = 0
        j = 0
        while j < 3:
            if j == 0:
                v = ((k[_KI_TS] ^ 0x8000) - 0x8000) * e
                frm = k[_I_SHIFT]
            elif j == 1:
                v = ((k[_KP] ^ 0x8000) - 0x8000) * e
                frm = k[_P_SHIFT]
            else:
                v = ((k[_KB] ^ 0x8000) - 0x8000) * dd
                frm = k[_B_SHIFT]
            if frm >= i_frac:   # wncs_mul_align: a rounding right shift (wncs_acc_rshift_round) ...
                n = frm - i_frac
                if n > 0:
                    half = uint(1) << uint(n - 1)
                    if v >= 0:
                        v = int((uint(v) + half) >> uint(n))
                    else:
                        v = 0 - int((uint(0) - uint(v) + half) >> uint(n))
            else:   # ... or a saturating left shift (wncs_acc_shl_sat)
                n = i_frac - frm
                lim = int(uint(amax) >> uint(n))
                if v > lim:
                    v = amax
                    sat += 1
                elif v < 0 - lim - 1:
                    v = amin
                    sat += 1
                else:
                    v = int(uint(v) << uint(n))
            if j == 0:
                ti = v
            elif j == 1:
                p = v
                # i_new = wncs_acc_add(integ, ti); u_raw = wncs_acc_add(p, i_new)
                if ti > 0 and integ > amax - ti:
                    i_new = amax
                    sat += 1
                elif ti < 0 and integ < amin - ti:
                    i_new = amin
                    sat += 1
                else:
                    i_new = integ + ti
                if i_new > 0 and p > amax - i_new:
                    u_raw = amax
                    sat += 1
                elif i_new < 0 and p < amin - i_new:
                    u_raw = amin
                    sat += 1
                else:
                    u_raw = p + i_new
                u = u_raw
                if mode != 3:
                    break
                # AW_BACKCALC: d = sat(round((clamp(u_raw) - u_raw) / 2^(i_frac - sig_frac))), then kb d (j = 2)
                if u > umax:
                    u = umax
                elif u < umin:
                    u = umin
                if u_raw < 0 and u > amax + u_raw:   # wncs_acc_sub(u, u_raw)
                    dd = amax
                    sat += 1
                elif u_raw > 0 and u < amin + u_raw:
                    dd = amin
                    sat += 1
                else:
                    dd = u - u_raw
                n = i_frac - sig_frac
                if n > 0:
                    half = uint(1) << uint(n - 1)
                    if dd >= 0:
                        dd = int((uint(dd) + half) >> uint(n))
                    else:
                        dd = 0 - int((uint(0) - uint(dd) + half) >> uint(n))
                if dd > 32767:
                    dd = 32767
                    sat += 1
                elif dd < -32768:
                    dd = -32768
                    sat += 1
            else:   # I = wncs_acc_add(i_new, kb d)
                if v > 0 and i_new > amax - v:
                    integ = amax
                    sat += 1
                elif v < 0 and i_new < amin - v:
                    integ = amin
                    sat += 1
                else:
                    integ = i_new + v
            j += 1
        if mode == 1:   # AW_THESIS (step 8): I = threshold above u_max, u_min below
            integ = i_new
            if u_raw > umax:
                u = umax
                integ = (((k[4] ^ 0x8000) - 0x8000) << 16) | k[5]
            elif u_raw < umin:
                u = umin
                integ = umin
        elif mode == 2:   # AW_CLAMP: the integral held while the output saturates and e drives it further
            if (u_raw > umax and e > 0) or (u_raw < umin and e < 0):
                if integ > 0 and p > amax - integ:
                    u = amax
                    sat += 1
                elif integ < 0 and p < amin - integ:
                    u = amin
                    sat += 1
                else:
                    u = p + integ
            else:
                integ = i_new
            if u > umax:
                u = umax
            elif u < umin:
                u = umin
        elif mode != 3:   # AW_NONE (AW_BACKCALC: u and I set in the loop)
            integ = i_new
            if u > umax:
                u = umax
            elif u < umin:
                u = umin
        k[6] = integ >> 16
        k[7] = integ
        duty = u   # round(u / 2^i_frac), clamped to [u_min, u_max]
        if i_frac > 0:
            half = uint(1) << uint(i_frac - 1)
            if u >= 0:
                duty = int((uint(u) + half) >> uint(i_frac))
            else:
                duty = 0 - int((uint(0) - uint(u) + half) >> uint(i_frac))
        if sat:
            wncs_fixed.sat_add(sat)
        u_max = (k[_U_MAX] ^ 0x8000) - 0x8000
        u_min = (k[_U_MIN] ^ 0x8000) - 0x8000
        if duty > u_max:
            return u_max
        if duty < u_min:
            return u_min
        return duty

    @micropython.native
    def step32(self, r, y_fb):
        """One sample of eq. 2.70 in exact integers (32-bit words): the duty in board PWM counts (wncs_pi_step)."""
        i_frac = self.i_frac
        e = sig_sub(r, y_fb)
        i_new = acc_add(self.integ, align(self.ki_ts * e, self.i_shift_from, i_frac))
        p = align(self.kp * e, self.p_shift_from, i_frac)
        u_raw = acc_add(p, i_new)
        mode = self.mode
        if mode == AW_THESIS:
            self.integ = i_new
            if u_raw > self.umax_i:
                u = self.umax_i
                self.integ = self.thr_i
            elif u_raw < self.umin_i:
                u = self.umin_i
                self.integ = self.umin_i
            else:
                u = u_raw
        elif mode == AW_CLAMP:
            if (u_raw > self.umax_i and e > 0) or (u_raw < self.umin_i and e < 0):
                u = self._clamp(acc_add(p, self.integ))
            else:
                self.integ = i_new
                u = self._clamp(u_raw)
        elif mode == AW_BACKCALC:
            u = self._clamp(u_raw)
            d = sig_from_acc(acc_sub(u, u_raw), i_frac - self.sig_frac)
            self.integ = acc_add(i_new, align(self.kb * d, self.b_shift_from, i_frac))
        else:
            self.integ = i_new
            u = self._clamp(u_raw)
        duty = rshift_round(u, i_frac)
        if duty > self.u_max:
            return self.u_max
        if duty < self.u_min:
            return self.u_min
        return duty
