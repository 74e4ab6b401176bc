"""``wncs margins``: phase margin against delay and the delay margin (thesis Table 5.1).

Loops (``--loop``):

- ``plant``: ``G(s)`` alone, as in thesis chapter 5 (eq. 5.14, Table 5.1);
- ``pi``: continuous ``(kp + ki/s) G(s)``;
- ``pi-discrete``: ``C(z) = kp + ki Ts/(1 - z^-1)`` with the ZOH plant, its
  speed sampled at the tick (the thesis's loop); the delay margin is also found
  exactly from the closed-loop poles of the fractional-delay ZOH model;
- ``pi-encoder``: the loop the node closes, the same ``C(z)`` on the encoder's
  mean speed over each period (:mod:`wncs.design.trueloop`; the margins
  ``wncs design`` reports), its exact delay margin likewise.

The plant comes from ``--plant plant.json`` (keys ``num``, ``den``, its
``units.output`` converted to rps as ``wncs design`` does), else from
``--design design.json`` (``plant.num``/``plant.den``), else from the project
config (``[plant] file`` or ``num``/``den`` in ``output_units``). Gains and
``Ts`` come from the design file if given, else the config: its ``controller.kp``/``ki``
with ``controller.design = "gains"``, else the gains ``wncs design`` chooses for it (the
tuner or the root locus, run for the plant analysed). The plant's dead
time (``input_delay``) is part of every loop: the delays in the table and the
delay margin are the *added* loop delay, beyond it.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from wncs.design.config import load_config
from wncs.design.pipeline import plant_from_json, build_design, resolve_plant
from wncs.errors import WncsError
from wncs.fileio import read_json
from wncs.registry import Discretisation, OpenLoop, names

__all__ = ["register", "run", "parse_delays", "TABLE_5_1_DELAYS"]

#: Delays of thesis Table 5.1 (s).
TABLE_5_1_DELAYS = (0.0, 0.04, 0.12, 0.18, 0.24, 0.3, 0.4, 0.6, 1.0, 2.0)



def register(subparsers) -> None:
    """Add the ``margins`` sub-command to ``subparsers``."""
    p = subparsers.add_parser(
        "margins",
        help="phase margin vs delay and delay margin (thesis Table 5.1)",
        description="Phase margin of L(s)e^(-s tau) for each delay, and the delay margin (thesis ch. 5).",
    )
    p.add_argument("--plant", metavar="plant.json", help="plant model (keys num, den)")
    p.add_argument("--design", metavar="design.json", help="design file (plant, ts, controller kp/ki)")
    p.add_argument("--config", metavar="wncs.toml", help="project config (default: built-in thesis motor)")
    p.add_argument("--delays", metavar="S,S,...", help="delays in s, comma separated (default: those of Table 5.1)")
    p.add_argument("--loop", choices=names(OpenLoop), default=OpenLoop.PLANT.value,
                   help=f"open loop analysed (default: {OpenLoop.PLANT})")
    p.add_argument("--plot", metavar="DIR", help="write Nyquist/polar PNGs (fig. 5.1-5.11) to DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=run)


def parse_delays(text: str) -> list[float]:
    """Parse ``--delays``: comma-separated seconds, each finite and >= 0."""
    items = [t.strip() for t in text.split(",")]
    if not text.strip() or any(not t for t in items):
        raise WncsError(f"--delays {text!r} has an empty entry; give seconds separated by commas, e.g. 0,0.04,0.12")
    out = []
    for t in items:
        try:
            v = float(t)
        except ValueError:
            raise WncsError(f"--delays: {t!r} is not a number; give seconds separated by commas, e.g. 0,0.04,0.12") from None
        if not math.isfinite(v) or v < 0:
            raise WncsError(f"--delays: {t!r} must be a finite number of seconds >= 0")
        out.append(v)
    return out


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _poly(obj, key, where):
    if key not in obj:
        raise WncsError(f"{where}: missing key {key}; give the coefficients as a list of numbers, descending powers of s")
    v = obj[key]
    if not isinstance(v, list) or not v or not all(_number(x) for x in v):
        raise WncsError(f"{where}: {key} must be a non-empty list of finite numbers (got {v!r})")
    if v[0] == 0:
        raise WncsError(f"{where}: {key} must not start with 0 (highest-power coefficient)")
    return [float(x) for x in v]


def _plant_from(obj, where, converted=False):
    """``(num, den, input_delay)`` in rps; ``converted``: already in rps (a design's plant)."""
    if not isinstance(obj, dict):
        raise WncsError(f"{where} must be a JSON object with keys num and den")
    num, den = _poly(obj, "num", where), _poly(obj, "den", where)
    if len(num) > len(den):
        raise WncsError(f"{where}: num has more coefficients than den; the plant must be proper")
    if converted:
        theta = obj.get("input_delay", 0.0)
        if not _number(theta) or theta < 0:
            raise WncsError(f"{where}: input_delay must be a number of seconds >= 0 (got {theta!r})")
        return num, den, float(theta)
    num, den, theta, _ = plant_from_json(obj, where)
    return num, den, theta


def _design_value(design, section, key, path, positive=False):
    obj = design if section is None else design.get(section)
    name = key if section is None else f"{section}.{key}"
    if section is not None and not isinstance(obj, dict):
        raise WncsError(f"design file {path}: missing object {section}; re-run wncs design")
    if key not in obj:
        raise WncsError(f"design file {path}: missing key {name}; re-run wncs design")
    v = obj[key]
    if not _number(v) or v < 0 or (positive and v == 0):
        raise WncsError(f"design file {path}: {name} must be a finite number {'> 0' if positive else '>= 0'} (got {v!r})")
    return float(v)


def _sources(args):
    """((num, den), kp, ki, ts, description) from the flags, with one-line errors."""
    need_gains = args.loop != OpenLoop.PLANT
    plant = kp = ki = ts = None
    src = []
    design = None
    if args.design:
        design = read_json(args.design, "design file")
        if not isinstance(design, dict):
            raise WncsError(f"design file {args.design} must be a JSON object; re-run wncs design")
    if args.plant:
        plant = _plant_from(read_json(args.plant, "plant file"), f"plant file {args.plant}")
        src.append(f"plant from {args.plant}")
    elif design is not None:
        if design.get("plant") is None:
            raise WncsError(f"design file {args.design}: missing object plant; re-run wncs design")
        plant = _plant_from(design["plant"], f"design file {args.design}: plant", converted=True)
        src.append(f"plant from {args.design}")
    if need_gains and design is not None:
        kp = _design_value(design, "controller", "kp", args.design)
        ki = _design_value(design, "controller", "ki", args.design)
        ts = _design_value(design, None, "ts", args.design, positive=True)
        src.append(f"gains from {args.design}")
    if plant is None or (need_gains and kp is None):
        cfg = load_config(args.config)
        if plant is None:
            num, den, theta, info = resolve_plant(cfg)
            plant = (num, den, theta)
            src.append(f"plant from {info['source']}")
        if need_gains and kp is None:
            ts = float(cfg["sampling"]["ts"])
            if cfg["controller"]["design"] == "gains":
                kp, ki = float(cfg["controller"]["kp"]), float(cfg["controller"]["ki"])
                src.append(f"gains from {cfg['_source']}")
            else:
                # the gains wncs design would choose for this config (tuner or root locus), for the
                # plant analysed here: the config's controller.kp/ki are not used by those designs
                pj = read_json(args.plant, "plant file") if args.plant else None
                d = build_design(cfg, pj, args.plant)
                kp, ki = float(d["controller"]["kp"]), float(d["controller"]["ki"])
                src.append(f"gains designed by the {cfg['controller']['design']} rule for {cfg['_source']}")
    return plant, kp, ki, ts, "; ".join(src)


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


def run(args) -> int:
    """Print PM(tau) rows (eq. 5.16) and the delay margin; optionally write the plots.

    Returns
    -------
    int
        0 on success (bad input raises :class:`~wncs.errors.WncsError`, exit 2).
    """
    delays = parse_delays(args.delays) if args.delays is not None else list(TABLE_5_1_DELAYS)
    (num, den, theta), kp, ki, ts, source = _sources(args)

    # deferred: python-control (1-5 s measured) is not needed by `wncs --help` nor to reject bad input
    import control

    from wncs.design import stability as st
    from wncs.design.discretize import c2d
    from wncs.design.pi import PIGains
    from wncs.design.trueloop import SENSOR, sensed_plant

    plant = control.tf(num, den)
    if args.loop == OpenLoop.PLANT:
        loop, label = plant, "G(s)"
    elif args.loop == OpenLoop.PI:
        loop, label = st.pi_continuous(kp, ki) * plant, "C(s)G(s), C = kp + ki/s"
    elif args.loop == OpenLoop.PI_DISCRETE:
        loop = PIGains(kp, ki, ts).tf() * c2d(num, den, ts, Discretisation.ZOH, input_delay=theta).as_control()
        label = f"C(z)G_zoh(z), C = kp + ki Ts/(1 - z^-1), Ts = {ts:g} s"
    else:
        loop = PIGains(kp, ki, ts).tf() * sensed_plant(num, den, ts, theta).as_control()
        label = f"C(z)G_enc(z), the encoder's mean speed over each period, C = kp + ki Ts/(1 - z^-1), Ts = {ts:g} s"
    loop_kind = OpenLoop(args.loop)
    if theta and not loop_kind.sampled:
        label += f", with the plant's dead time {theta * 1000:g} ms"
    elif theta:
        label += f", with the plant's dead time {theta * 1000:g} ms in the ZOH model"
    # a continuous loop's dead time is a delay like the added one: shift by it
    shift = theta if not loop_kind.sampled else 0.0
    pms = st.phase_margin_vs_delay(loop, [d + shift for d in delays])
    dm = st.delay_margin(loop)
    if shift:
        dm = dataclasses.replace(dm, delay_s=max(dm.delay_s - shift, 0.0))
    rows = [{"delay": d, "phase_margin_deg": _finite_or_none(pm)} for d, pm in zip(delays, pms)]
    exact = None
    if loop_kind.sampled:
        exact = st.sampled_delay_margin(plant, PIGains(kp, ki, ts).tf(), ts, dead_time=theta,
                                        sensor=SENSOR if loop_kind is OpenLoop.PI_ENCODER else st.SENSORS[0])
    plots = None
    if args.plot:
        plots = st.plot_nyquist(loop, delays, Path(args.plot), name="L")

    if args.json:
        out = {
            "loop": args.loop,
            "rows": rows,
            "delay_margin_s": _finite_or_none(dm.delay_s),
            "crossover_rad_s": _finite_or_none(dm.crossover_rad_s),
        }
        if exact is not None:
            out["delay_margin_poles_s"] = _finite_or_none(exact)
        print(json.dumps(out))
        return 0

    print(f"loop {args.loop}: {label}")
    print(f"({source})")
    print(f"{'delay_s':>10}  {'phase_margin_deg':>16}")
    for r in rows:
        pm = r["phase_margin_deg"]
        print(f"{r['delay']:>10.4g}  {'no crossover' if pm is None else format(pm, '.2f'):>16}")
    if not dm.stable_without_delay:
        print("delay margin: 0 s (the closed loop is unstable without delay)")
    elif math.isinf(dm.delay_s):
        print("delay margin: infinite (|L| never crosses 1)")
    else:
        extra = f", {dm.samples} samples" if dm.samples is not None else ""
        print(
            f"delay margin: {dm.delay_s:.4f} s{extra} (PM {dm.phase_margin_deg:.2f} deg / "
            f"crossover {dm.crossover_rad_s:.4f} rad/s)"
        )
    if exact is not None:
        print(f"delay margin from closed-loop poles (exact fractional-delay ZOH model): {exact:.4f} s")
    if plots is not None:
        print(f"plots: {len(plots.files)} Nyquist/polar PNGs and {plots.overlay.name} in {args.plot}")
    return 0
