"""``wncs simulate``: run one closed loop in the emulator and print its metrics.

The loop is the generated C controller and plant nodes co-simulated over a
network model (:mod:`wncs.sim.emulator`). ``--scenario`` picks one of the thesis
experiments (:mod:`wncs.sim.scenarios`, ``--list`` lists them) and sets the
defaults; every explicit flag overrides it. Without ``--scenario`` the loop
is the design's own: its Smith mode (``smith.mode``: none -> pi, classical ->
smith, adaptive -> adaptive-smith) and delay model, on the relay network,
over the design's own setpoint profile (``setpoint.profile`` of design.json,
what its sketches play). A scenario's thesis-scale profile is scaled to the
design's pot full scale (:func:`wncs.sim.scenarios.for_design`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from wncs.design.metrics import loop_verdict
from wncs.design.pipeline import builtin_design_note, load_design
from wncs.errors import WncsError
from wncs.fileio import atomic_write_text, check_output_file
from wncs.firmware.boards import load_board
from wncs.registry import (
    EMULATED_CONTROLLERS,
    FIRMWARE_CONTROLLERS,
    FIRMWARE_DELAY_MODELS,
    PREDICTOR_CONTROLLERS,
    ControllerKind,
    DelayModel,
    MotorFault,
    NetworkPreset,
    SmithMode,
    names,
)

__all__ = ["register", "run", "resolve", "DESCRIPTION"]

DESCRIPTION = ("Co-simulate the generated controller and plant nodes over a network model and print the "
               "loop's metrics (IAE, overshoot, RTT estimator error, the eq. 4.16 bound).")

#: The network without --network or --scenario.
_DEFAULT_NETWORK = NetworkPreset.RELAY
#: The predictor's delay model when the design's has no firmware realisation.
_FALLBACK_DELAY_MODEL = DelayModel.DFR


def _max_duration() -> float:
    """The emulator's cap on a run (wncs.sim.cosim.MAX_DURATION_S), imported with the scenarios (see there)."""
    from wncs.sim.cosim import MAX_DURATION_S  # deferred with the scenarios

    return MAX_DURATION_S


def _scenarios():
    """:mod:`wncs.sim.scenarios`, imported on first use: with the emulator and python-control behind it, it
    adds 2-4 s (measured) that `wncs --help`, which registers every command, does not need."""
    from wncs.sim import scenarios

    return scenarios


def register(subparsers) -> None:
    """Add the ``simulate`` sub-command."""
    p = subparsers.add_parser("simulate", help="emulate the closed loop over a network and print its metrics",
                              description=DESCRIPTION)
    p.add_argument("--scenario", metavar="NAME", help="a thesis experiment (see --list); explicit flags override it")
    p.add_argument("--list", action="store_true", help="list the scenarios and exit")
    p.add_argument("--network", metavar="PRESET|FILE",
                   help=f"{', '.join(NetworkPreset)}, fixed:S or a trace CSV, with +loss=P etc. "
                        f"(default: {_DEFAULT_NETWORK})")
    p.add_argument("--controller", choices=names(EMULATED_CONTROLLERS),
                   help=f"{', '.join(EMULATED_CONTROLLERS)} (default: the design's smith.mode)")
    p.add_argument("--delay-model", choices=names(FIRMWARE_DELAY_MODELS), dest="delay_model",
                   help="the predictor's delay model (default: the design's delay.model)")
    p.add_argument("--delay", type=float, metavar="S",
                   help="classical predictor's fixed round-trip delay in s (default: the design's smith.tau_fixed)")
    p.add_argument("--duration", type=float, metavar="S", help="emulated seconds (default 20, or the design's whole profile if longer)")
    p.add_argument("--design", metavar="design.json", help="design file (default: the thesis motor's design)")
    p.add_argument("--board", metavar="BOARD",
                   help="board of both nodes: due, uno, pico, esp32 (MicroPython, run in the MicroPython VM) or a "
                        "board file (default: due; uno with --hil simavr)")
    p.add_argument("--controller-board", dest="controller_board", metavar="BOARD",
                   help="board of the controller node only (mixed pairs, e.g. --controller-board pico --board uno)")
    p.add_argument("--plant-board", dest="plant_board", metavar="BOARD", help="board of the plant node only")
    p.add_argument("--mpy-vm", dest="mpy_vm", choices=("unix", "vm32"), default="unix",
                   help="the VM a MicroPython node runs in: the unix port (default) or the 32-bit VM with the boards' "
                        "31-bit small ints (built by scripts/setup.sh)")
    p.add_argument("--hil", choices=("host", "simavr"), default="host",
                   help="where the firmware runs: host (the generated C compiled for this machine, board layer "
                        "replaced, or a MicroPython board's project in the MicroPython VM; default) or simavr (both "
                        "Uno ELFs as built for the board, on simavr's ATmega328P)")
    p.add_argument("--motor-fault", dest="motor_fault", metavar="KIND@START[-END][:RATE]",
                   help="a fault of the motor's own sensor or shaft: cut, stuck-high, stuck-low, stall or emi (noise "
                        "edges per s), e.g. cut@7 or emi@7:50000; the plant's interlock must stop the motor")
    p.add_argument("--plant-reset", dest="plant_reset", type=float, metavar="S",
                   help="press the motor node's reset at S seconds (clears a latched fault)")
    p.add_argument("--seed", type=int, metavar="N", help="seed of the network's random delays (default 0)")
    p.add_argument("--plot", metavar="out.png", help="write speed, duty and RTT against time to a PNG")
    p.add_argument("--csv", metavar="out.csv", help="write the per-sample signals to a CSV")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument("--check", action="store_true",
                   help="exit 1 (one line on stderr) when the run does not settle, limit-cycles or diverges")
    p.set_defaults(func=run)


