"""The AVR USART of the Uno's own link driver: baud setting, its error, and the ring sizes.

The Uno's board layer owns the link's UART (``templates/boards/uno_link_uart.h.j2``)
where a role uses the hardware USART0 for the link and for nothing else: a receive interrupt into
a ring, transmit straight to UDR0 or through a ring drained by the data-register-empty interrupt.
This module chooses its numbers at generation time:

* the baud setting: of normal speed and double speed (U2X0), the UBRR whose rate is nearest the
  nominal one (:func:`usart_setting_best`; :mod:`wncs.firmware.linkrate` notes one more than 1 %
  off and refuses one more than 2 %). The Arduino AVR core's own rule (``HardwareSerial::begin``: U2X0 with ``UBRR = (f_cpu / 4 /
  baud - 1) / 2``, normal speed for 57600 at 16 MHz) is :func:`usart_setting`, kept for the roles
  that use the core's ``Serial``;
* whether that rate can receive at all: the ATmega328P datasheet's asynchronous receiver tolerance
  (section "Asynchronous Data Reception", eq. for R_slow / R_fast) from its sampling (S samples per
  bit, majority of samples SF..SF+2, the stop bit's middle sample SM), for 8N1 (D = 8 data bits);
* the receive ring: the bytes that can arrive at the line rate during the longest loop() pass of a
  link role (``board.link.loop_pass_max_us``), rounded up to a power of two, at least
  ``board.link.rx_ring_min``; the transmit ring: the longest frame, so that writing a whole frame
  never waits.

Nothing of this is in the thesis (its sketches use the core's ``Serial``); the numbers are the
datasheet's and the core's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wncs.errors import WncsError

__all__ = ["UsartSetting", "RingSizes", "usart_setting", "usart_setting_best", "receiver_tolerance", "ring_sizes",
           "RING_MAX", "BITS_PER_BYTE"]

#: 8N1: start bit, 8 data bits, stop bit.
BITS_PER_BYTE = 10
#: Largest ring the driver's 8-bit free-running indices allow (a full ring holds RING bytes, so RING < 256).
RING_MAX = 128


@dataclass(frozen=True)
class UsartSetting:
    """A USART baud setting: the UBRR0 value, the U2X0 bit, the rate it gives and its error."""

    baud: int
    ubrr: int
    u2x: bool
    actual: float
    #: (actual - baud) / baud, a fraction
    error: float
    #: the receiver's tolerable ratio (sender rate / receiver rate) for 8N1 in this mode: (low, high)
    tolerance: tuple[float, float]


@dataclass(frozen=True)
class RingSizes:
    """Byte counts of the driver's receive and transmit rings (powers of two <= RING_MAX)."""

    rx: int
    tx: int
    #: bytes that can arrive during the longest loop() pass (what the receive ring must hold)
    rx_need: int


def receiver_tolerance(u2x: bool, data_bits: int = 8) -> tuple[float, float]:
    """The USART receiver's tolerable rate ratio (sender / receiver) for one start and one stop bit.

    The ATmega328P datasheet's receiver error analysis: with S samples per bit (16, or 8 at double
    speed), the data bits' majority vote on samples SF..SF+2 (SF = 8, or 4) and the stop bit taken
    at sample SM (9, or 5), a frame of D data(+parity) bits is received while the ratio R of the
    incoming rate to the receiver's lies in

        R_slow = (D + 1) S / (S - 1 + D S + SF),    R_fast = (D + 2) S / ((D + 1) S + SM).

    For D = 8 that is 0.9536..1.0458 at normal speed and 0.9600..1.0390 at double speed (the
    datasheet's tables: -4.64/+4.58 % and -4.00/+3.90 %).
    """
    s, sf, sm = (8, 4, 5) if u2x else (16, 8, 9)
    d = data_bits
    return (d + 1) * s / (s - 1 + d * s + sf), (d + 2) * s / ((d + 1) * s + sm)


