# SPDX-License-Identifier: MIT
"""A ``time`` shim for the emulator: ticks_ms() is the emulator's clock (NOW[0], ms), wrapping as on the chip.

ticks_us() is the same clock in us plus US[0], the offset the emulator sets while it raises a sample's encoder
edges (spread over the sample, as a turning motor gives them: the boards' glitch filter reads ticks_us).
On the 32-bit VM the ticks functions are its C built-ins on the same two lists (wncs_shim.clock), as the
board's are C: a node's step then costs what the node's own code does.
"""

__all__ = ["NOW", "US", "PERIOD", "ticks_ms", "ticks_us", "ticks_diff", "ticks_add", "sleep_ms", "sleep_us", "sleep"]

NOW = [0]
US = [0]
PERIOD = 1 << 30
MASK = PERIOD - 1        # made once: PERIOD (2^30) itself is a heap int on a 32-bit VM, PERIOD - 1 a small one
HALF = PERIOD >> 1


def ticks_ms():
    return NOW[0] & MASK


def ticks_us():
    return ((NOW[0] & 0xFFFFF) * 1000 + US[0]) & MASK   # NOW mod 2^20 ms: the product stays a small int


def ticks_diff(a, b):
    return ((a - b + HALF) & MASK) - HALF


def ticks_add(a, d):
    return (a + d) & MASK


try:  # a VM with wncs_shim (the 32-bit VM): the same functions in C on the same lists, as the board's are built-ins
    import wncs_shim

    wncs_shim.clock(NOW, US)
    ticks_ms = wncs_shim.ticks_ms  # noqa: F811
    ticks_us = wncs_shim.ticks_us  # noqa: F811
    ticks_diff = wncs_shim.ticks_diff  # noqa: F811
    ticks_add = wncs_shim.ticks_add  # noqa: F811
except ImportError:   # the unix port, CPython
    pass


def sleep_ms(ms):
    return None


def sleep_us(us):
    return None


def sleep(s):
    return None
