"""Board descriptions (``boards/*.toml``).

A board is one TOML file: MCU and clock, word size, PWM pin and resolution,
encoder pin, link and log UARTs, the tick source and its small board template
(``templates/boards/<template>.h.j2``). Adding a board is adding a file (and,
at most, a board template).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from wncs.assets import boards_dir
from wncs.errors import WncsError
from wncs.firmware.fixedpoint import micropython_word_bits
from wncs.registry import BoardKind, EncoderPull

__all__ = ["Board", "KINDS", "MPY_ARCHS", "load_board", "board_names"]

#: Target kinds (:class:`wncs.registry.BoardKind`): ``c`` (a PlatformIO project of the C runtime,
#: the default) and ``micropython`` (a MicroPython project, ``board.kind = "micropython"``).
KINDS = tuple(BoardKind)

_COMMON = {
    "board": ("name", "title", "mcu", "f_cpu", "word_bits", "flash_bytes", "sram_bytes", "io_volts", "max_link_baud"),
    "pins": ("pwm", "dir_a", "dir_b", "encoder", "pot", "led"),
    "pwm": ("bits",),
    "link": ("port",),
    "log": ("port", "baud"),
    "at": ("port",),
    "tick": ("source",),
}

#: kind -> section -> keys every board file of that kind must have.
_REQUIRED = {
    BoardKind.C: {**_COMMON, "board": _COMMON["board"] + ("template",), "platformio": ("platform", "board", "framework"),
          "toolchain": ("cc", "cflags")},
    BoardKind.MICROPYTHON: {**_COMMON, "micropython": ("port", "arch", "firmware", "ms_period", "small_int_bits"),
                    "pwm": ("bits", "output", "frequency_hz"), "encoder": ("method", "edge", "hard", "pull"),
                    "link": ("port", "uart", "tx_pin", "rx_pin", "rxbuf"), "at": ("port", "uart"),
                    "tick": ("source", "timer_id", "hard")},
}

#: mpy-cross -march values a MicroPython board may name.
MPY_ARCHS = ("x86", "x64", "armv6", "armv6m", "armv7m", "armv7em", "armv7emsp", "armv7emdp", "xtensa", "xtensawin",
             "rv32imc", "rv64imc")


@dataclass(frozen=True)
class Board:
    """A parsed, validated board file."""

    name: str
    data: dict
    path: Path
    #: How the user named it (``uno`` or ``./myboard.toml``): what a regenerate command repeats.
    spec: str = ""

    @property
    def kind(self) -> BoardKind:
        """``c`` (PlatformIO project) or ``micropython`` (MicroPython project)."""
        return BoardKind(self.data["board"].get("kind", BoardKind.C))

    @property
    def word_bits(self) -> int:
        return int(self.data["board"]["word_bits"])

    @property
    def pwm_max(self) -> int:
        """Largest PWM count (``2**bits - 1``)."""
        return (1 << int(self.data["pwm"]["bits"])) - 1

    def __getitem__(self, key):
        return self.data[key]


def board_names() -> list[str]:
    """Names of the boards that ship with wncs (``boards/*.toml``)."""
    return sorted(p.stem for p in boards_dir().glob("*.toml"))


def load_board(name: str) -> Board:
    """Load a shipped board by name, or a user's board file by path (``my/board.toml``).

    A value that ends in ``.toml`` or contains a path separator is a file path; anything else is
    the name of a shipped board.

    Raises
    ------
    WncsError
        Unknown board (listing the known ones), a missing or unreadable file, or a board file with
        a missing key or bad word size.
    """
    name = str(name)
    if name.endswith(".toml") or "/" in name or "\\" in name:
        path = Path(name).expanduser()
        if not path.is_file():
            raise WncsError(f"board file {path} not found; pass a board name ({', '.join(board_names())}) or the path of a board .toml")
        board_name = path.stem
    else:
        path = boards_dir() / f"{name}.toml"
        board_name = name
        if not path.is_file():
            raise WncsError(f"unknown board '{name}'; known boards: {', '.join(board_names())} "
                            f"(or pass the path of your own board file, e.g. --board ./myboard.toml)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise WncsError(f"{path}: not a text file (invalid UTF-8); a board file is TOML") from None
    except OSError as exc:
        raise WncsError(f"{path}: cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise WncsError(f"{path}: not valid TOML: {exc}") from None
    kind = data.get("board", {}).get("kind", BoardKind.C) if isinstance(data.get("board"), dict) else BoardKind.C
    kind = BoardKind.parse(kind, f"board.kind in {path}")
    for section, keys in _REQUIRED[kind].items():
        for key in keys:
            if not isinstance(data.get(section), dict) or key not in data[section]:
                raise WncsError(f"{path}: missing key {section}.{key} (needed by a board of kind {kind})")
    if kind is BoardKind.MICROPYTHON:
        mp = data["micropython"]
        if mp["arch"] not in MPY_ARCHS:
            raise WncsError(f"{path}: micropython.arch must be an mpy-cross -march value ({', '.join(MPY_ARCHS)})")
        period = mp["ms_period"]
        if not isinstance(period, int) or period < 1 << 16 or period & (period - 1):
            raise WncsError(f"{path}: micropython.ms_period must be the power of two at which time.ticks_ms() wraps (2^30 on rp2/esp32)")
        if data["pwm"]["output"] != "duty_u16":
            raise WncsError(f"{path}: pwm.output must be \"duty_u16\" (machine.PWM.duty_u16)")
        if data["encoder"]["method"] != "pin_irq" or data["encoder"]["edge"] not in ("rising", "falling"):
            raise WncsError(f"{path}: encoder.method must be \"pin_irq\" and encoder.edge \"rising\" or \"falling\"")
        EncoderPull.parse(data["encoder"]["pull"], f"encoder.pull in {path}")
        if data["log"]["port"] != "usb-repl":
            raise WncsError(f"{path}: log.port of a MicroPython board must be \"usb-repl\" (print() on the REPL)")
        sib = mp["small_int_bits"]
        if not isinstance(sib, int) or isinstance(sib, bool) or sib not in (31, 63):
            raise WncsError(f"{path}: micropython.small_int_bits must be 31 (a 32-bit port: rp2, esp32) or 63 (a 64-bit one)")
        want = micropython_word_bits(sib)
        if data["board"]["word_bits"] != want:
            raise WncsError(f"{path}: board.word_bits must be {want} on a MicroPython board with {sib}-bit small ints "
                            f"(its products must be small ints and its accumulator a 32-bit viper word)")
    if data["board"]["word_bits"] not in (16, 32):
        raise WncsError(f"{path}: board.word_bits must be 16 or 32")
    if not 8 <= int(data["pwm"]["bits"]) <= 16:
        raise WncsError(f"{path}: pwm.bits must be between 8 and 16")
    return Board(name=board_name, data=data, path=path, spec=name)