def _out_path(value: str | None, flag: str, suffix: str) -> Path | None:
    if value is None:
        return None
    p = Path(value)
    if not value.strip() or p.is_dir():
        raise WncsError(f"{flag} {value!r} is a folder or empty; give a file name such as out{suffix}")
    if p.suffix.lower() != suffix:
        raise WncsError(f"{flag} {value!r} must end in {suffix}")

    return check_output_file(p, flag, f"out{suffix}")  # unwritable: fail now, not after the run


def _check_flags(args):
    """Reject bad flag values before anything slow runs; returns the scenario or None."""
    scenarios = _scenarios()
    sc = scenarios.get(args.scenario) if args.scenario is not None else None
    cap = _max_duration()
    if args.duration is not None and not (math.isfinite(args.duration) and 0 < args.duration <= cap):
        raise WncsError(f"--duration must be a number of seconds in (0, {cap:g}] (got {args.duration!r})")
    if args.delay is not None and not (math.isfinite(args.delay) and 0 <= args.delay <= 10):
        raise WncsError(f"--delay must be a round-trip delay in seconds in [0, 10] (got {args.delay!r})")
    if args.seed is not None and args.seed < 0:
        raise WncsError(f"--seed must be >= 0 (got {args.seed})")
    if getattr(args, "motor_fault", None) is not None:
        from wncs.sim.sensorfault import parse_fault  # deferred with the emulator

        try:
            parse_fault(args.motor_fault)
        except WncsError as exc:
            raise WncsError(f"--motor-fault: {exc}") from None
    pr = getattr(args, "plant_reset", None)
    if pr is not None and not (math.isfinite(pr) and pr >= 0):
        raise WncsError(f"--plant-reset must be a time in seconds >= 0 (got {pr!r})")

    for flag in ("board", "controller_board", "plant_board"):
        v = getattr(args, flag, None)
        if v is not None:
            try:
                load_board(v)
            except WncsError as exc:  # one line naming the flag and the known boards
                raise WncsError(f"--{flag.replace('_', '-')}: {exc}") from None
    return sc


