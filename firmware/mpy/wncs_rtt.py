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

from array import array

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython, ptr8, ptr32  # noqa: F401 (viper's casts)
from wncs_variants import RTT_RING


__all__ = ["RING", "RTT"]

RING = RTT_RING


class RTT:
    """The estimator (wncs_rtt_t).

    The send times are an array('i') (ms below the clock's period, 2^30 on a board: int32 words), the ids
    and their outstanding flags bytearrays (the C's 32-bit mask, one byte a slot: no int past 2^30), and
    the estimator's scalars and configuration the array ``s``: estimate_ms, last_ms, fresh, started, then
    ts_ms, max_ms, the clock's mask (period - 1), half the period and the ring's mask. The three steps run
    in machine words (``@micropython.viper``): one attribute load per array, no heap int, no lookup per
    field. ``ms_period``: a power of two up to 2^31 (int32 words).
    """

    def __init__(self, ts_ms, max_ms, ms_period=1 << 30):
        if ms_period > 1 << 31 or ms_period & (ms_period - 1):
            raise ValueError("wncs_rtt: the clock period must be a power of two up to 2^31")
        self.t_send = array("i", [0] * RING)
        self.id = bytearray(RING)
        self.valid = bytearray(RING)
        self.s = array("i", [0, 0, 0, 0, ts_ms, max_ms, ms_period - 1, ms_period >> 1, RING - 1])
        self.init()

    def init(self):
        """Estimate 0, no outstanding ids (wncs_rtt_init)."""
        for i in range(RING):
            self.t_send[i] = 0
            self.id[i] = 0
            self.valid[i] = 0
        for i in range(4):   # the scalars; the configuration stays
            self.s[i] = 0

    @property
    def estimate_ms(self):
        """The estimate t_m of the last sample, ms."""
        return self.s[0]

    @micropython.viper
    def on_send(self, ident: int, t_ms: int):
        """Record the send time of message ``ident`` (its slot ident mod RING is overwritten)."""
        sl = ident & ptr32(self.s)[8]
        ptr32(self.t_send)[sl] = t_ms
        ptr8(self.id)[sl] = ident
        ptr8(self.valid)[sl] = 1

    @micropython.viper
    def on_recv(self, ident: int, t_ms: int, hold_ms: int) -> int:
        """Message ``ident`` came back at t_ms having been held hold_ms: 1 if accepted, else 0."""
        s = ptr32(self.s)
        sl = ident & s[8]
        valid = ptr8(self.valid)
        if valid[sl] == 0 or ptr8(self.id)[sl] != ident:
            return 0
        dt = (t_ms - ptr32(self.t_send)[sl]) & s[6]
        if dt >= s[7] or dt < hold_ms:
            return 0
        valid[sl] = 0
        dt -= hold_ms
        mx = s[5]
        s[1] = mx if dt > mx else dt
        s[2] = 1
        return 1

    @micropython.viper
    def sample(self, t_ms: int) -> int:
        """The estimate t_m at a sample instant (thesis 4.2 rules)."""
        s = ptr32(self.s)
        if s[2]:
            s[0] = s[1]
            s[2] = 0
        elif s[3]:
            grown = s[0] + s[4]
            mx = s[5]
            s[0] = mx if grown > mx else grown
        s[3] = 1
        return s[0]
