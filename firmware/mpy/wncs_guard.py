# SPDX-License-Identifier: MIT
"""wncs_guard -- the motor interlock of the nodes that drive the motor, as firmware/wncs_guard.c.

Once per sample, with the duty in use (Q12) and the encoder counts of the sample: a stall (the duty at
least GUARD_DUTY_Q12 at this tick and at the last one, no edge, for GUARD_STILL_MS in all) or an
overspeed (more than GUARD_OVER_COUNTS counts in each of GUARD_OVER_SAMPLES samples in a row) latches
a fault (wncs_variants.FAULT_*) until ``init()``. The limits are the design's (wncs.design.guard);
every value stays a small int (at most 65535).
"""

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython, ptr8  # noqa: F401 (viper's cast)
import wncs_protocol as P
from wncs_variants import FAULT_INIT, FAULT_NONE, FAULT_OVERSPEED, FAULT_STALL

__all__ = ["Guard", "fault_status", "status_fault"]


@micropython.native
def fault_status(fault):
    """The sensor frame's status bit of a fault (STATUS_FAULT_*; 0 for none) (wncs_fault_status)."""
    if fault == FAULT_STALL:
        return P.STATUS_FAULT_STALL
    if fault == FAULT_OVERSPEED:
        return P.STATUS_FAULT_OVERSPEED
    if fault == FAULT_INIT:
        return P.STATUS_FAULT_INIT
    return 0


def _status_fault(status):
    """The fault of a status byte, FAULT_NONE if no fault bit is set (wncs_status_fault)."""
    if status & P.STATUS_FAULT_STALL:
        return FAULT_STALL
    if status & P.STATUS_FAULT_OVERSPEED:
        return FAULT_OVERSPEED
    if status & P.STATUS_FAULT_INIT:
        return FAULT_INIT
    return FAULT_NONE


#: the fault of every status byte, made once at import (the controller reads one per sensor frame)
_FAULT_OF = bytearray([_status_fault(s) for s in range(256)])


@micropython.viper
def status_fault(status: int) -> int:
    """The fault of a status byte, FAULT_NONE if no fault bit is set (wncs_status_fault): a table look-up."""
    return ptr8(_FAULT_OF)[status & 0xFF]


class Guard:
    """The interlock's state (wncs_guard_t) over the design's limits (wncs_guard_config_t)."""

    def __init__(self, d):
        self.duty_q12 = d.GUARD_DUTY_Q12
        self.limit_ms = d.GUARD_STILL_MS
        self.over_counts = d.GUARD_OVER_COUNTS
        self.over_samples = d.GUARD_OVER_SAMPLES
        self.ts_ms = d.TS_MS
        self.init()

    def init(self):
        """No fault, nothing counted (wncs_guard_init)."""
        self.still_ms = 0
        self.last_duty_q12 = 0
        self.over = 0
        self.fault = FAULT_NONE

    def latch(self, fault):
        """A fault found outside the interlock (FAULT_INIT), unless one is latched (wncs_guard_latch)."""
        if self.fault == FAULT_NONE:
            self.fault = fault

    @micropython.native
    def tick(self, duty_q12, counts):
        """One sample: returns the latched fault (FAULT_NONE while there is none) (wncs_guard_tick)."""
        thr = self.duty_q12
        driven = duty_q12 >= thr and self.last_duty_q12 >= thr
        self.last_duty_q12 = duty_q12
        if self.fault != FAULT_NONE or self.limit_ms == 0:
            return self.fault
        if counts != 0:
            self.still_ms = 0
        elif driven:   # a duty the motor may stand still at pauses the count, it does not restart it
            s = self.still_ms + self.ts_ms
            self.still_ms = 0xFFFF if s > 0xFFFF else s
            if self.still_ms >= self.limit_ms:
                self.fault = FAULT_STALL
        if counts > self.over_counts:
            if self.over < 255:
                self.over += 1
            if self.over >= self.over_samples:
                self.fault = FAULT_OVERSPEED
        else:
            self.over = 0
        return self.fault