def resolve(args, design: dict) -> dict:
    """The SimConfig fields from the flags, the scenario and the design.

    Returns
    -------
    dict
        ``scenario`` (name or None), ``controller``, ``delay_model``,
        ``delay``, ``network``, ``duration``, ``setpoint``, ``seed``, ``board``.
    """
    scenarios = _scenarios()
    sc = _check_flags(args)
    if sc is not None:
        base = sc.fields()
        base["scenario"] = sc.name
        base["setpoint"] = scenarios.for_design(base["setpoint"], design)
    else:
        model = design["delay"]["model"]
        prof = design["setpoint"]["profile"]
        span = prof[-1][0] + (prof[-1][0] - prof[-2][0] if len(prof) > 1 else scenarios.PROFILE_PERIOD_S)
        base = {
            "scenario": None,
            "controller": SmithMode(design["smith"]["mode"]).controller,
            "delay_model": DelayModel(model) if model in FIRMWARE_DELAY_MODELS else _FALLBACK_DELAY_MODEL,
            "delay": None,
            "network": _DEFAULT_NETWORK,
            "duration": max(scenarios.DEFAULT_DURATION_S, span),
            "setpoint": [[float(t), float(r)] for t, r in design["setpoint"]["profile"]],
            "seed": 0,
        }
    for key in ("network", "controller", "delay_model", "delay", "duration", "seed"):
        v = getattr(args, key)
        if v is not None:
            base[key] = v
    if base["duration"] > _max_duration():  # a design's long profile: capped like the flag, with the way out
        raise WncsError(f"the design's setpoint profile lasts {base['duration']:g} s, more than the {_max_duration():g} s "
                        "an emulated run may take; pass --duration to simulate a part of it")
    hil = getattr(args, "hil", "host")
    base["board"] = args.board or ("uno" if hil == "simavr" else "due")
    kind = base["controller"] = ControllerKind(base["controller"])
    base["controller_board"] = getattr(args, "controller_board", None)
    base["plant_board"] = getattr(args, "plant_board", None)
    if hil == "simavr":
        if base["board"] != "uno" or base["controller_board"] not in (None, "uno") or base["plant_board"] not in (None, "uno"):
            raise WncsError(f"--hil simavr simulates the Uno's ATmega328P; use --board uno (got --board {base['board']})")
        if kind is ControllerKind.WIRED:
            raise WncsError(f"--hil simavr runs the plant and controller nodes over the link; "
                            f"choose --controller {', '.join(FIRMWARE_CONTROLLERS[:-1])} or {FIRMWARE_CONTROLLERS[-1]}")
    if args.delay is not None and not kind.fixed_delay:
        raise WncsError(f"--delay is the classical predictor's fixed delay; it needs --controller {ControllerKind.SMITH} "
                        f"(the controller is {kind})")
    if args.delay_model is not None and not kind.predictor:
        raise WncsError(f"--delay-model applies to the Smith predictors; it needs --controller "
                        f"{' or '.join(PREDICTOR_CONTROLLERS)} (the controller is {kind})")
    if kind is ControllerKind.WIRED:
        if args.network is not None and base["network"] != NetworkPreset.WIRED:
            others = [k for k in EMULATED_CONTROLLERS if k is not ControllerKind.WIRED]
            raise WncsError(f"--controller {kind} runs without a link; drop --network or choose "
                            f"{', '.join(others[:-1])} or {others[-1]}")
        base["network"] = NetworkPreset.WIRED
    if kind.fixed_delay and base["delay"] is None:
        base["delay"] = float(design["smith"]["tau_fixed"])
    return base


def _warn_unreachable(design: dict, setpoint) -> None:
    """One warning line if a setpoint is above the speed the design's motor reaches at full duty."""
    pd = design["plant_discrete"]
    den = sum(pd["den"])
    if den <= 0:
        return
    y_full = sum(pd["num"]) / den * float(design["controller"]["u_max"])
    top = max(r for _, r in setpoint)
    if top > y_full:
        print(f"warning: the setpoint reaches {top:g} rps but the motor's steady speed at full duty is "
              f"{y_full:.4g} rps: the loop cannot follow it (redesign with setpoint.profile = \"auto\")",
              file=sys.stderr)


def _print_list() -> None:
    rows = [(s.name, s.controller, s.delay_model if ControllerKind(s.controller).predictor else "-",
             "-" if s.delay is None else f"{s.delay * 1000:g} ms", s.network, s.figure or "-", s.title)
            for s in _scenarios().list_scenarios()]
    head = ("scenario", "controller", "model", "fixed", "network", "fig.", "description")
    w = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head) - 1)]
    for r in [head, *rows]:
        print("  ".join(str(c).ljust(w[i]) for i, c in enumerate(r[:-1])) + "  " + r[-1])


