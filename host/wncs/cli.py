"""The ``wncs`` and ``gen-firmware`` command lines.

Each sub-command lives in its own module under :mod:`wncs.commands` and
exposes ``register(subparsers)``; this module only dispatches and turns
:class:`~wncs.errors.WncsError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from wncs import __version__
from wncs.commands import gen_firmware
from wncs.errors import WncsError

__all__ = ["main", "gen_firmware_main", "COMMANDS"]

#: Sub-command modules, in the order ``wncs --help`` lists them.
COMMANDS = [
    "identify",
    "design",
    "delay_model",
    "rtt_estimate",
    "margins",
    "gen_firmware",
    "simulate",
    "faults",
    "reproduce",
    "hc05",
    "keygen",
    "serial_tools",
]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line and exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="wncs", description="Wireless networked DC-motor speed control toolchain.")
    parser.add_argument("--version", action="version", version=f"wncs {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"wncs.commands.{name}").register(sub)
    return parser


def _run(parser: argparse.ArgumentParser, argv) -> int:
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        rc = func(args)
    except WncsError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    return int(rc or 0)


def main(argv=None) -> int:
    """Entry point of ``wncs``."""
    return _run(build_parser(), argv)


def gen_firmware_main(argv=None) -> int:
    """Entry point of ``gen-firmware`` (the same as ``wncs gen-firmware``)."""
    parser = _Parser(prog="gen-firmware", description=gen_firmware.DESCRIPTION)
    gen_firmware.add_arguments(parser)
    parser.set_defaults(func=gen_firmware.run)
    return _run(parser, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
