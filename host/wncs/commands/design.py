"""``wncs design``: run the design pipeline and write ``design.json``."""

from __future__ import annotations

from wncs.design.config import load_config
from wncs.design.pipeline import build_design, summary
from wncs.errors import WncsError
from wncs.fileio import atomic_write_json, read_json


def register(sub):
    p = sub.add_parser(
        "design",
        help="design the discrete PI, delay model and Smith predictor; write design.json",
        description="Discretise the plant, design the PI controller and the delay model, analyse the margins "
        "and write everything the firmware generator needs. Without --config the thesis motor is used.",
    )
    p.add_argument("--config", metavar="wncs.toml", help="project file (default: built-in thesis-motor project)")
    p.add_argument("--plant", metavar="plant.json", help="identified plant from `wncs identify` (overrides [plant])")
    p.add_argument("-o", "--output", required=True, metavar="design.json", help="where to write the design")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print the summary")
    p.set_defaults(func=run)


def run(args) -> int:
    cfg = load_config(args.config)
    plant = read_json(args.plant, "plant file") if args.plant else None
    if plant is not None and not isinstance(plant, dict):
        raise WncsError(f"plant file {args.plant} is not a JSON object; write one with `wncs identify`")
    design = build_design(cfg, plant, args.plant)
    atomic_write_json(args.output, design)
    if not args.quiet:
        print(summary(design))
        print(f"wrote {args.output}")
    return 0
