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
from wncs_fixed import micropython, ptr32  # noqa: F401 (viper's cast)
from wncs_variants import RTT_RING

try:
    from micropython import const
except ImportError:   # CPython
    def const(v):
        """Stand-in for micropython.const: the value."""
        return v


__all__ = ["RING", "RTT"]

RING = RTT_RING


# the estimator's words in ``s`` (array('i'), every one >= 0): its scalars ...
_EST = const(0)      # estimate_ms
_LAST = const(1)     # the last measurement, ms
_FRESH = const(2)    # a measurement since the previous sample
_STARTED = const(3)  # a sample taken
# ... its configuration ...
_TS = const(4)
_MAX = const(5)
_CLOCK_MASK = const(6)   # the clock's period - 1
_HALF = const(7)         # half the clock's period
_RING_MASK = const(8)
# ... then per slot j of the ring: the send time (ms) at _SLOTS + 2 j, the id | _VALID while outstanding at
# _SLOTS + 2 j + 1 (the C's 32-bit mask, one word a slot: no int past 2^30)
_SLOTS = const(9)
_VALID = const(0x100)


class RTT:
    """The estimator (wncs_rtt_t).

    One array('i') ``s`` holds it all (``_EST`` ... above): the scalars, the configuration (ts_ms, max_ms,
    the clock's mask (period - 1), half the period and the ring's mask) and the ring of send times and
    ids. The three steps run in machine words (``@micropython.viper``): one attribute load a call, no
    heap int. ``ms_period``: a power of two up to 2^31 (int32 words); ids are bytes (sequence numbers).
    """

    def __init__(self, ts_ms, max_ms, ms_period=1 << 30):
        if ms_period > 1 << 31 or ms_period & (ms_period - 1):
            raise ValueError("wncs_rtt: the clock period must be a power of two up to 2^31")
        self.s = array("i", [0] * (_SLOTS + 2 * RING))
        cfg = (ts_ms, max_ms, ms_period - 1, ms_period >> 1, RING - 1)
        for j in range(5):
            self.s[_TS + j] = cfg[j]
        self.init()

    def init(self):
        """Estimate 0, no outstanding ids (wncs_rtt_init)."""
        s = self.s
        for i in range(_STARTED + 1):   # the scalars; the configuration stays
            s[i] = 0
        for i in range(_SLOTS, _SLOTS + 2 * RING):
            s[i] = 0

    @property
    def estimate_ms(self):
        """The estimate t_m of the last sample, ms."""
        return self.s[_EST]

    @micropython.viper
    def on_send(self, ident: int, t_ms: int):
        """Record the send time of message ``ident`` (its slot ident mod RING is overwritten)."""
        s = ptr32(self.s)
        j = _SLOTS + 2 * (ident & s[_RING_MASK])
        s[j] = t_ms
        s[j + 1] = (ident & 0xFF) | _VALID

    @micropython.viper
    def on_recv(self, ident: int, t_ms: int, hold_ms: int) -> int:
        """Message ``ident`` came back at t_ms having been held hold_ms: 1 if accepted, else 0."""
        s = ptr32(self.s)
        j = _SLOTS + 2 * (ident & s[_RING_MASK])
        if s[j + 1] != ((ident & 0xFF) | _VALID):   # none outstanding in the slot, or another id's
            return 0
        dt = (t_ms - s[j]) & s[_CLOCK_MASK]
        if dt >= s[_HALF] or dt < hold_ms:
            return 0
        s[j + 1] = ident & 0xFF
        dt -= hold_ms
        mx = s[_MAX]
        s[_LAST] = mx if dt > mx else dt
        s[_FRESH] = 1
        return 1

    @micropython.viper
    def sample(self, t_ms: int) -> int:
        """The estimate t_m at a sample instant (thesis 4.2 rules)."""
        s = ptr32(self.s)
        if s[_FRESH]:
            s[_EST] = s[_LAST]
            s[_FRESH] = 0
        elif s[_STARTED]:
            grown = s[_EST] + s[_TS]
            mx = s[_MAX]
            s[_EST] = mx if grown > mx else grown
        s[_STARTED] = 1
        return s[_EST]
