# SPDX-License-Identifier: MIT
"""wncs_pi -- the discrete PI position algorithm (thesis eq. 2.70, section 2.7), bit-exact with firmware/wncs_pi.c.

  e = sat(r - y_fb);  I_new = sat(I + align(ki_ts e));  p = align(kp e);  u_raw = sat(p + I_new)
  anti-windup: 0 none, 1 thesis (step 8: I = threshold above u_max, u_min below), 2 clamp, 3 backcalc
  duty = round_half_away(u / 2^i_frac), clamped to [u_min, u_max]   (board PWM counts)

The configuration tuple is the C ``wncs_pi_config_t`` initialiser (kp, ki_ts, kb, kp_frac, ki_frac,
kb_frac, sig_frac, i_frac, mode, u_min, u_max, threshold); ``PI.from_design`` takes it from the
generated ``wncs_design`` (its PI_* values).
Integers only; ``step`` allocates nothing while its values stay small ints.
"""

from wncs_fixed import acc_add, acc_sub, align, rshift_round, shl_sat, sig_from_acc, sig_sub

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401
from wncs_variants import AW_BACKCALC, AW_CLAMP, AW_NONE, AW_THESIS


__all__ = ["AW_NONE", "AW_THESIS", "AW_CLAMP", "AW_BACKCALC", "PI"]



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

    @classmethod
    def from_design(cls, d):
        """The PI of a generated ``wncs_design`` (its PI_* values, the design ABI)."""
        return cls((d.PI_KP, d.PI_KI_TS, d.PI_KB, d.PI_KP_FRAC, d.PI_KI_FRAC, d.PI_KB_FRAC, d.PI_SIG_FRAC, d.PI_I_FRAC,
                    d.PI_MODE, d.PI_U_MIN, d.PI_U_MAX, d.PI_THRESHOLD))

    def reset(self):
        """I = 0 (thesis step 2)."""
        self.integ = 0

    @micropython.native
    def _clamp(self, u):
        if u > self.umax_i:
            return self.umax_i
        if u < self.umin_i:
            return self.umin_i
        return u

    @micropython.native
    def step(self, r, y_fb):
        """One sample of eq. 2.70: the duty in board PWM counts (wncs_pi_step)."""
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
