"""The link UART's real rate on each board: what a baud setting gives, its error, and the rates that work.

The HC-05 and the board's UART must agree on the bit time: each receiver samples the bits at its own
rate, so their difference adds to every frame's timing error. The rate a board makes is its clock over
an integer (or fractional) divider, so a nominal rate is met only approximately:

* ATmega328P USART (Uno, 16 MHz): ``f / (16 (UBRR + 1))``, or ``f / (8 (UBRR + 1))`` with U2X0. The
  board layer's own link driver picks, of the two modes, the setting nearest the rate
  (:func:`wncs.firmware.avr_uart.usart_setting`): 115200 is +2.12 % at best, 57600 -0.79 %.
* SAM3X8E UART/USART (Due, 84 MHz): the SAM core's ``BRGR = (MCK / baud) >> 4``, rate ``MCK / (16
  BRGR)`` (the core truncates): 115200 is +1.27 %, 57600 +0.16 %.
* RP2040 PL011 (pico, 125 MHz peripheral clock) and ESP32 UART (80 MHz APB): fractional dividers
  (6 and 4 fractional bits); every HC-05 rate within 0.25 % (the ESP32's worst, 460800: -0.22 %).

:data:`MAX_ERROR` (1 %) is what an HC-05 link should keep: the HC-05's own UART and the 8N1 receivers'
tolerance (about +-4 % for both ends together, :func:`wncs.firmware.avr_uart.receiver_tolerance`)
then keep a margin of about 3 % for the module's crystal and the sampling. The quantisation report of
every link project states its board's rate and error, and names the rates within 1 % when it is above
(:mod:`wncs.firmware.fixeddesign`). Nothing of this is in the thesis (its boards run at 115200, section
3.10, which the Uno makes 2.12 % fast and the Due 1.27 %).
"""

from __future__ import annotations

from dataclasses import dataclass

from wncs.errors import WncsError

__all__ = ["HC05_RATES", "MAX_ERROR", "REFUSE_ERROR", "UartRate", "uart_rate", "good_rates", "link_rate_problem",
           "check_link_rate"]

#: The HC-05's data-mode rates (thesis 3.9.1, the module's AT+UART table).
HC05_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800)
#: The largest |error| of a board's rate that an HC-05 link should keep (the report notes more).
MAX_ERROR = 0.01
#: The largest |error| the generator accepts at all: past it, one end's receiver is left about 2 % for
#: the module's own clock and the bit sampling (of the +-4 % an 8N1 link tolerates), which a warm board or
#: a long frame uses up.
REFUSE_ERROR = 0.02


@dataclass(frozen=True)
class UartRate:
    """The rate a board's UART makes for a nominal rate."""

    baud: int
    actual: float
    #: (actual - baud) / baud
    error: float
    #: the divider setting, for the report (``U2X, UBRR 34``)
    setting: str


def _avr(f: int, baud: int) -> UartRate:
    from wncs.firmware.avr_uart import usart_setting_best

    s = usart_setting_best(f, baud)
    return UartRate(baud, s.actual, s.error, f"{'U2X, ' if s.u2x else ''}UBRR {s.ubrr}")


def _sam(f: int, baud: int) -> UartRate:
    brgr = (f // baud) >> 4
    if not 1 <= brgr <= 0xFFFF:
        raise WncsError(f"link baud {baud} is out of the SAM3X UART's range at {f / 1e6:g} MHz")
    actual = f / (16 * brgr)
    return UartRate(baud, actual, (actual - baud) / baud, f"BRGR {brgr}")


def _fractional(f: int, baud: int, frac_bits: int, name: str) -> UartRate:
    div = round(f * (1 << frac_bits) / (16 * baud))
    if div < (1 << frac_bits):
        raise WncsError(f"link baud {baud} is out of the {name}'s range at {f / 1e6:g} MHz")
    actual = f * (1 << frac_bits) / (16 * div)
    return UartRate(baud, actual, (actual - baud) / baud, f"divider {div / (1 << frac_bits):.4f}")


#: mcu -> (the UART's clock in Hz, or None for the board's f_cpu; the rate function)
_UARTS = {
    "atmega328p": (None, _avr),
    "sam3x8e": (None, _sam),
    "rp2040": (125_000_000, lambda f, b: _fractional(f, b, 6, "RP2040 PL011")),
    "esp32": (80_000_000, lambda f, b: _fractional(f, b, 4, "ESP32 UART")),
}


def uart_rate(board, baud: int) -> UartRate:
    """The rate ``board``'s link UART makes for ``baud`` (a :class:`wncs.firmware.boards.Board`).

    A board of another MCU is taken at its word (error 0): its board file is the user's.
    """
    mcu = str(board["board"]["mcu"])
    if mcu not in _UARTS:
        return UartRate(int(baud), float(baud), 0.0, "not modelled")
    clock, fn = _UARTS[mcu]
    return fn(int(clock or board["board"]["f_cpu"]), int(baud))


def good_rates(board) -> list[UartRate]:
    """The HC-05 rates this board makes within :data:`MAX_ERROR`, fastest first."""
    out = []
    for b in sorted(HC05_RATES, reverse=True):
        if b > int(board["board"]["max_link_baud"]):
            continue
        try:
            r = uart_rate(board, b)
        except WncsError:
            continue
        if abs(r.error) <= MAX_ERROR:
            out.append(r)
    return out


def link_rate_problem(board, baud: int) -> str | None:
    """Why ``board`` cannot run the link at ``baud`` (one line naming the rates it can), or None.

    Too fast for the board's UART (its ``max_link_baud``), or more than :data:`REFUSE_ERROR` off.
    """
    baud = int(baud)
    if baud > int(board["board"]["max_link_baud"]):
        why = f"link baud {baud} is too fast for the {board.name}'s UART (max {board['board']['max_link_baud']})"
    else:
        try:
            r = uart_rate(board, baud)
        except WncsError as e:
            why = str(e)
        else:
            if abs(r.error) <= REFUSE_ERROR:
                return None
            why = (f"link baud {baud} is {100 * r.error:+.2f} % off on the {board.name} (its UART makes "
                   f"{r.actual:.0f}, {r.setting}), past the {100 * REFUSE_ERROR:g} % the generator accepts")
    good = ", ".join(f"{g.baud} ({100 * g.error:+.2f} %)" for g in good_rates(board)[:3])
    return f"{why}; set [link] baud in wncs.toml to one it makes within {100 * MAX_ERROR:g} %: {good}"


def check_link_rate(board, baud: int) -> UartRate:
    """The board's rate for ``baud``, or :class:`~wncs.errors.WncsError` with :func:`link_rate_problem`'s line."""
    why = link_rate_problem(board, baud)
    if why:
        raise WncsError(why)
    return uart_rate(board, baud)
