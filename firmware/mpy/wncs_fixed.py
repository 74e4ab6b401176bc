# SPDX-License-Identifier: MIT
"""wncs_fixed -- saturating fixed-point primitives, bit-exact with firmware/wncs_fixed.h.

The MicroPython twin of the C runtime's ``wncs_fixed.h``, and the one Python implementation of it
(the tests and tools load it under CPython: ``wncs.sim.mpyref``): a value of a Q format with F
fractional bits is the integer round(v * 2^F); a coefficient x signal product
is exact in the accumulator (2W bits); every add, subtract, shift and
narrowing that would leave its C type saturates to the type's limit and
counts one event in ``sat_events``; rounding is half away from zero, on the
magnitude (``rshift_round``).

Python integers are exact, so each C overflow test ("a > MAX - b") is the
same as comparing the exact result with the limit, which is what is done
here. Only integers: no float anywhere. Runs under CPython (the tests' model)
and under MicroPython, where every value below 2^62 (unix port) or 2^30
(32-bit ports: rp2, esp32) is a small int that needs no heap.

``configure(word_bits)`` selects W (32: the Due's runtime, the default; 16:
the Uno's and the MicroPython boards').

Machine words on MicroPython. A 32-bit MicroPython VM (rp2, esp32) has 31-bit small ints: an
int32 accumulator of the 16-bit profile is a heap object past 2^30. So the kernels that
accumulate (``wncs_df1``, ``wncs_pi``) run their W = 16 step under ``@micropython.viper``, in
machine words: signals and coefficients in ``array('h')`` read through ``ptr16`` (a zero-extending
load, sign-extended by ``sx16``'s expression ``(v ^ 0x8000) - 0x8000``), every sum saturating with
C's overflow-free tests, so no machine word ever wraps and the result is the C runtime's. Under
CPython the stand-ins below make the same source the bit-exact model: ``ptr16`` loads
zero-extended and stores truncated as the machine does, ``uint`` and ``int`` are the identity.
32-bit words need a 64-bit accumulator, which MicroPython's machine words are not: W = 32 runs
under CPython only (the Due's reference), and ``configure(32)`` is refused on MicroPython.
"""

import sys
from array import array

try:
    import micropython  # re-exported: the other runtime modules import it from here
    ptr8 = ptr16 = ptr32 = uint = None  # viper's casts: the compiler's own inside @micropython.viper code
except ImportError:  # CPython (the tests' bit-exact model): the decorators change nothing
    class micropython:  # noqa: N801
        """Stand-in for MicroPython's module: ``native`` and ``viper`` are the identity."""

        @staticmethod
        def native(f):
            return f

        @staticmethod
        def viper(f):
            return f

    class _Ptr16:
        """viper's ``ptr16(buf)`` on CPython: loads zero-extended, stores the low 16 bits (as the machine)."""

        __slots__ = ("a",)

        def __init__(self, a):
            self.a = a

        def __getitem__(self, i):
            return self.a[i] & 0xFFFF

        def __setitem__(self, i, v):
            v &= 0xFFFF
            self.a[i] = v - 0x10000 if v & 0x8000 else v

    def ptr16(a):
        """viper's ``ptr16`` cast (CPython stand-in)."""
        return _Ptr16(a)

    class _Ptr32:
        """viper's ``ptr32(buf)`` of an array('i') on CPython: loads the int32, stores the low 32 bits as an
        int32 (as the machine)."""

        __slots__ = ("a",)

        def __init__(self, a):
            self.a = a

        def __getitem__(self, i):
            return self.a[i]

        def __setitem__(self, i, v):
            v &= 0xFFFFFFFF
            self.a[i] = v - 0x100000000 if v & 0x80000000 else v

    def ptr32(a):
        """viper's ``ptr32`` cast (CPython stand-in)."""
        return _Ptr32(a)

    class _Ptr8:
        """viper's ``ptr8(buf)`` on CPython: loads the byte, stores the low 8 bits (as the machine)."""

        __slots__ = ("a",)

        def __init__(self, a):
            self.a = a

        def __getitem__(self, i):
            return self.a[i] & 0xFF

        def __setitem__(self, i, v):
            self.a[i] = v & 0xFF

    def ptr8(a):
        """viper's ``ptr8`` cast (CPython stand-in)."""
        return _Ptr8(a)

    def uint(v):
        """viper's ``uint`` cast (CPython stand-in: the identity; the kernels never wrap a word)."""
        return v


__all__ = ["configure", "ptr8", "ptr16", "ptr32", "uint", "SAT", "sat_note", "sat_events_get", "sat_events_reset", "acc_add", "acc_sub", "sig_sat",
           "sig_add", "sig_sub", "rshift_round", "shl_sat", "align", "sig_from_acc"]

