"""``wncs reproduce``: the thesis's tables and figures regenerated into a Markdown report.

Writes ``DIR/README.md`` with the thesis's values beside the recomputed ones
(PI gains of 2.6.3, Table 4.1, Table 4.3, Table 5.1, the delay margins), the
regenerated figures (scenario responses, fig. 4.9, Nyquist/polar plots) and
the scenario metrics table; see :mod:`wncs.tools.report`. A progress bar goes to
stderr (one updating line on a terminal, plain lines otherwise).
"""

from __future__ import annotations

from pathlib import Path

from wncs.design.pipeline import load_design
from wncs.errors import WncsError
from wncs.fileio import claim_folder

__all__ = ["register", "run", "DESCRIPTION"]

DESCRIPTION = ("Regenerate the thesis's tables (beside its printed values) and figures from the emulator "
               "and the analysis modules into DIR/README.md.")


def register(subparsers) -> None:
    """Add the ``reproduce`` sub-command."""
    p = subparsers.add_parser("reproduce", help="regenerate the thesis's tables and figures into a report",
                              description=DESCRIPTION)
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for README.md and the PNGs")
    p.add_argument("--quick", action="store_true",
                   help="a subset of the scenarios, 2 s per setpoint level (a smoke run)")
    p.add_argument("--design", metavar="design.json", help="design file (default: the thesis motor's design)")
    p.add_argument("--board", choices=("due", "uno"), default="due", help="board the emulator runs (default: due)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Write the report; print its path.

    Returns
    -------
    int
        0 (bad input raises :class:`~wncs.errors.WncsError`: one line, exit 2).
    """
    out = Path(args.output)
    if not args.output.strip():
        raise WncsError("-o needs a folder name")
    if out.exists() and not out.is_dir():
        raise WncsError(f"-o {args.output}: is a file; give a folder")
    # deferred: the report pulls in matplotlib, python-control and the emulator (2-4 s measured), not needed by `wncs --help`
    from wncs.tools.report import MANIFEST, reproduce

    claim_folder(out, MANIFEST, "wncs reproduce")  # a foreign folder fails now, before the design is loaded

    design = load_design(args.design)
    res = reproduce(out, quick=args.quick, design=design, board=args.board)
    print(f"wrote {res.readme} ({len(res.figures)} figures, {len(res.metrics)} scenarios, {res.seconds:.1f} s)")
    return 0