def usart_setting(f_cpu: int, baud: int) -> UsartSetting:
    """The baud setting the Arduino AVR core would choose, with its error; refuse a rate that cannot work.

    Raises
    ------
    WncsError
        A rate the USART cannot make within the receiver's tolerance (for an exact partner).
    """
    f_cpu, baud = int(f_cpu), int(baud)
    if baud <= 0 or f_cpu <= 0:
        raise WncsError(f"link baud {baud} is not a positive rate; set [link] baud in wncs.toml")
    u2x = True
    ubrr = (f_cpu // 4 // baud - 1) // 2
    if (f_cpu == 16_000_000 and baud == 57600) or ubrr > 4095:
        u2x = False
        ubrr = (f_cpu // 8 // baud - 1) // 2
    if not 0 <= ubrr <= 4095:
        raise WncsError(f"link baud {baud} is out of the USART's range at {f_cpu} Hz (UBRR {ubrr}); "
                        "set [link] baud to 9600..115200 in wncs.toml")
    actual = f_cpu / ((8 if u2x else 16) * (ubrr + 1))
    tol = receiver_tolerance(u2x)
    ratio = baud / actual  # an exact partner's rate over ours
    if not tol[0] <= ratio <= tol[1]:
        raise WncsError(f"link baud {baud} is {100 * (actual - baud) / baud:+.1f} % off on the {f_cpu / 1e6:g} MHz "
                        f"USART (UBRR {ubrr}), outside its receiver tolerance; choose 9600, 38400 or 57600 in wncs.toml")
    return UsartSetting(baud, ubrr, u2x, actual, (actual - baud) / baud, tol)


def usart_setting_best(f_cpu: int, baud: int) -> UsartSetting:
    """Of the two modes (normal, U2X0) and the UBRR values around each exact divider, the setting whose rate
    is nearest ``baud``: what the board layer's own link driver runs (the core's rule takes normal speed
    for 57600 at 16 MHz, +2.12 %, where U2X0 with UBRR 34 gives -0.79 %).

    Raises
    ------
    WncsError
        No setting within the USART's range.
    """
    f_cpu, baud = int(f_cpu), int(baud)
    if baud <= 0 or f_cpu <= 0:
        raise WncsError(f"link baud {baud} is not a positive rate; set [link] baud in wncs.toml")
    best = None
    for u2x in (True, False):
        div = 8 if u2x else 16
        exact = f_cpu / (div * baud) - 1
        for ubrr in {int(exact), int(exact) + 1}:
            if not 0 <= ubrr <= 4095:
                continue
            actual = f_cpu / (div * (ubrr + 1))
            err = (actual - baud) / baud
            if best is None or abs(err) < abs(best.error) - 1e-12:
                best = UsartSetting(baud, ubrr, u2x, actual, err, receiver_tolerance(u2x))
    if best is None:
        raise WncsError(f"link baud {baud} is out of the USART's range at {f_cpu} Hz; set [link] baud in wncs.toml")
    return best


def _pow2_at_least(n: int) -> int:
    return 1 << max(0, int(n) - 1).bit_length()


def ring_sizes(baud: int, loop_pass_max_s: float, max_frame_len: int, rx_min: int) -> RingSizes:
    """The driver's ring sizes for a link rate.

    Receive: bytes arrive at most one per 10 bit times; between two drains (loop() reads every
    waiting byte once per pass) at most ``ceil(loop_pass_max_s * baud / 10) + 1`` arrive (one may
    be under way when the pass starts); the ring is that rounded up to a power of two, at least
    ``rx_min``. Transmit: a whole frame written at once fits (its first byte goes to UDR0).

    Raises
    ------
    WncsError
        A ring larger than :data:`RING_MAX` would be needed (a slower rate or a shorter loop).
    """
    need = math.ceil(float(loop_pass_max_s) * int(baud) / BITS_PER_BYTE) + 1
    rx = max(_pow2_at_least(need), _pow2_at_least(int(rx_min)))
    tx = _pow2_at_least(int(max_frame_len))
    if rx > RING_MAX or tx > RING_MAX:
        raise WncsError(f"the link driver would need a {max(rx, tx)}-byte ring at {baud} baud (max {RING_MAX}); "
                        "lower [link] baud in wncs.toml or link.loop_pass_max_us / link.rx_ring_min in the board file")
    return RingSizes(rx, tx, need)
