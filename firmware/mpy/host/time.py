# SPDX-License-Identifier: MIT
"""A ``time`` shim for the emulator: ticks_ms() is the emulator's clock (NOW[0], ms), wrapping as on the chip."""

__all__ = ["NOW", "PERIOD", "ticks_ms", "ticks_us", "ticks_diff", "ticks_add", "sleep_ms", "sleep_us", "sleep"]

NOW = [0]
PERIOD = 1 << 30


def ticks_ms():
    return NOW[0] & (PERIOD - 1)


def ticks_us():
    return (NOW[0] * 1000) & (PERIOD - 1)


def ticks_diff(a, b):
    half = PERIOD >> 1
    return ((a - b + half) & (PERIOD - 1)) - half


def ticks_add(a, d):
    return (a + d) & (PERIOD - 1)


def sleep_ms(ms):
    return None


def sleep_us(us):
    return None


def sleep(s):
    return None
