"""The wiring table of a generated project's README (pins of the board file, the L293D, HC-020K, HC-05).

Shared by the C and the MicroPython renderers: the same rows for every board, from its board file.
"""

from __future__ import annotations

from wncs.firmware.boards import Board
from wncs.registry import Role, SetpointSource

__all__ = ["wiring"]


def wiring(board: Board, role: Role, baud: int, pot_full: float, log_soft_pin: bool = False) -> tuple[list, list]:
    """The wiring table of a project README: (signal, pin, connect to) rows, and notes.

    ``log_soft_pin``: the role logs on a SoftwareSerial TX pin (a row for it).
    """
    p = board["pins"]
    link = board["link"]
    rows, notes = [], []
    five_volt = float(board["board"]["io_volts"]) >= 4.5
    to_hc05 = "HC-05 RXD (through a 1k/2k divider: the HC-05 is a 3.3 V part)" if five_volt else "HC-05 RXD (direct: both 3.3 V)"
    motor = role.motor
    if motor:
        rows += [
            ("PWM (speed)", p["pwm"], "L293D EN1 (pin 1); a 10k pull-down keeps the motor off while the board resets"),
            ("direction A", p["dir_a"], "L293D IN1 (pin 2)"),
            ("direction B", p["dir_b"], "L293D IN2 (pin 7)"),
            ("encoder", p["encoder"], "HC-020K D0 (20-slot disc)" if five_volt else
             "HC-020K D0 through a 10k/20k divider (the module outputs 5 V; the Due's pins are 3.3 V only)"),
        ]
    if role.link:
        rows += [
            (f"link TX ({link['port']})", link.get("tx_pin", "TX"), to_hc05),
            (f"link RX ({link['port']})", link.get("rx_pin", "RX"), "HC-05 TXD"),
        ]
        notes.append(f"HC-05 at {baud} baud, 8N1 (configure it with the hc05-at role and `wncs hc05 configure`); "
                     "one module master, the other slave, bound to each other (thesis 3.9.3).")
        if board.name == "uno":
            notes.append("The Uno's only hardware UART carries the link: unplug the HC-05 from pins 0/1 while uploading.")
    if role is Role.HC05_AT:
        at = board["at"]
        if at["port"] == "soft":
            rows += [("to HC-05 RXD", at["soft_tx_pin"], to_hc05), ("from HC-05 TXD", at["soft_rx_pin"], "HC-05 TXD")]
        else:
            rows += [(f"{at['port']} TX", link.get("tx_pin", "TX"), to_hc05), (f"{at['port']} RX", link.get("rx_pin", "RX"), "HC-05 TXD")]
        rows.append(("HC-05 EN/KEY", "3.3V", "hold high (or the button pressed) at power-up for AT mode (thesis 3.9.2)"))
    if log_soft_pin:
        rows.append(("log TX (SoftwareSerial)", board["log"]["soft_tx_pin"], "RX of a USB-serial adapter (3.3/5 V TTL), for `wncs monitor`"))
    if role.loop:
        vref = "5 V" if five_volt else "3.3 V (not 5 V)"
        rows.append(("setpoint pot", p["pot"], f"wiper, pot between {vref} and GND (-> 0..{pot_full:g} rps) with --setpoint {SetpointSource.POT}"))
    if motor:
        rows.append(("motor supply", "-", "L293D VCC2 (pin 8) from the motor supply; L293D VCC1 (pin 16) from 5 V"))
    if rows:
        rows.append(("GND", "GND", "common ground of the board, L293D, HC-020K and HC-05"))
    return rows, notes