WORD_BITS = 32
SIG_MAX = 0x7FFFFFFF
SIG_MIN = -0x80000000
ACC_MAX = 0x7FFFFFFFFFFFFFFF
ACC_MIN = -0x8000000000000000
SATCOUNT_MAX = 0xFFFFFFFF
#: the saturation-event counter (wncs_sat_events) as two 16-bit halves (lo, hi), so that viper code
#: counts in it too: SAT[0] + 65536 SAT[1], saturating at SATCOUNT_MAX
SAT = array("h", [0, 0])


def configure(word_bits):
    """Word size W of the runtime: 32 (int32 signals, int64 accumulator) or 16 (int16 / int32)."""
    global WORD_BITS, SIG_MAX, SIG_MIN, ACC_MAX, ACC_MIN, SATCOUNT_MAX
    if word_bits not in (16, 32):
        raise ValueError("word_bits must be 16 or 32")
    if word_bits == 32 and sys.implementation.name == "micropython":
        raise ValueError("32-bit words need a 64-bit accumulator: MicroPython nodes run the 16-bit profile "
                         "(regenerate the project with gen-firmware)")
    WORD_BITS = word_bits
    SIG_MAX = (1 << (word_bits - 1)) - 1
    SIG_MIN = -(1 << (word_bits - 1))
    ACC_MAX = (1 << (2 * word_bits - 1)) - 1
    ACC_MIN = -(1 << (2 * word_bits - 1))
    SATCOUNT_MAX = (1 << word_bits) - 1


@micropython.viper
def sat_add(n: int):
    """Count n >= 0 saturation events in SAT (the counter itself saturates at SATCOUNT_MAX: 2^16 - 1 on the
    16-bit profile; the 32-bit one counts on CPython only)."""
    s = ptr16(SAT)
    lo = s[0] + n
    hi = s[1] + (lo >> 16)
    lo = lo & 0xFFFF
    if int(WORD_BITS) == 16 and hi != 0:
        hi = 0
        lo = 0xFFFF
    elif hi > 0xFFFF:
        hi = 0xFFFF
        lo = 0xFFFF
    s[0] = lo
    s[1] = hi


@micropython.native
def sat_note():
    """Count one saturation event (the counter itself saturates)."""
    sat_add(1)


def sat_events_get():
    """Saturation events since the last reset."""
    return (SAT[0] & 0xFFFF) | ((SAT[1] & 0xFFFF) << 16)


def sat_events_reset():
    """Clear the saturation-event counter."""
    SAT[0] = 0
    SAT[1] = 0


@micropython.native
def acc_add(a, b):
    """Saturating a + b in the accumulator (wncs_acc_add)."""
    s = a + b
    if s > ACC_MAX:
        sat_note()
        return ACC_MAX
    if s < ACC_MIN:
        sat_note()
        return ACC_MIN
    return s


@micropython.native
def acc_sub(a, b):
    """Saturating a - b in the accumulator (wncs_acc_sub)."""
    s = a - b
    if s > ACC_MAX:
        sat_note()
        return ACC_MAX
    if s < ACC_MIN:
        sat_note()
        return ACC_MIN
    return s


@micropython.native
def sig_sat(v):
    """Narrow an accumulator value to a signal, saturating (wncs_sig_sat)."""
    if v > SIG_MAX:
        sat_note()
        return SIG_MAX
    if v < SIG_MIN:
        sat_note()
        return SIG_MIN
    return v


@micropython.native
def sig_add(a, b):
    """Saturating signal a + b (wncs_sig_add)."""
    return sig_sat(a + b)


@micropython.native
def sig_sub(a, b):
    """Saturating signal a - b (wncs_sig_sub)."""
    return sig_sat(a - b)


@micropython.native
def rshift_round(v, n):
    """v / 2^n rounded half away from zero (wncs_acc_rshift_round): q = (|v| >> n) + bit n-1 of |v|."""
    if n == 0:
        return v
    if v >= 0:
        return (v >> n) + ((v >> (n - 1)) & 1)
    m = -v
    return -((m >> n) + ((m >> (n - 1)) & 1))


@micropython.native
def shl_sat(v, n):
    """v * 2^n, saturating (wncs_acc_shl_sat).

    C tests v against ACC_MAX >> n before shifting; for integers
    v > floor(MAX / 2^n) exactly when v * 2^n > MAX (and v < -2^(2W-1-n) exactly
    when v * 2^n < MIN), so the exact product is compared instead (no big
    temporary for the limit).
    """
    r = v << n
    if r > ACC_MAX:
        sat_note()
        return ACC_MAX
    if r < ACC_MIN:
        sat_note()
        return ACC_MIN
    return r


@micropython.native
def align(v, frm, to):
    """Move v from `frm` to `to` fractional bits (rounding right shift or saturating left shift)."""
    if frm >= to:
        return rshift_round(v, frm - to)
    return shl_sat(v, to - frm)


@micropython.native
def sig_from_acc(v, n):
    """sat(round_half_away(v / 2^n)) (wncs_sig_from_acc)."""
    return sig_sat(rshift_round(v, n))
