"""The setpoint profile as the firmware plays it: its period and its value at given times.

Shared by the emulator's scenarios (:mod:`wncs.sim.scenarios` re-exports both) and the quantisation
report's loop (:mod:`wncs.firmware.profilecost`).
"""

from __future__ import annotations

import numpy as np

from wncs.errors import WncsError

__all__ = ["profile_period", "setpoint_at"]


def profile_period(profile) -> float:
    """The period (s) after which the firmware repeats a setpoint profile.

    The sketches (``templates/roles/_common.j2``, ``wncs_setpoint``) play the
    profile at whole milliseconds ``T_i = round(1000 t_i)`` and start it again
    after ``T_last + (T_last - T_prev) + 1`` ms: the last level lasts as long
    as the step before it (1 ms with a single entry at 0). This mirrors that
    expression; ``tests/sim/test_scenarios.py`` checks it against the setpoint the
    generated C controller logs over several periods.
    """
    ms = [int(round(float(t) * 1000.0)) for t, _ in profile]
    prev = ms[-2] if len(ms) > 1 else 0
    return (ms[-1] + (ms[-1] - prev) + 1) / 1000.0


def setpoint_at(profile, t, repeat: bool = True) -> np.ndarray:
    """The setpoint (rps) of a profile at times ``t``: the last entry at or before ``t``, 0 before the first.

    With ``repeat`` (the default, as the firmware plays it) the profile starts
    again every :func:`profile_period`; without it the last level is held.
    """
    p = np.asarray(profile, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise WncsError("a setpoint profile is a list of [time_s, rps] pairs")
    t = np.asarray(t, dtype=float)
    if repeat:
        # in ms as the firmware counts: t mod period, with the firmware's whole-ms step times
        period_ms = int(round(profile_period(profile) * 1000.0))
        t_ms = np.mod(np.round(t * 1000.0, 6), period_ms)
        p_ms = np.array([round(x * 1000.0) for x in p[:, 0]], dtype=float)
        idx = np.searchsorted(p_ms, t_ms + 1e-6, side="right") - 1
    else:
        # a small tolerance: a sample at k*Ts that should be exactly a step time counts as after it
        idx = np.searchsorted(p[:, 0], t + 1e-9, side="right") - 1
    return np.where(idx >= 0, p[np.clip(idx, 0, None), 1], 0.0)