def _write_csv(path: Path, res) -> None:
    cols = [("t_s", "t"), ("r_rps", "r"), ("y_rps", "y"), ("duty", "duty"), ("duty_ref", "duty_ref"),
            ("rtt_est_s", "rtt_est"), ("rtt_true_s", "rtt_true")]
    n = len(res.t)
    data, names = [], []
    for name, attr in cols:
        v = getattr(res, attr, None)
        if v is None:
            continue
        a = np.asarray(v, dtype=float)
        if a.shape != (n,) or not np.any(np.isfinite(a)):
            continue  # a signal the run does not have is no column (never an empty one)
        data.append(a)
        names.append(name)
    lines = [",".join(names)]
    for row in zip(*data):
        lines.append(",".join("" if not math.isfinite(x) else f"{x:.9g}" for x in row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def run(args) -> int:
    """Simulate, print the metrics, write the optional plot and CSV.

    Returns
    -------
    int
        0 (bad input raises :class:`~wncs.errors.WncsError`: one line, exit 2).
    """
    if args.list:
        _print_list()
        return 0
    plot = _out_path(args.plot, "--plot", ".png")
    csv_path = _out_path(args.csv, "--csv", ".csv")
    from wncs.sim.network import network_from_spec  # deferred: 10-50 ms on `wncs --help` (measured)

    sc = _check_flags(args)  # cheap checks first: a typo should not wait for the design to load
    net = args.network or (sc.network if sc is not None else _DEFAULT_NETWORK)
    network_from_spec(net, seed=0)  # validate the spec (one-line error) before anything runs
    design = load_design(args.design)
    cfg = resolve(args, design)
    _warn_unreachable(design, cfg["setpoint"])
    from wncs.sim.cosim import SimConfig  # deferred with the scenarios (see _scenarios)
    from wncs.sim.runner import run_scenario

    fields = {k: cfg[k] for k in ("controller", "delay_model", "delay", "network", "duration", "setpoint", "seed")}
    # the CSV's duty_ref column and the plot's reference trace come from the float reference controller
    # run in shadow (wncs.sim.smith.ReferenceController; ~30 ms per 20 s emulated; the host emulator only)
    fields["reference"] = csv_path is not None or plot is not None
    sim_cfg = SimConfig(design=design, board=cfg["board"], controller_board=cfg["controller_board"],
                        plant_board=cfg["plant_board"], mpy_vm=args.mpy_vm, motor_fault=args.motor_fault,
                        plant_reset_s=args.plant_reset, **fields)
    if args.hil == "simavr":
        from wncs.sim.simavr import simulate_simavr  # deferred: only with --hil simavr

        run_ = run_scenario(sim_cfg, simulate_simavr)
    else:
        run_ = run_scenario(sim_cfg)
    res, m, m2 = run_.result, run_.metrics, run_.metrics_after_first_step
    if args.design is None:   # after the run: an error stays the one line it is
        print(builtin_design_note("wncs simulate"), file=sys.stderr)
    if plot is not None:
        from wncs.tools.report import plot_result  # deferred: matplotlib, only with --plot (0.3-0.9 s measured)

        title = (f"{cfg['scenario'] or 'simulate'}: {cfg['controller']}"
                 + (f" ({cfg['delay_model']})" if cfg["controller"].predictor else "")
                 + f", network {cfg['network']}")
        plot_result(res, plot, title, m, run_.y_bound)
    if csv_path is not None:
        _write_csv(csv_path, res)
    out = {"scenario": cfg["scenario"], "network": cfg["network"], "controller": cfg["controller"],
           "delay_model": cfg["delay_model"], "delay": cfg["delay"], "duration": cfg["duration"],
           "seed": cfg["seed"], "board": cfg["board"], "controller_board": cfg["controller_board"] or cfg["board"],
           "plant_board": cfg["plant_board"] or cfg["board"], "hil": args.hil, **m.to_dict()}
    d2 = m2.to_dict() if m2 is not None else {}
    for k in ("iae", "iae_bound", "iae_ratio", "overshoot_percent"):
        out[f"{k}_after_first_step"] = d2.get(k)
    counters = getattr(res, "counters", None) or {}
    for k in ("samples", "frames_lost", "parser_errors", "controller_rejected", "stopped_samples", "fault_samples"):
        v = counters.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[k] = v
    if args.hil == "simavr":   # the chip's own loop() time (the host emulator's clock stands still within a loop)
        for k in ("controller_step_max_us", "controller_overruns"):
            if k in counters:
                out[k] = counters[k]
    out["fault"] = counters.get("fault", MotorFault.NONE.value)
    mf = (getattr(res, "meta", None) or {}).get("motor_fault")
    if mf is not None:
        out["motor_fault"] = mf["spec"]
        out["fault_stop_s"] = mf["stop_s"] if math.isfinite(mf["stop_s"]) else None
    meta = getattr(res, "meta", None) or {}
    if isinstance(meta.get("network"), str):
        out["network_description"] = meta["network"]
    y_true = getattr(res, "speed_true", None)
    verdict = loop_verdict(res.t, res.y if y_true is None else y_true, res.r,
                           quantum=float((design.get("sensor") or {}).get("rps_per_count", 0.0)))
    out.update(verdict)
    if not verdict["settled"]:   # a segment that never settles has no settling time, whatever the others did
        out["settling_time_s"] = None
    bad = [w for w, on in (("does not settle", not verdict["settled"]), ("limit-cycles", verdict["limit_cycle"]),
                           ("diverges", verdict["diverging"])) if on]
    if args.json:
        print(json.dumps(out))
        return _check_exit(args, bad)
    fmtv = lambda v, u="", f="{:.4g}": "n/a" if v is None else f.format(v) + u  # noqa: E731
    print(f"scenario {cfg['scenario'] or '(none)'}: controller {cfg['controller']}"
          + (f", delay model {cfg['delay_model']}" if cfg["controller"].predictor else "")
          + (f", fixed delay {cfg['delay'] * 1000:g} ms" if cfg["controller"].fixed_delay else "")
          + f", network {cfg['network']}, {cfg['duration']:g} s, board {out['controller_board']}"
          + (f" (plant {out['plant_board']})" if out["plant_board"] != out["controller_board"] else "")
          + f", seed {cfg['seed']}"
          + (", on simavr (ATmega328P)" if args.hil == "simavr" else ""))
    d = m.to_dict()
    print(f"  IAE {fmtv(d['iae'], ' rps s')}   bound (eq. 4.16) {fmtv(d['iae_bound'], ' rps s')}"
          f"   ratio {fmtv(d['iae_ratio'], '', '{:.3f}')}")
    print(f"  ISE {fmtv(d['ise'], ' rps^2 s')}   overshoot {fmtv(d['overshoot_percent'], ' %', '{:.3g}')}"
          f"   settling {fmtv(d['settling_time_s'], ' s', '{:.3g}')}   steady-state error "
          f"{fmtv(d['steady_state_error'], ' rps', '{:.3g}')}")
    if m2 is not None:
        print(f"  from the second setpoint step on: IAE {fmtv(out['iae_after_first_step'], ' rps s')}, bound "
              f"{fmtv(out['iae_bound_after_first_step'], ' rps s')}, ratio "
              f"{fmtv(out['iae_ratio_after_first_step'], '', '{:.3f}')}")
    print(f"  control effort {fmtv(d['control_effort'], ' counts^2 s')}")
    print(f"  RTT estimate error mean {fmtv(d['rtt_error_mean_ms'], ' ms', '{:.3g}')}, max "
          f"{fmtv(d['rtt_error_max_ms'], ' ms', '{:.3g}')}   (true round trip "
          f"{fmtv(d['rtt_true_min_ms'], '', '{:.0f}')}..{fmtv(d['rtt_true_max_ms'], ' ms', '{:.0f}')})")
    if "controller_step_max_us" in out:
        print(f"  controller loop() on the chip: longest {out['controller_step_max_us']} us, "
              f"{out['controller_overruns']} over the design's overrun limit")
    if mf is not None or out["fault"] != MotorFault.NONE.value:
        stop = out.get("fault_stop_s")
        print(f"  motor fault {out.get('motor_fault', '(none injected)')}: interlock latched {out['fault']}, "
              + ("motor not stopped" if mf is not None and stop is None else
                 f"PWM 0 {stop * 1000:.0f} ms after the fault" if stop is not None else "")
              + (f", {out['fault_samples']} samples faulted" if "fault_samples" in out else ""))
    if bad:
        print(f"  the loop {', '.join(bad)} (the motor's true speed, the last setpoint step's tail)")
    if plot is not None:
        print(f"  plot: {plot}")
    if csv_path is not None:
        print(f"  csv: {csv_path}")
    sys.stdout.flush()
    return _check_exit(args, bad)


def _check_exit(args, bad) -> int:
    """``--check``: 1 and one stderr line naming what went wrong, else 0."""
    if args.check and bad:
        sys.stdout.flush()
        print(f"wncs simulate: --check: the loop {', '.join(bad)}; see the figures above (or --plot out.png)",
              file=sys.stderr)
        return 1
    return 0
