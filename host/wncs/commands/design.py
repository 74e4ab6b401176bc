"""``wncs design``: run the design pipeline and write ``design.json``.

By default the PI loop is tuned for the plant it is given (a phase-margin
target, :mod:`wncs.design.tune`); ``--gains thesis`` keeps the thesis's
Kp = 1.69, Ki = 7.44 and ``--gains root-locus`` uses its z-plane root locus.
Before anything is written the design is rendered into every firmware
variant's fixed-point header (:func:`wncs.firmware.fixeddesign.check_design`), so a
design that ``gen-firmware`` would refuse is never written.
"""

from __future__ import annotations

import math
from pathlib import Path

from wncs.design.config import GAINS_CHOICES, apply_gains_choice, load_config
from wncs.design.pipeline import build_design, summary
from wncs.errors import WncsError
from wncs.fileio import atomic_write_json, read_json
from wncs.registry import LinkAuth

__all__ = ["register", "run"]


def register(sub):
    p = sub.add_parser(
        "design",
        help="design the discrete PI, delay model and Smith predictor; write design.json",
        description="Discretise the plant, tune the PI controller for it (phase-margin target, default 60 deg), "
        "design the delay model, analyse the margins and write everything the firmware generator needs. "
        "Without --config and --plant the thesis motor is used.",
    )
    p.add_argument("--config", metavar="wncs.toml", help="project file (default: built-in thesis-motor project)")
    p.add_argument("--plant", metavar="plant.json", help="identified plant from `wncs identify` (overrides [plant])")
    p.add_argument("--gains", choices=GAINS_CHOICES,
                   help="tuner (default: tune for the plant), root-locus (thesis 2.6.3.2) or thesis (Kp 1.69, Ki 7.44)")
    p.add_argument("--phase-margin", type=float, metavar="DEG", dest="phase_margin",
                   help="tuner: target phase margin in degrees (default controller.phase_margin_deg = 60)")
    p.add_argument("--crossover", type=float, metavar="RAD_S",
                   help="tuner: gain crossover in rad/s (default: chosen from the plant, Ts and the round trip)")
    p.add_argument("-o", "--output", required=True, metavar="design.json", help="where to write the design")
    p.add_argument("--key", metavar="FILE", help="the pair's key file of an authenticated link (default: the design's "
                   "name with .key, beside it); made if it does not exist, kept if it does")
    p.add_argument("--force", action="store_true", help="write a design whose adaptive predictor is not robustly "
                   "stable over delay.rtt_range_s (with a warning) instead of refusing it")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print the summary")
    p.set_defaults(func=run)


def _apply_flags(cfg: dict, args) -> dict:
    apply_gains_choice(cfg, args.gains)
    if args.phase_margin is not None:
        if not (math.isfinite(args.phase_margin) and 1 <= args.phase_margin <= 89):
            raise WncsError(f"--phase-margin must be between 1 and 89 degrees (got {args.phase_margin:g})")
        cfg["controller"]["phase_margin_deg"] = float(args.phase_margin)
    if args.crossover is not None:
        if not (math.isfinite(args.crossover) and args.crossover > 0):
            raise WncsError(f"--crossover must be a frequency > 0 rad/s (got {args.crossover:g})")
        cfg["controller"]["crossover_rad_s"] = float(args.crossover)
    if (args.phase_margin is not None or args.crossover is not None) and cfg["controller"]["design"] != "tuner":
        raise WncsError(f"--phase-margin and --crossover are tuner targets; controller.design is "
                        f"{cfg['controller']['design']!r} (drop --gains or use --gains tuner)")
    return cfg


def run(args) -> int:
    from wncs.firmware.fixeddesign import check_design  # deferred: scipy, 0.7-1.5 s measured, not needed by `wncs --help`

    out = Path(args.output)
    if out.is_dir():
        raise WncsError(f"-o {out} is a folder; give a file name such as design.json")
    cfg = _apply_flags(load_config(args.config), args)
    plant = read_json(args.plant, "plant file") if args.plant else None
    if plant is not None and not isinstance(plant, dict):
        raise WncsError(f"plant file {args.plant} is not a JSON object; write one with `wncs identify`")
    design = build_design(cfg, plant, args.plant, force=args.force)
    check_design(design)
    key_note = _pair_key(design, out, args.key)
    atomic_write_json(out, design)
    if not args.quiet:
        print(summary(design))
        print(f"wrote {out}")
        if key_note:
            print(key_note)
    return 0


def _pair_key(design: dict, out: Path, key_path: str | None) -> str | None:
    """An authenticated link's key file: made beside the design (or at --key) if it does not exist, kept if it
    does (boards built with it keep talking to each other); never inside the design, which may be shared."""
    from wncs.firmware.linkauth import generate_key, key_id, read_key, write_key

    if design["link"].get("auth", LinkAuth.NONE) == LinkAuth.NONE:
        if key_path is not None:
            raise WncsError(f"--key {key_path}: the design's link is not authenticated (link.auth = none); omit --key")
        return None
    path = Path(key_path) if key_path is not None else out.with_suffix(".key")
    if path.exists():
        return f"kept the pair's key {path} (id {key_id(read_key(path))}): build both boards with it"
    write_key(path, generate_key())
    return (f"wrote the pair's key {path} (id {key_id(read_key(path))}, mode 0600): build both boards with it "
            "(gen-firmware --design ... picks it up); keep it private, share the design alone")
