# SPDX-License-Identifier: MIT
"""wncs_rtt -- round-trip-time delay estimator (thesis 4.2-4.3, eq. 4.2, Table 4.1), as firmware/wncs_rtt.c.

  on_send(id, t)        id left at t (ms)
  on_recv(id, t, hold)  measurement t - t_send(id) - hold (eq. 4.2 telescoped); unknown, stale,
                        duplicate or negative measurements are ignored
  sample(t)             the most recent measurement since the previous sample, else estimate + Ts
                        (vacant sampling); the first sample returns the initial 0

Times are milliseconds of the board clock, compared modulo its period: C takes uint32_t millis()
modulo 2^32; MicroPython's time.ticks_ms() wraps at 2^30 (``ms_period``), so differences are taken
modulo that and a difference of half the period or more counts as negative. Both agree whenever
a message is outstanding for less than 2^29 ms (6 days).
"""

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401
from wncs_variants import RTT_RING


__all__ = ["RING", "RTT"]

RING = RTT_RING


class RTT:
    """The estimator (wncs_rtt_t)."""

    def __init__(self, ts_ms, max_ms, ms_period=1 << 32):
        self.t_send = [0] * RING
        self.id = [0] * RING
        self.valid = bytearray(RING)   # outstanding ids (the C's 32-bit mask, one byte a slot: no int past 2^30)
        self.ts_ms = ts_ms
        self.max_ms = max_ms
        self.mask = ms_period - 1
        self.half = ms_period >> 1
        self.init()

    def init(self):
        """Estimate 0, no outstanding ids (wncs_rtt_init)."""
        for i in range(RING):
            self.t_send[i] = 0
            self.id[i] = 0
            self.valid[i] = 0
        self.estimate_ms = 0
        self.last_ms = 0
        self.fresh = 0
        self.started = 0

    @micropython.native
    def on_send(self, ident, t_ms):
        """Record the send time of message ``ident`` (its slot ident mod 32 is overwritten)."""
        s = ident & (RING - 1)
        self.t_send[s] = t_ms
        self.id[s] = ident
        self.valid[s] = 1

    @micropython.native
    def on_recv(self, ident, t_ms, hold_ms):
        """Message ``ident`` came back at t_ms having been held hold_ms: 1 if accepted, else 0."""
        s = ident & (RING - 1)
        if self.valid[s] == 0 or self.id[s] != ident:
            return 0
        dt = (t_ms - self.t_send[s]) & self.mask
        if dt >= self.half or dt < hold_ms:
            return 0
        self.valid[s] = 0
        dt -= hold_ms
        self.last_ms = self.max_ms if dt > self.max_ms else dt
        self.fresh = 1
        return 1

    @micropython.native
    def sample(self, t_ms):
        """The estimate t_m at a sample instant (thesis 4.2 rules)."""
        if self.fresh:
            self.estimate_ms = self.last_ms
            self.fresh = 0
        elif self.started:
            grown = self.estimate_ms + self.ts_ms
            self.estimate_ms = self.max_ms if grown > self.max_ms else grown
        self.started = 1
        return self.estimate_ms
