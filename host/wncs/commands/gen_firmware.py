"""``gen-firmware`` / ``wncs gen-firmware``: write a complete PlatformIO project for one node.

The variant flags are not argparse ``choices``: :func:`wncs.firmware.request.precheck` rejects a
bad value with a message that says what the firmware realises (``--delay-model marshall``: "the
firmware realises exact, pade, dfr"); the help lists the registry's names.
"""

from __future__ import annotations

import sys

from wncs.design.pipeline import builtin_design_note, load_design
from wncs.errors import WncsError
from wncs.firmware.boards import board_names
from wncs.registry import FIRMWARE_CONTROLLERS, FIRMWARE_DELAY_MODELS, LOOP_ROLES, LinkAuth, Role, SetpointSource

__all__ = ["DESCRIPTION", "add_arguments", "register", "run"]

DESCRIPTION = (
    "Render a design into a complete PlatformIO project (fixed-point C difference equations, "
    "link protocol, board layer, sketch) for one board and node role."
)


def _names(variants) -> str:
    return ", ".join(variants)


def add_arguments(p):
    p.add_argument("--board", required=True, metavar="BOARD", help=f"target board: {', '.join(board_names())}, or the path of your own board file (BOARD.toml)")
    p.add_argument("--role", required=True, help=f"node role: {_names(Role)}")
    p.add_argument("--design", metavar="design.json", help="design from `wncs design` (default: the thesis motor's built-in design)")
    p.add_argument("--controller", help=f"{_names(FIRMWARE_CONTROLLERS)} (roles {_names(LOOP_ROLES)}; default: from the design)")
    p.add_argument("--delay-model", dest="delay_model", help=f"{_names(FIRMWARE_DELAY_MODELS)} (Smith predictor roles; default: from the design)")
    p.add_argument("--delay", type=str, help="classical Smith predictor's fixed delay in s (default: smith.tau_fixed of the design)")
    p.add_argument("--setpoint", help=f"setpoint source: {_names(SetpointSource)} (default: {SetpointSource.PROFILE})")
    p.add_argument("--key", metavar="FILE", help="the pair's key file for a design with an authenticated link "
                   "(default: the design's .key beside it, written by `wncs design`; `wncs keygen` makes one)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="project folder to write (created; unchanged files are not rewritten)")
    p.add_argument("--report", action="store_true", help="print the fixed-point quantisation report (always stored in the project)")


def _key(args, design: dict) -> bytes | None:
    """The pair's key: --key, else the design's own key file (design.key beside design.json) if the design's
    link is authenticated; a --key for a design whose link is not is refused (it would protect nothing)."""
    from pathlib import Path

    from wncs.firmware.linkauth import read_key
    from wncs.firmware.protocol import protocol_for

    tagged = bool(protocol_for(design).tag)
    if args.key is not None:
        if not tagged:
            raise WncsError(f"--key {args.key}: the design's link is not authenticated (link.auth = "
                            f"{design.get('link', {}).get('auth', LinkAuth.NONE)}), so the key would protect nothing; "
                            f"set [link] auth = \"{LinkAuth.CHASKEY12_32}\" and run `wncs design` again, or omit --key")
        return read_key(args.key)
    if tagged and args.design is not None:
        beside = Path(args.design).with_suffix(".key")
        if beside.is_file():
            return read_key(beside)
    return None


def register(sub):
    p = sub.add_parser("gen-firmware", help="generate a PlatformIO firmware project", description=DESCRIPTION)
    add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    # deferred: the generator pulls in scipy (0.7-1.5 s measured), which `wncs --help` (it registers every command) does not need
    from wncs.firmware.project import generate
    from wncs.firmware.request import BUILTIN_DESIGN, GenOptions, precheck

    delay = None
    if args.delay is not None:
        try:
            delay = float(args.delay)
        except ValueError:
            raise WncsError(f"--delay must be a number of seconds (got {args.delay!r})") from None
    opts = GenOptions(
        board=args.board,
        role=args.role,
        controller=args.controller,
        delay_model=args.delay_model,
        delay=delay,
        setpoint=args.setpoint,
    )
    precheck(opts)  # flags first: a typo fails before the design is computed
    design = load_design(args.design)
    key = _key(args, design)
    result = generate(design, opts, args.output, args.design if args.design is not None else BUILTIN_DESIGN, key)
    if args.design is None:   # after the work: an error stays the one line it is
        print(builtin_design_note("gen-firmware"), file=sys.stderr)
    print(result.summary())
    if args.report:
        print(result.report)
    return 0
