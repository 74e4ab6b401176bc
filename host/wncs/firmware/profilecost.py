"""What a fixed-point profile costs in IAE: the generated PI of two word sizes on the same loop.

A MicroPython board runs the 16-bit profile (its 31-bit small ints: :func:`wncs.firmware.fixedpoint.micropython_word_bits`)
where the Due runs 32-bit words. The quantisation report says what that costs on the loop: the wired loop
of thesis fig. 2.17 closed on the design's discrete model Ghat(z) (board counts -> rps, ZOH, Ts), the
speed read in the profile's signal format (rounded, saturated), the setpoint profile of the design once
through, and the PI as each profile generates it, run by the bit-exact Python reference of that word size
(:func:`wncs.firmware.mpyref.load_runtime`: the integers the board computes, anti-windup included). The
encoder's counting and the network are left out: both profiles see them alike, and the figure is the
difference the words make.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from wncs.design.setpoint import setpoint_at
from wncs.firmware.fixedpoint import PI_CONFIG_FIELDS

__all__ = ["ProfileCost", "loop_iae", "profile_cost"]


@dataclass(frozen=True)
class ProfileCost:
    """IAE (rps s) of the loop with the PI of ``word_bits`` words and with the 32-bit reference's."""

    word_bits: int
    iae: float
    iae_ref: float

    @property
    def relative(self) -> float:
        """iae / iae_ref - 1."""
        return self.iae / self.iae_ref - 1.0 if self.iae_ref > 0 else 0.0

    def line(self) -> str:
        """The report's line."""
        return (f"profile cost: IAE {self.iae:.6g} rps s with {self.word_bits}-bit words against {self.iae_ref:.6g} "
                f"with 32-bit words ({100 * self.relative:+.3g} %): the wired loop on Ghat(z), the design's setpoint "
                "profile once through, the PI as generated (wncs.firmware.profilecost)")


@lru_cache(maxsize=4)
def _runtime(word_bits: int):
    from wncs.firmware.mpyref import load_runtime

    return load_runtime(word_bits)


def loop_iae(word_bits: int, pi_cfg: dict, b, a, profile, ts: float) -> float:
    """IAE (rps s) of the wired loop y = Ghat(z) u, u = the PI of ``pi_cfg`` (:func:`~wncs.firmware.fixedpoint.pi_config`,
    board counts) on the speed in its ``sig_frac`` fractional bits, over ``profile`` ([t_s, rps] steps) once.

    ``b``, ``a``: Ghat(z) from board counts to rps (b_0 = 0, a_0 = 1).
    """
    rt = _runtime(word_bits)
    pi = rt.wncs_pi.PI(tuple(int(pi_cfg[k]) for k in PI_CONFIG_FIELDS))
    top = (1 << (word_bits - 1)) - 1
    scale = float(1 << int(pi_cfg["sig_frac"]))
    n = len(a) - 1
    us = [0.0] * (n + 1)   # u[k-1] .. u[k-n-1]
    ys = [0.0] * (n + 1)   # y[k-1] .. y[k-n]
    t_end = float(profile[-1][0]) + max(float(profile[-1][0]) - float(profile[-2][0]) if len(profile) > 1 else 2.0, 1.0)
    rs = setpoint_at(profile, np.arange(int(math.ceil(t_end / ts))) * ts, repeat=False)
    iae = 0.0
    for r in rs.tolist():
        y = sum(b[j] * us[j - 1] for j in range(1, n + 1)) - sum(a[j] * ys[j - 1] for j in range(1, n + 1))
        iae += abs(r - y) * ts
        y_q = max(-top - 1, min(top, round(y * scale)))
        r_q = max(-top - 1, min(top, round(r * scale)))
        duty = pi.step(r_q, y_q)
        us = [float(duty)] + us[:-1]
        ys = [y] + ys[:-1]
    return iae


def profile_cost(word_bits: int, pi_cfg: dict, ref_cfg: dict, b, a, profile, ts: float) -> ProfileCost:
    """:class:`ProfileCost` of the ``word_bits`` PI (``pi_cfg``) against the 32-bit one (``ref_cfg``)."""
    return ProfileCost(word_bits, loop_iae(word_bits, pi_cfg, b, a, profile, ts), loop_iae(32, ref_cfg, b, a, profile, ts))
