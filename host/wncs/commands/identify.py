"""``wncs identify``: fit the motor's transfer function from a logged experiment (thesis 2.4).

Fits first- and second-order continuous models (:func:`wncs.design.ident.tfest`),
estimates the input delay unless ``--no-input-delay``, picks the order by the lowest BIC
(``--order-rule thesis``: section 2.4.10) unless ``--order`` is given,
prints a short summary and writes ``plant.json`` (docs/formats.md).
``--simulate-thesis DIR`` writes thesis-like example data instead.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from wncs.commands import positive_int
from wncs.design.iddata import PAIRINGS, ident_header
from wncs.registry import OrderRule
from wncs.errors import WncsError
from wncs.fileio import atomic_write_json, atomic_write_text

__all__ = ["register", "run", "add_arguments", "DESCRIPTION"]

DESCRIPTION = "Identify the motor's transfer function from a CSV experiment and write plant.json."


def add_arguments(p):
    """Add the ``identify`` options to parser ``p``."""
    p.add_argument("data", nargs="?", metavar="DATA.csv",
                   help="experiment CSV: time (ms or s), input (PWM counts), output (rps or rpm)")
    p.add_argument("--validate", metavar="VAL.csv", help="independent validation experiment (same columns)")
    p.add_argument("--order", type=int, choices=(1, 2), help="model order (default: fit both, choose by --order-rule)")
    p.add_argument("--order-rule", choices=tuple(OrderRule), type=OrderRule, default=OrderRule.BIC, dest="order_rule",
                   help="how the order is chosen: bic (the lowest Bayesian information criterion, default) or "
                        "thesis (2.4.10: fits within 2 points -> the lower order)")
    p.add_argument("--time-col", metavar="C", help="name of the time column")
    p.add_argument("--input-col", metavar="C", help="name of the input (PWM) column")
    p.add_argument("--output-col", metavar="C", help="name of the output (speed) column")
    p.add_argument("--output-units", choices=("rps", "rpm", "rad/s"), dest="output_units",
                   help="unit of the output (speed) column (default: from the column name, rps if it names none)")
    p.add_argument("--slots", type=positive_int, help="encoder slots per revolution: converts a counts column to rps "
                   "(default: the file's #wncs-ident slots=)")
    p.add_argument("--pairing", choices=PAIRINGS, help="how each row pairs duty and speed: same-tick (the duty and "
                   "the counts of one tick: the ident sketch, `wncs capture`) or next-tick (the speed measured, then "
                   "the row's duty applied: the thesis logger) (default: the file's #wncs-ident line, else next-tick)")
    p.add_argument("--input-delay", action="store_true", default=True,
                   help="estimate an input (transport) delay, fractional samples allowed (the default)")
    p.add_argument("--no-input-delay", action="store_false", dest="input_delay",
                   help="fit without an input delay")
    p.add_argument("--sensor", choices=("average", "sample"), default="average",
                   help="output is the speed averaged over each period (encoder counts, default) "
                        "or sampled at the instants")
    p.add_argument("-o", "--output", metavar="plant.json", default="plant.json",
                   help="where to write the model (default: plant.json)")
    p.add_argument("--simulate-thesis", metavar="DIR",
                   help="write thesis-like ident.csv and val.csv into DIR (no motor needed) and stop")
    p.add_argument("--seed", type=int, default=0, help="seed of --simulate-thesis (default 0)")


def register(subparsers):
    """Add ``wncs identify`` to the ``wncs`` sub-commands."""
    p = subparsers.add_parser("identify", help="fit the motor model from data (thesis 2.4)",
                              description=DESCRIPTION)
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def _write_experiment_csv(path, exp):
    lines = [ident_header("next-tick"), "time_ms,pwm,rps"]   # the thesis logger's pairing (simulate_experiment)
    for t, u, y in zip(exp.t, exp.duty, exp.rps):
        lines.append(f"{int(round(t * 1000))},{int(u)},{y:g}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def _simulate_thesis(args):
    from wncs.sim.plant import thesis_like_datasets  # deferred: scipy, 0.7-1.5 s measured, not needed by `wncs --help`

    if args.data:
        raise WncsError("give either DATA.csv or --simulate-thesis DIR, not both")
    out = Path(args.simulate_thesis)
    if out.exists() and not out.is_dir():
        raise WncsError(f"--simulate-thesis {out} is a file; give a directory")
    ident, val = thesis_like_datasets(seed=args.seed)
    _write_experiment_csv(out / "ident.csv", ident)
    _write_experiment_csv(out / "val.csv", val)
    print(f"wrote {out / 'ident.csv'} ({ident.t.size} samples) and {out / 'val.csv'} ({val.t.size} samples), "
          "20 ms, from G(s) = 4.159/(s + 3.888) with a 20-slot encoder")
    print(f"try: wncs identify {out / 'ident.csv'} --validate {out / 'val.csv'} -o plant.json")
    return 0


def _describe(model):
    from wncs.design.ident import Z95  # deferred with the module: see run

    out = model.units.get("output", "rps")
    u = model.uncertainty

    def pm(name, scale=1.0):
        return f" +- {Z95 * u[name] * scale:.2g}" if name in u else ""

    s = f"{model}  [{model.units.get('input', 'pwm')} -> {out}]"
    if model.order == 1:
        s += f"\n    K = {model.gain:.5g}{pm('gain')} {out}/count, tau = {model.time_constant:.4g}{pm('time_constant')} s"
    else:
        poles = ", ".join(f"{p:.4g}" for p in model.poles)
        s += f"\n    K = {model.gain:.5g}{pm('gain')} {out}/count, poles {poles} rad/s"
    if model.input_delay or "input_delay" in u:
        s += f", input delay {model.input_delay * 1000:.3g}{pm('input_delay', 1000)} ms"
    if u:
        s += " (+- : 95 % intervals, from the fit's residuals taken as white)"
    if out != "rps":
        r = model.in_units("rps")
        s += f"\n    in rps: {r}"
        if r.order == 1:
            s += f"  (K = {r.gain:.5g} rps/count)"
    return s


def run(args) -> int:
    """Run ``wncs identify``; returns the exit code."""
    from wncs.design import ident  # deferred: scipy, 0.7-1.5 s measured, not needed by `wncs --help`

    if args.simulate_thesis:
        return _simulate_thesis(args)
    if not args.data:
        raise WncsError("missing DATA.csv; give an experiment CSV, or --simulate-thesis DIR for example data")
    out_path = Path(args.output)
    if out_path.is_dir():
        raise WncsError(f"-o {out_path} is a directory; give a file name such as plant.json")
    if out_path.exists() and not out_path.is_file():
        # an atomic write renames over the target: never replace a device or a pipe
        raise WncsError(f"-o {out_path} is not a regular file; give a file name such as plant.json")
    cols = dict(time_col=args.time_col, input_col=args.input_col, output_col=args.output_col,
                output_units=args.output_units, slots=args.slots, pairing=args.pairing)
    data = ident.load_csv(args.data, **cols)
    val = ident.load_csv(args.validate, **cols) if args.validate else None
    if val is not None and val.units["input"] != data.units["input"]:
        raise WncsError(f"{val.source}: input is in {val.units['input']} but {data.source}'s is in "
                        f"{data.units['input']}; log both experiments the same way")
    print(f"{data.source}: {len(data)} samples every {data.ts * 1000:.4g} ms; time stamps in "
          f"{data.time_unit_detected} ({data.time_unit_reason}); columns {data.names['time']}, "
          f"{data.names['input']} ({data.units['input']}), {data.names['output']} ({data.units['output']})")
    print(f"  speed unit {data.units['output']}: {data.output_unit_reason}")
    print(f"  pairing {data.pairing}: {data.pairing_reason}")
    if val is not None:
        print(f"{val.source}: {len(val)} samples every {val.ts * 1000:.4g} ms; time stamps in "
              f"{val.time_unit_detected} ({val.time_unit_reason})")
    if np.ptp(data.u) == 0:
        print(f"note: the input of {data.source} is constant (a single step): the gain comes from the level, "
              "and an input delay cannot be identified")
    orders = [args.order] if args.order else [1, 2]
    models = [ident.tfest(data, order=o, input_delay=args.input_delay, sensor=args.sensor) for o in orders]
    fits = ident.candidate_fits(models, val)
    if len(models) > 1:
        chosen, table = ident.select_order(models, val, args.order_rule)
        print(table)
    else:
        chosen = models[0]
        kind = "validation" if val is not None else "estimation"
        print(f"order {chosen.order}: fit {fits[0][1]:.2f} % ({kind}), {chosen.fit_percent:.2f} % (estimation)")
    fit = dict((id(m), f) for m, f in fits)[id(chosen)]
    print(f"chosen: order {chosen.order}, fit {fit:.2f} % ({'validation' if val is not None else 'estimation'})")
    print("    " + _describe(chosen))
    doc = ident.to_plant_json(chosen, validation_fit=fit if val is not None else None, candidates=fits,
                              validation_source=val.source if val is not None else None)
    atomic_write_json(out_path, doc)
    print(f"wrote {out_path}")
    # after the model is written: a run that fails says one line, its error
    for w in data.warnings + (val.warnings if val is not None else []) + ident.plausibility(chosen, data):
        print(f"wncs identify: warning: {w}", file=sys.stderr)
    return 0
