"""``wncs faults``: sweep link faults over the emulated loop and tabulate (and plot) what they do.

See :mod:`wncs.sim.faults` for the axes and the metrics. Reproducible: the same seeds give the
same table.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from wncs.errors import WncsError
from wncs.registry import FIRMWARE_CONTROLLERS, FIRMWARE_DELAY_MODELS, ControllerKind, DelayModel, NetworkPreset, names

__all__ = ["register", "run", "DESCRIPTION"]

DESCRIPTION = ("Sweep frame loss, bit errors, outage length and delay spikes over the emulated loop (generated C "
               "nodes) and print IAE ratio, motor stops and wrong actuations for each; --plot draws them.")


def register(subparsers) -> None:
    """Add the ``faults`` sub-command."""
    p = subparsers.add_parser("faults", help="sweep link faults over the emulated loop (table and plot)",
                              description=DESCRIPTION)
    p.add_argument("--axes", default="loss,ber,outage,spikes", metavar="A,B",
                   help="which faults to sweep: loss, ber, outage, spikes (the link's; default all of them) and "
                        "sensor (the motor's own: a cut encoder wire, stuck encoder, blocked rotor, noise)")
    p.add_argument("--network", default=NetworkPreset.P2P.value, metavar="PRESET",
                   help=f"base network (default {NetworkPreset.P2P})")
    p.add_argument("--controller", default=ControllerKind.ADAPTIVE_SMITH.value, choices=names(FIRMWARE_CONTROLLERS))
    p.add_argument("--delay-model", default=DelayModel.DFR.value, choices=names(FIRMWARE_DELAY_MODELS), dest="delay_model")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="emulated seconds per run (default 20)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="first seed (default 0)")
    p.add_argument("--seeds", type=int, default=2, metavar="K", help="runs per point, seeds N..N+K-1 (default 2)")
    p.add_argument("--board", choices=("due", "uno"), default="due")
    p.add_argument("--design", metavar="design.json", help="design file (default: the thesis motor's design)")
    p.add_argument("--plot", metavar="out.png", help="write the figure to a PNG")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the sweep and print it."""
    from wncs.sim import faults
    from wncs.tools import faultplot
    from wncs.sim.network import network_from_spec

    axes = [a.strip() for a in args.axes.split(",") if a.strip()]
    sensor = "sensor" in axes
    axes = [a for a in axes if a != "sensor"]
    bad = [a for a in axes if a not in faults.AXES]
    if (not axes and not sensor) or bad:
        raise WncsError(f"--axes {args.axes!r}: choose from {', '.join(faults.AXES)} and sensor, comma separated")
    if sensor and args.duration < max(faults.SENSOR_STARTS) + 2.0:
        raise WncsError(f"--duration must be >= {max(faults.SENSOR_STARTS) + 2:g} s for the sensor axis "
                        f"(the last fault starts at {max(faults.SENSOR_STARTS):g} s)")
    if not (math.isfinite(args.duration) and 1.0 <= args.duration <= 600.0):
        raise WncsError(f"--duration must be in [1, 600] s (got {args.duration!r})")
    if args.seed < 0 or not 1 <= args.seeds <= 20:
        raise WncsError(f"--seed must be >= 0 and --seeds in 1..20 (got {args.seed}, {args.seeds})")
    if "+" in args.network:
        raise WncsError(f"--network {args.network!r}: give a base network without modifiers; the sweep adds them")
    network_from_spec(args.network)
    plot = None
    if args.plot is not None:
        plot = Path(args.plot)
        if plot.suffix.lower() != ".png" or plot.is_dir():
            raise WncsError(f"--plot {args.plot!r} must be a .png file name")
    if "outage" in axes and args.duration < faults.OUTAGE_START_S + 4.0:
        raise WncsError(f"--duration must be >= {faults.OUTAGE_START_S + 4:g} s for the outage axis "
                        f"(the outage starts at {faults.OUTAGE_START_S:g} s)")
    from wncs.design.pipeline import load_design

    design = load_design(args.design)
    seeds = tuple(range(args.seed, args.seed + args.seeds))
    points = faults.run_sweep(design, axes, base=args.network, seeds=seeds, duration=args.duration, board=args.board,
                              controller=args.controller, delay_model=args.delay_model) if axes else []
    spoints = faults.run_sensor_sweep(design, base=args.network, seeds=seeds, duration=args.duration, board=args.board,
                                      controller=args.controller, delay_model=args.delay_model) if sensor else []
    title = (f"{args.controller}" + (f" ({args.delay_model})" if ControllerKind(args.controller).predictor else "")
             + f" on {args.network}, {args.duration:g} s, seeds {seeds[0]}..{seeds[-1]}")
    if plot is not None and points:
        faultplot.plot_sweep(points, plot, title)
    if args.json:
        print(json.dumps({"title": title, "points": [p.to_dict() for p in points],
                          "sensor": [p.to_dict() for p in spoints]}))
        return 0
    print(f"fault sweep: {title}")
    if points:
        print(faults.format_table(points))
    if spoints:
        print(f"motor faults (the plant's interlock), {len(faults.SENSOR_STARTS)} start times x {len(seeds)} seeds, "
              f"board {args.board}:")
        print(faults.format_sensor_table(spoints))
    if plot is not None:
        print(f"plot: {plot}")
    sys.stdout.flush()
    return 0
