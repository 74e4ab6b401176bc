"""``wncs delay-model``: the discrete delay model G_d(z) the Smith predictor runs (thesis 4.5, eq. 4.12/4.19/4.20)."""

from __future__ import annotations

import json

from wncs.design.config import load_config
from wncs.errors import WncsError
from wncs.registry import DelayModel

__all__ = ["register", "run", "difference_equation"]

DESCRIPTION = (
    "Print the Tustin-discretised delay model G_d(z) (coefficients of z^0, z^-1, ...; "
    "exact = ring buffer with linear interpolation) for a delay tau and sampling period ts."
)


#: The delays and sampling periods the command takes (s): the design's delay range, and sampling periods from
#: 0.1 ms to 10 s (the boards run 1..255 ms); beyond them the Tustin coefficients are not finite numbers.
MAX_TAU_S = 10.0
MIN_TS_S = 1e-4
MAX_TS_S = 10.0


def register(subparsers) -> None:
    p = subparsers.add_parser("delay-model", help="discrete delay model G_d(z) for a delay tau", description=DESCRIPTION)
    p.add_argument("--kind", required=True, type=str.lower, choices=DelayModel.values(), help="delay model (Table 4.2, or exact)")
    p.add_argument("--order", type=int, choices=(1, 2), default=None, help="Pade order (pade only; default 2)")
    p.add_argument("--tau", required=True, type=float, metavar="S", help="round-trip delay in s (>= 0)")
    p.add_argument("--ts", type=float, default=None, metavar="S", help="sampling period in s (default: the project's sampling.ts, 0.02)")
    p.add_argument("--json", action="store_true", help='print {"num": [...], "den": [...]}')
    p.set_defaults(func=run)


def _term(coef: float, sym: str, first: bool) -> str:
    sign = "-" if coef < 0 else "+"
    mag = f"{abs(coef):.10g}*{sym}"
    return (("-" if sign == "-" else "") + mag) if first else f" {sign} {mag}"


def difference_equation(num, den) -> str:
    """``y[k] = sum b_j u[k-j] - sum a_j y[k-j]`` for ``den[0] = 1``, zero terms dropped."""
    def idx(j):
        return "k" if j == 0 else f"k-{j}"

    out = "y[k] = "
    first = True
    for j, b in enumerate(num):
        if b != 0:
            out += _term(float(b), f"u[{idx(j)}]", first)
            first = False
    for j, a in enumerate(den[1:], 1):
        if a != 0:
            out += _term(-float(a), f"y[{idx(j)}]", first)
            first = False
    return out if not first else out + "0"


def run(args) -> int:
    ts = args.ts
    if ts is None:
        ts = load_config()["sampling"]["ts"]
    if not 0 <= args.tau <= MAX_TAU_S:
        raise WncsError(f"--tau must be a delay of 0..{MAX_TAU_S:g} s (got {args.tau!r})")
    if not MIN_TS_S <= ts <= MAX_TS_S:
        raise WncsError(f"--ts must be a sampling period of {MIN_TS_S:g}..{MAX_TS_S:g} s (got {ts!r})")
    if args.order is not None and args.kind != DelayModel.PADE:
        raise WncsError(f"--order applies only to --kind {DelayModel.PADE} (got --kind {args.kind}); omit --order")
    from wncs.design import delay  # deferred: scipy, 0.7-1.5 s measured, not needed by `wncs --help`

    num, den = delay.discrete(args.kind, args.tau, ts, args.order)
    if args.json:
        print(json.dumps({"num": [float(x) for x in num], "den": [float(x) for x in den]}))
        return 0
    what = "ring buffer, linear interpolation" if args.kind == DelayModel.EXACT else "Tustin"
    name = args.kind + (f" order {args.order or 2}" if args.kind == DelayModel.PADE else "")
    print(f"# G_d(z) for {name}, tau = {args.tau:g} s, ts = {ts:g} s ({what}); u = input, y = delayed output")
    print(difference_equation(num, den))
    return 0
