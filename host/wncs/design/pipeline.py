"""The design artefact: everything the firmware generator and the emulator need.

``build_design(cfg, plant)`` runs the pipeline on a validated configuration
(:func:`wncs.design.config.load_config`) and an optional identified plant
(``plant.json`` from ``wncs identify``):

1. the continuous plant G(s) (thesis eq. 2.26, or the identified one), in PWM
   counts -> rps;
2. its discretisation at Ts (eq. 2.40-2.44; ZOH by default — the thesis's
   eq. 2.44 is in fact forward Euler, see docs/thesis-errata.md), and the
   Smith predictor's model ``plant_discrete``: by default the plant as the
   encoder node measures it (``smith.model``, :mod:`wncs.design.trueloop`);
3. the discrete PI gains: given directly (the thesis's implemented Kp = 1.69,
   Ki = 7.44, eq. 2.68-2.70), by z-plane root locus (eq. 2.59-2.66) or by the
   frequency-domain tuner;
4. the delay model G_d(z) of the Smith predictor (Tustin, eq. 4.19/4.20
   corrected) at the configured round-trip delay;
5. the margins of the PI loop (with and without the delay).

The result is a plain JSON-able dict (``design.json``, docs/formats.md),
validated again by :func:`validate_design` whenever it is read back.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from wncs import abi
from wncs.design.config import THESIS_POT_FULL_RPS, thesis_config
from wncs.design.units import per_rps
from wncs.errors import WncsError
from wncs.fileio import read_json
from wncs.registry import AntiWindup, DelayModel, Discretisation, LinkAuth, PredictorModel, SmithMode

__all__ = ["plant_from_json", "build_design", "validate_design", "load_design", "builtin_design_note", "thesis_design",
           "design_name", "summary", "resolve_plant",
           "check_plant", "setpoint_plan", "overrun_fraction", "DEFAULT_OVERRUN", "pot_full_rps", "DESIGN_VERSION",
           "MAX_MODEL_ORDER"]

DESIGN_VERSION = 1


def _alternatives(variants) -> str:
    """``a, b or c``: a registry enum's names for an error message."""
    names = list(variants)
    return ", ".join(names[:-1]) + " or " + names[-1]


def _finite_or_none(v):
    """JSON has no nan/inf: unreachable or unbounded figures are written as null."""
    return float(v) if v is not None and math.isfinite(float(v)) else None


#: The generated plant model is a direct-form-I filter of at most this order (firmware/wncs_df1.h).
MAX_MODEL_ORDER = abi.DF1_MAX_ORDER
#: ``setpoint.profile = "auto"``: levels as fractions of the pot full scale (the thesis's 100, 150,
#: 60, 120 rps of its 0..200 rps pot).
AUTO_PROFILE_FRACTIONS = (0.5, 0.75, 0.3, 0.6)
#: ``setpoint.pot_full_rps = "auto"``: this fraction of the steady speed at full duty.
AUTO_POT_FRACTION = 0.75
#: ``controller.min_delay_margin_s = "auto"``: this multiple of ``delay.tau`` (the link's round trip).
AUTO_DELAY_MARGIN_FACTOR = 1.25


def _nums(v):
    return isinstance(v, list) and v and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)


def plant_from_json(pj: dict, where: str) -> tuple[list, list, float, dict]:
    """``(num, den, input_delay, info)`` of a ``plant.json`` (``wncs identify``), output converted to rps."""

    if not isinstance(pj, dict):
        raise WncsError(f"{where}: not a plant (expected a JSON object); write one with `wncs identify`")
    for key in ("num", "den"):
        if not _nums(pj.get(key)):
            raise WncsError(f"{where}: '{key}' must be a non-empty list of numbers (continuous, descending powers of s)")
    units = pj.get("units", {})
    if not isinstance(units, dict):
        raise WncsError(f"{where}: 'units' must be an object such as {{\"input\": \"pwm\", \"output\": \"rps\"}}")
    if units.get("input", "pwm") != "pwm":
        raise WncsError(f"{where}: the plant's input is in {units.get('input')!r}; wncs designs for PWM-count inputs "
                        "(identify from a log of the duty in counts)")
    out = units.get("output")
    info = {"source": where, "fit_percent": pj.get("fit_percent")}
    if out is None:
        out = "rps"
        info["note"] = "plant.json gives no units.output: taken as rps"
    k = per_rps(out, f"{where}: units.output")
    num = [x / k for x in pj["num"]]
    if k != 1.0:
        info["note"] = f"converted from {out} to rps (divided by {k:.6g})"
    theta = pj.get("input_delay", 0.0)
    if isinstance(theta, bool) or not isinstance(theta, (int, float)) or not math.isfinite(theta) or theta < 0:
        raise WncsError(f"{where}: input_delay must be a number of seconds >= 0 (got {theta!r})")
    unc = _uncertainty(pj.get("uncertainty"), where)
    if unc:
        info["uncertainty"] = unc
    return num, list(pj["den"]), float(theta), info


#: The parameters of a ``plant.json`` ``uncertainty`` (:func:`wncs.design.ident.uncertainty_table`).
UNCERTAIN_PARAMETERS = ("gain", "time_constant", "input_delay")


def _uncertainty(u, where: str) -> dict:
    """``plant.json``'s ``uncertainty``, checked: ``{name: {"value", "std", "ci95": [lo, hi]}}`` of
    :data:`UNCERTAIN_PARAMETERS`, finite, ``lo <= value <= hi``, a gain's value non-zero; {} if absent."""
    if u is None:
        return {}
    if not isinstance(u, dict) or any(k not in UNCERTAIN_PARAMETERS for k in u):
        raise WncsError(f"{where}: 'uncertainty' must be an object of {', '.join(UNCERTAIN_PARAMETERS)} "
                        "(as `wncs identify` writes it)")
    out = {}
    for k, e in u.items():
        ok = isinstance(e, dict) and _nums([e.get("value"), e.get("std")]) and _nums(e.get("ci95")) \
            and len(e["ci95"]) == 2 and e["ci95"][0] <= e["value"] <= e["ci95"][1] and e["std"] >= 0
        if ok and k == "gain":
            ok = e["value"] != 0
        if ok and k != "gain":
            ok = e["ci95"][0] >= 0 and (k != "time_constant" or e["ci95"][0] > 0)
        if not ok:
            raise WncsError(f"{where}: uncertainty.{k} must be {{\"value\", \"std\", \"ci95\": [lo, hi]}} with "
                            "lo <= value <= hi (as `wncs identify` writes it)")
        out[k] = {"value": float(e["value"]), "std": float(e["std"]), "ci95": [float(x) for x in e["ci95"]]}
    return out


def resolve_plant(cfg: dict, plant_json: dict | None = None, plant_where: str | None = None):
    """The plant the design is for: ``plant_json`` (``--plant``), else ``[plant] file``, else ``[plant] num/den``.

    Returns ``(num, den, input_delay, info)`` in PWM counts -> rps, s.
    """

    pc = cfg["plant"]
    if plant_json is not None:
        return plant_from_json(plant_json, plant_where or "plant.json")
    if pc.get("file"):
        path = Path(pc["file"])
        if not path.is_absolute():
            path = Path(cfg.get("_dir", ".")) / path
        pj = read_json(path, f"plant file (plant.file of {cfg.get('_source', 'wncs.toml')})")
        num, den, theta, info = plant_from_json(pj, str(path))
        info["source"] = f"{path} (plant.file of {cfg.get('_source')})"
        return num, den, theta, info
    k = per_rps(pc["output_units"], "plant.output_units")
    info = {"source": cfg.get("_source", "built-in defaults")}
    if k != 1.0:
        info["note"] = f"plant.output_units = {pc['output_units']}: converted to rps (divided by {k:.6g})"
    return [x / k for x in pc["num"]], list(pc["den"]), float(pc.get("input_delay", 0.0)), info


def check_plant(num, den, where: str | None = None) -> None:
    """A plant wncs can design for, or one line saying why not: causal, stable, positive DC gain.

    ``where`` names the plant in the message (default: plant).
    """
    where = where or "plant"

    n = np.trim_zeros(np.asarray(num, float), "f")
    d = np.trim_zeros(np.asarray(den, float), "f")
    if d.size == 0 or n.size == 0:
        raise WncsError(f"{where}: num and den must not be all zeros")
    if n.size > d.size:
        raise WncsError(f"{where} is non-causal (num degree {n.size - 1} > den degree {d.size - 1}); "
                        "give num and den in descending powers of s")
    poles = np.roots(d)
    if np.any(poles.real >= 0):
        raise WncsError(f"{where} is not stable (a pole at or right of s = 0: {poles[poles.real >= 0][0]:.4g}); "
                        "check plant.num/plant.den or the identification")
    if d[-1] == 0 or n[-1] / d[-1] <= 0:
        raise WncsError(f"{where} has a non-positive DC gain (num[-1]/den[-1] = "
                        f"{(n[-1] / d[-1]) if d[-1] else float('nan'):.4g}); more duty must mean more speed "
                        "(swap the motor leads or the encoder direction)")


def _nice(x: float) -> float:
    """``x`` to 3 significant digits."""
    return float(f"{x:.3g}")


def setpoint_plan(cfg: dict, y_full: float, settling_s: float | None) -> dict:
    """The ``setpoint`` block: profile and pot full scale from the plant's reachable range ("auto") or as given."""
    sp = cfg["setpoint"]
    pot = sp["pot_full_rps"]
    pot_src = "given"
    if pot == "auto":
        pot = _nice(AUTO_POT_FRACTION * y_full)
        pot_src = f"{AUTO_POT_FRACTION:g} x the speed at full duty ({y_full:.4g} rps)"
    prof = sp["profile"]
    src = "given"
    if prof == "auto":
        period = 4.0
        if settling_s is not None and math.isfinite(settling_s):
            period = max(period, float(math.ceil(3.0 * settling_s)))
        prof = [[i * period, _nice(f * pot)] for i, f in enumerate(AUTO_PROFILE_FRACTIONS)]
        src = f"auto: {', '.join(f'{f:.0%}' for f in AUTO_PROFILE_FRACTIONS)} of the pot full scale, every {period:g} s"
    top = max(p[1] for p in prof)
    if top > y_full:
        raise WncsError(f"setpoint.profile reaches {top:g} rps but the motor's steady speed at full duty is "
                        f"{y_full:.4g} rps; lower the profile or use profile = \"auto\"")
    if pot > y_full:
        raise WncsError(f"setpoint.pot_full_rps = {pot:g} rps is above the speed at full duty ({y_full:.4g} rps); "
                        "lower it or use \"auto\"")
    return {"profile": [[float(a), float(b)] for a, b in prof], "profile_source": src,
            "pot_full_rps": float(pot), "pot_full_source": pot_src, "reachable_rps": float(y_full)}


def _link(cfg: dict, ts: float) -> dict:
    """The link section: baud, the failsafe as a whole number of samples and its time, the overdue margin.

    ``failsafe_s`` is rounded up to samples (the plant counts missed samples, in 8 bits), so the
    motor never stops earlier than asked: ``missed_frames_stop = ceil(failsafe_s / Ts)``.
    ``overdue_ms``: the controller predicts a sensor frame that has not arrived this long after its
    expected arrival (the previous frame's arrival + Ts; ``wncs_ctrl_on_time``). ``"auto"`` is Ts/2:
    the p2p frames' inter-arrival jitter (std 2.8 ms) is 3.5 std inside it, and the prediction's
    answer still reaches the plant half a sample before the next frame's would.
    """
    link = cfg["link"]
    lo, hi = abi.param("missed_frames_stop").lo, abi.param("missed_frames_stop").hi  # the plant counts them in 8 bits
    if "missed_frames_stop" in link:
        n = int(link["missed_frames_stop"])
    else:
        n = int(math.ceil(float(link["failsafe_s"]) / ts - 1e-9))
    if not lo <= n <= hi:
        raise WncsError(f"link.failsafe_s = {link.get('failsafe_s', n * ts)!r} s is {n} samples of Ts = {ts:g} s; it must "
                        f"be {lo}..{hi} samples ({lo * ts:g}..{hi * ts:g} s)")
    over = link.get("overdue_s", "auto")
    ts_ms = int(round(ts * 1000))
    over_ms = ts_ms // 2 if over == "auto" else int(round(float(over) * 1000))
    if not 1 <= over_ms < ts_ms:
        raise WncsError(f"link.overdue_s = {over!r} s is {over_ms} ms; it must be at least 1 ms and below Ts = "
                        f"{ts_ms} ms (a later deadline would pass the next frame's arrival), or \"auto\" (Ts/2)")
    return {"baud": int(link["baud"]), "missed_frames_stop": n, "failsafe_s": n * ts, "overdue_ms": over_ms,
            "overdue_source": "auto" if over == "auto" else "config", "auth": link.get("auth", LinkAuth.CHASKEY12_32.value)}


def design_name(cfg: dict, plant_where: str | None = None) -> str:
    """The design's own name (``design.json`` ``project``, shown in banners and summaries).

    In order: ``project.name`` if the project file sets it; else the stem of
    the identified plant's file (``--plant`` or ``[plant] file``: ``motor2.json``
    -> ``motor2``); else the
    project file's name (its folder's for a ``wncs.toml``); ``thesis-motor``
    (the default of ``project.name``) only for the built-in defaults.
    """
    if cfg.get("_named"):
        return abi.check_text("project", str(cfg["project"]["name"]))
    if plant_where:
        return _label(Path(plant_where).stem or "plant")
    src = cfg.get("_file")
    if src:
        p = Path(src)
        return _label(p.stem if p.stem != "wncs" else (p.resolve().parent.name or p.stem))
    return abi.check_text("project", str(cfg["project"]["name"]))


def _label(stem: str) -> str:
    """A file name as a design name: the characters a design name may not hold become '-' (design ABI "project")."""
    t = abi.text("project")
    out = "".join(c if re.fullmatch(t.charset, c) else "-" for c in stem)[: t.max_len]
    return out.strip(" ") or "design"


def _predictor_model(num, den, ts: float, method: str, theta: float, which, notes: list):
    """The Smith predictor's plant model (``plant_discrete``) and what it is, within the firmware's order.

    ``encoder``: the plant as the node measures it (:func:`wncs.design.trueloop.sensed_plant`);
    ``sampled``: the ``discretization`` model, the speed at the tick. A fraction of a sample of dead
    time costs one order, the averaging one more: past :data:`MAX_MODEL_ORDER` the dead time is taken
    in whole samples, then (``encoder``) the sampled model is used, each step with a note. The
    analysis keeps the exact plant.
    """
    from wncs.design.discretize import c2d
    from wncs.design.trueloop import sensed_plant

    theta_w = round(theta / ts) * ts
    tries = []
    if which is PredictorModel.ENCODER:
        tries += [(PredictorModel.ENCODER, theta, lambda th: sensed_plant(num, den, ts, th))]
    tries += [(PredictorModel.SAMPLED, theta, lambda th: c2d(num, den, ts, method, input_delay=th))]
    first = None
    for kind, th, make in tries:
        for t in ([th, theta_w] if theta_w != th else [th]):
            g = make(t)
            first = first or g
            if g.order <= MAX_MODEL_ORDER:
                if t != theta:
                    notes.append(f"the predictor's plant model takes the dead time {theta * 1000:.4g} ms as "
                                 f"{t * 1000:g} ms (whole samples: the fraction costs an order; the firmware runs at "
                                 f"most order {MAX_MODEL_ORDER})")
                if kind is not which:
                    notes.append(f"the predictor's plant model is the {kind.value} one: the {which.value} model would "
                                 f"be order {sensed_plant(num, den, ts, theta_w).order} (the firmware runs at most "
                                 f"{MAX_MODEL_ORDER})")
                return g, kind
    raise WncsError(f"the sampled plant with its dead time has order {first.order} (plant order {len(den) - 1} + "
                    f"{first.order - len(den) + 1} delay samples); the firmware's model runs at most order "
                    f"{MAX_MODEL_ORDER}: shorten input_delay or raise sampling.ts")


def build_design(cfg: dict, plant_json: dict | None = None, plant_where: str | None = None, force: bool = False) -> dict:
    """Run the design pipeline.

    Parameters
    ----------
    cfg : dict
        A validated configuration (:func:`wncs.design.config.load_config`).
    plant_json : dict, optional
        An identified plant (``plant.json``); overrides ``cfg["plant"]``.
    plant_where : str, optional
        Where ``plant_json`` came from, for error messages and provenance.
    force : bool
        Write a design whose adaptive predictor is not robustly stable over ``delay.rtt_range_s``
        (:mod:`wncs.design.predictor`) with a warning, instead of refusing it.

    Returns
    -------
    dict
        The ``design.json`` content (docs/formats.md).

    Raises
    ------
    WncsError
        One line for a plant or target wncs cannot realise (non-positive gain,
        unstable or non-causal plant, a model order the firmware cannot run).
    """
    # deferred: python-control and scipy add 1-5 s (measured); gen-firmware and simulate load a
    # design file through this module and need neither
    from wncs.design import delay as delay_mod
    from wncs.design import pi as pi_mod
    from wncs.design import predictor
    from wncs.design import stability
    from wncs.design.discretize import c2d
    from wncs.design import trueloop
    from wncs.design.metrics import simulate_loop
    from wncs.design.tune import tune_pi

    ts = float(cfg["sampling"]["ts"])
    num, den, theta, pinfo = resolve_plant(cfg, plant_json, plant_where)
    check_plant(num, den, pinfo["source"])
    method = cfg["controller"]["discretization"]
    gz = c2d(num, den, ts, method, input_delay=theta)
    if not all(abs(p) < 1 for p in gz.poles):
        raise WncsError("the plant model is not stable (a pole outside the unit circle); check plant.num/plant.den")
    notes = []
    pm, pm_kind = _predictor_model(num, den, ts, method, theta, PredictorModel(cfg["smith"]["model"]), notes)

    gm = trueloop.sensed_plant(num, den, ts, theta)   # what the node's loop closes on (the encoder's mean speed)
    c = cfg["controller"]
    u_min, u_max = float(cfg["actuator"]["min"]), float(cfg["actuator"]["max"])
    kind = c["design"]
    tau_rt = float(cfg["delay"]["tau"])
    dm_req = c.get("min_delay_margin_s", "auto")
    dm_req = AUTO_DELAY_MARGIN_FACTOR * tau_rt if dm_req == "auto" else float(dm_req)
    achieved = {}
    if kind == "gains":
        kp, ki = float(c["kp"]), float(c["ki"])
        achieved["rule"] = "given gains (controller.kp, controller.ki)"
    elif kind == "root-locus":
        rl = pi_mod.design_root_locus(gz, c["zeta"], c["wd_ws"], ts)
        kp, ki = float(rl.kp), float(rl.ki)
        achieved["dominant_pole"] = [float(rl.pole.real), float(rl.pole.imag)]
        achieved["zero"] = float(rl.zero)
        achieved["rule"] = f"z-plane root locus (zeta {c['zeta']:g}, wd/ws {c['wd_ws']:g}, eq. 2.59-2.66)"
    else:
        tn = tune_pi(num, den, gm, ts, phase_margin_deg=c["phase_margin_deg"], crossover_rad_s=c.get("crossover_rad_s"),
                     input_delay=theta, min_delay_margin_s=dm_req, sensor=trueloop.SENSOR)
        kp, ki = float(tn.gains.kp), float(tn.gains.ki)
        notes += tn.notes
        achieved.update({"rule": f"phase margin {c['phase_margin_deg']:g} deg, crossover: {tn.crossover_rule}",
                         "phase_margin_target_deg": float(c["phase_margin_deg"]),
                         "open_loop_pole_rad_s": float(tn.open_loop_pole_rad_s)})
    gains = pi_mod.PIGains(kp, ki, ts)
    slots = int(cfg["sensor"]["slots"])
    # a mid-range step (half the actuator range's steady speed), with the actuator limits
    r_step = 0.5 * (u_max + u_min) * gz.dc_gain
    aw = {"anti_windup": c["anti_windup"], "integral_threshold": c.get("integral_threshold"),
          "backcalc_gain": c["backcalc_gain"]}
    n_sim = max(150, int(math.ceil(3.0 / ts)))
    # the loop the firmware closes (wncs.design.trueloop): the design's reported figures
    tl = trueloop.true_loop(num, den, theta, gains, u_min, u_max, slots=slots, step_rps=r_step,
                            duration_s=n_sim * ts, **aw)
    corners = trueloop.perturbed_plants(num, den, theta, pinfo.get("uncertainty"))
    worst = trueloop.worst_case(
        [tl] + [trueloop.true_loop(n_, d_, th_, gains, u_min, u_max, slots=slots, step_rps=r_step,
                                   duration_s=n_sim * ts, **aw) for n_, d_, th_ in corners]) if corners else None
    achieved.update(
        {
            "phase_margin_deg": tl.phase_margin_deg,
            "crossover_rad_s": tl.crossover_rad_s,
            "gain_margin": tl.gain_margin,
            "step_rps": r_step,
            "rise_time_s": tl.rise_time_s,
            "settling_time_s": tl.settling_time_s,
            "overshoot_percent": tl.overshoot_percent,
            "settled": tl.settled,
            "settle_band_rps": tl.settle_band_rps,
            "loop": "the plant with its dead time, the encoder's mean speed of whole counts per period, the ZOH, "
                    "the PI with its limits, rounding and anti-windup (wncs.design.trueloop)",
        }
    )
    if worst is not None:
        achieved["worst_case"] = dict(worst, over="the identified model and the corners of its parameters' 95 % "
                                                  "intervals (gain, time constant, dead time)")
    # the thesis's view (2.6.3): the same gains on the ZOH model with a perfect speed sensor
    m = pi_mod.loop_margins(gains.tf() * gz.as_control())
    ctrl = pi_mod.PIController(gains, u_min, u_max, **aw)
    sm = simulate_loop(gz, ctrl, [r_step] * n_sim, n_sim).metrics()
    achieved["model"] = {
        "phase_margin_deg": _finite_or_none(m.phase_margin_deg),
        "crossover_rad_s": _finite_or_none(m.crossover_rad_s),
        "gain_margin": _finite_or_none(m.gain_margin),
        "rise_time_s": _finite_or_none(sm.rise_time_max),
        "settling_time_s": _finite_or_none(sm.settling_time_max),
        "overshoot_percent": _finite_or_none(sm.overshoot_pct_max),
        "loop": "the ZOH model of the plant, a perfect speed sensor (thesis 2.6.3)",
    }
    notes += trueloop.margin_warnings(tl.to_dict(), "the loop the firmware closes")
    if worst is not None:
        notes += trueloop.margin_warnings(worst, "at the worst corner of the identified uncertainty")

    model = cfg["delay"]["model"]
    dnum, dden = delay_mod.discrete(model, tau_rt, ts)
    rtt_lo, rtt_hi = (float(x) for x in cfg["delay"]["rtt_range_s"])
    e_rob, e_tau, e_w = predictor.robustness(model, pm, gains, (rtt_lo, rtt_hi))
    robust = {"small_gain": e_rob, "at_rtt_s": e_tau, "at_rad_s": e_w, "rtt_range_s": [rtt_lo, rtt_hi],
              "note": "max |T| |exp(-jw tau) - D_tau| over the round trips: < 1 is robustly stable "
                      "(wncs.design.predictor)"}
    if SmithMode(cfg["smith"]["mode"]) is SmithMode.ADAPTIVE and model == DelayModel.EXACT and tl.settled:
        # the predictor at a steady round trip: the designed step, later by the round trip (the emulated
        # firmware bears it out over p2p and fixed 80 / 300 ms links: tests/sim/test_true_loop.py)
        achieved["network"] = {"rtt_s": tau_rt, "overshoot_percent": tl.overshoot_percent,
                               "settling_time_s": tl.settling_time_s + tau_rt,
                               "loop": "the adaptive Smith predictor with the exact delay model at the round trip "
                                       "delay.tau, after its estimate has settled"}
    if SmithMode(cfg["smith"]["mode"]) is SmithMode.ADAPTIVE and e_rob >= 1.0:
        msg = (f"the adaptive Smith predictor's delay model {model} is not robustly stable over round trips of "
               f"{rtt_lo * 1000:g}-{rtt_hi * 1000:g} ms (delay.rtt_range_s): |T| times its error reaches "
               f"{e_rob:.2f} >= 1 at {e_tau * 1000:.0f} ms, {e_w:.3g} rad/s")
        if not force:
            fix = "slower gains" if model == DelayModel.EXACT else "delay.model = \"exact\""
            raise WncsError(msg + f"; use {fix}, narrow delay.rtt_range_s to your link's, or pass --force to write "
                                  "it anyway")
        notes.append(msg + " (written with --force)")
    dm_est = stability.delay_margin(gains.tf() * gm.as_control())
    dm = tl.delay_margin_s if tl.delay_margin_s is not None else math.inf
    if dm <= tau_rt:
        notes.append(f"the PI loop without a predictor goes unstable at {dm * 1000:.0f} ms of loop delay, "
                     f"within the {tau_rt * 1000:g} ms round trip (delay.tau): only a Smith predictor keeps it stable")
    margin = {
        "phase_margin_deg": achieved["phase_margin_deg"],
        "crossover_rad_s": achieved["crossover_rad_s"],
        "delay_margin_s": _finite_or_none(dm),
        "delay_margin_pm_estimate_s": _finite_or_none(dm_est.delay_s),
        "required_delay_margin_s": float(dm_req),
        "plant_dead_time_s": theta,
        "note": "loop delay (round trip, beyond the plant's own dead time) at which the PI loop without a "
                "predictor becomes unstable (exact sampled-data loop with the encoder's mean speed, "
                "wncs.design.stability.sampled_delay_margin)",
    }
    if worst is not None:
        margin["worst_case_delay_margin_s"] = worst["delay_margin_s"]
    integral_threshold = c.get("integral_threshold", u_max)
    y_full = float(gz.dc_gain) * u_max
    setpoint = setpoint_plan(cfg, y_full, achieved.get("settling_time_s"))
    rps_per_count = 1.0 / (slots * ts)
    lowest = min((r for _, r in setpoint["profile"] if r > 0), default=None)
    if lowest is not None and rps_per_count > 0.1 * lowest:
        notes.append(f"the encoder resolves {rps_per_count:.3g} rps per count at Ts, coarse for setpoints down to "
                     f"{lowest:.3g} rps: set [sensor] slots to the encoder's counts per revolution (now {slots})")
    design = {
        "wncs_design": DESIGN_VERSION,
        "project": design_name(cfg, plant_where if plant_json is not None else (cfg["plant"].get("file") or None)),
        "ts": ts,
        "timing": {"overrun": float(cfg["sampling"]["overrun"])},
        "units": {"input": cfg["plant"]["input_units"], "output": "rps", "time": "s"},
        "plant": {"num": [float(x) for x in num], "den": [float(x) for x in den], "input_delay": theta, **pinfo},
        "plant_discrete": dict(pm.to_dict(), method=Discretisation.ZOH.value if pm_kind is PredictorModel.ENCODER
                               else pm.method, model=pm_kind.value),
        "controller": {
            "design": kind,
            "kp": kp,
            "ki": ki,
            "ki_ts": ki * ts,
            "u_min": u_min,
            "u_max": u_max,
            "anti_windup": c["anti_windup"],
            "integral_threshold": float(integral_threshold),
            "backcalc_gain": float(c["backcalc_gain"]),
            "achieved": achieved,
        },
        "delay": {"model": model, "tau": tau_rt, "num": [float(x) for x in dnum], "den": [float(x) for x in dden],
                  "robustness": robust},
        "smith": {"mode": cfg["smith"]["mode"], "model": cfg["smith"]["model"],
                  "tau_fixed": float(cfg["smith"]["tau_fixed"])},
        "sensor": {"slots": slots, "rps_per_count": rps_per_count},
        "link": _link(cfg, ts),
        "setpoint": setpoint,
        "margins": margin,
        "notes": notes,
    }
    return validate_design(design, "design")


def _need(d, path, kind, where):
    cur = d
    for part in path.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise WncsError(f"{where}: missing key {path}; regenerate it with `wncs design`")
        cur = cur[part]
    if kind == "num" and (isinstance(cur, bool) or not isinstance(cur, (int, float)) or not math.isfinite(cur)):
        raise WncsError(f"{where}: {path} must be a finite number (got {cur!r})")
    if kind == "list" and not (isinstance(cur, list) and cur and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in cur)):
        raise WncsError(f"{where}: {path} must be a non-empty list of numbers")
    if kind == "str" and not isinstance(cur, str):
        raise WncsError(f"{where}: {path} must be a string")
    return cur


#: The longest descriptive string (a note, a source) a design may hold.
MAX_NOTE_CHARS = 400


def _check_strings(d, where: str, path: str = "") -> None:
    """Every string of a design (notes, sources, rules: printed by ``wncs design`` and the reports) is one line
    of printable text of at most :data:`MAX_NOTE_CHARS`: no control character (a terminal escape, a NUL, a line
    break) can ride in a shared file. One line naming the first that is not."""
    if isinstance(d, dict):
        for k, v in d.items():
            if not isinstance(k, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]{1,64}", k):
                raise WncsError(f"{where}: a key under {path or 'the top level'} is not a name of letters, digits "
                                "and '_-.' (write the design again with `wncs design`)")
            _check_strings(v, where, f"{path}.{k}" if path else k)
    elif isinstance(d, list):
        for i, v in enumerate(d):
            _check_strings(v, where, f"{path}[{i}]")
    elif isinstance(d, str):
        bad = next((c for c in d if ord(c) < 32 or 127 <= ord(c) < 160), None)
        if bad is not None or len(d) > MAX_NOTE_CHARS:
            why = f"holds the control character {bad!r}" if bad is not None else f"has {len(d)} characters"
            raise WncsError(f"{where}: {path} {why}; a design's texts are one line of at most {MAX_NOTE_CHARS} "
                            "printable characters (write the design again with `wncs design`)")


def validate_design(d: dict, where: str = "design.json") -> dict:
    """Check a design dict has every key the generator and emulator read."""
    if not isinstance(d, dict):
        raise WncsError(f"{where}: not a design (expected a JSON object); write one with `wncs design`")
    ver = d.get("wncs_design")
    if ver != DESIGN_VERSION:
        raise WncsError(f"{where}: not a wncs design file (wncs_design = {ver!r}, expected {DESIGN_VERSION}); write one with `wncs design`")
    for path, kind in [
        ("ts", "num"), ("plant.num", "list"), ("plant.den", "list"), ("plant_discrete.num", "list"),
        ("plant_discrete.den", "list"), ("controller.kp", "num"), ("controller.ki", "num"), ("controller.ki_ts", "num"),
        ("controller.u_min", "num"), ("controller.u_max", "num"), ("controller.anti_windup", "str"),
        ("controller.integral_threshold", "num"), ("controller.backcalc_gain", "num"),
        ("delay.model", "str"), ("delay.tau", "num"), ("smith.mode", "str"), ("smith.tau_fixed", "num"),
        ("sensor.slots", "num"), ("sensor.rps_per_count", "num"), ("link.baud", "num"), ("link.missed_frames_stop", "num"),
    ]:
        _need(d, path, kind, where)
    ms = d["ts"] * 1000.0
    lo, hi = abi.param("ts_ms").lo, abi.param("ts_ms").hi
    if abs(ms - round(ms)) > 1e-6 or not lo <= round(ms) <= hi:
        raise WncsError(f"{where}: ts = {d['ts']} s is not a whole number of milliseconds between {lo} and {hi} "
                        "(what the boards' timer runs); set sampling.ts and run `wncs design` again")
    lo, hi = abi.param("missed_frames_stop").lo, abi.param("missed_frames_stop").hi
    if not lo <= d["link"]["missed_frames_stop"] <= hi:
        raise WncsError(f"{where}: link.missed_frames_stop = {d['link']['missed_frames_stop']!r} must be {lo}..{hi} "
                        "samples (the plant's failsafe counts missed samples in 8 bits); set [link] failsafe_s")
    for path in ("delay.tau", "smith.tau_fixed"):
        sec, key = path.split(".")
        if not 0 <= d[sec][key] <= 10:
            raise WncsError(f"{where}: {path} = {d[sec][key]!r} must be a delay in seconds between 0 and 10")
    theta = d["plant"].get("input_delay", 0.0)
    if isinstance(theta, bool) or not isinstance(theta, (int, float)) or not math.isfinite(theta) or theta < 0:
        raise WncsError(f"{where}: plant.input_delay must be a number of seconds >= 0 (got {theta!r})")
    if not 1 <= d["sensor"]["slots"] <= 10000 or d["sensor"]["rps_per_count"] <= 0:
        raise WncsError(f"{where}: sensor.slots must be 1..10000 and sensor.rps_per_count > 0")
    if d["plant_discrete"].get("model", PredictorModel.SAMPLED) not in PredictorModel.values():
        raise WncsError(f"{where}: plant_discrete.model must be {_alternatives(PredictorModel)}")
    if len(d["plant_discrete"]["den"]) - 1 > MAX_MODEL_ORDER:
        raise WncsError(f"{where}: plant_discrete has order {len(d['plant_discrete']['den']) - 1}; the firmware "
                        f"runs at most order {MAX_MODEL_ORDER}")
    c = d["controller"]
    if c["u_max"] <= c["u_min"]:
        raise WncsError(f"{where}: controller.u_max must exceed controller.u_min")
    if c["kp"] < 0 or c["ki"] < 0:
        raise WncsError(f"{where}: controller.kp and controller.ki must be >= 0")
    if abs(c["ki_ts"] - c["ki"] * d["ts"]) > 1e-9 * max(1.0, abs(c["ki_ts"])):
        raise WncsError(f"{where}: controller.ki_ts must equal controller.ki * ts")
    if c["anti_windup"] not in AntiWindup.values():
        raise WncsError(f"{where}: controller.anti_windup must be {_alternatives(AntiWindup)}")
    if d["smith"]["mode"] not in SmithMode.values():
        raise WncsError(f"{where}: smith.mode must be {_alternatives(SmithMode)}")
    if d["delay"]["model"] not in DelayModel.values():
        raise WncsError(f"{where}: delay.model {d['delay']['model']!r} is not a known delay model")
    prof = d.get("setpoint", {}).get("profile")
    if not (isinstance(prof, list) and prof and all(isinstance(p, list) and len(p) == 2 and _nums(p) for p in prof)):
        raise WncsError(f"{where}: setpoint.profile must be a list of [time_s, rps] pairs")
    if any(p[1] < 0 for p in prof) or any(b[0] <= a[0] for a, b in zip(prof, prof[1:])) or prof[0][0] < 0:
        raise WncsError(f"{where}: setpoint.profile needs increasing times >= 0 and speeds >= 0")
    over = overrun_fraction(d) if isinstance(d.get("timing", {}), dict) else None
    if isinstance(over, bool) or not isinstance(over, (int, float)) or not math.isfinite(over) or not 0 < over <= 1:
        raise WncsError(f"{where}: timing.overrun must be a fraction of ts in (0, 1] (got {over!r}); set "
                        "[sampling] overrun and run `wncs design` again")
    pot = d["setpoint"].get("pot_full_rps", THESIS_POT_FULL_RPS)
    if isinstance(pot, bool) or not isinstance(pot, (int, float)) or not math.isfinite(pot) or pot <= 0:
        raise WncsError(f"{where}: setpoint.pot_full_rps must be a speed > 0 rps (got {pot!r})")
    _check_strings(d, where)
    auth = d["link"].get("auth", LinkAuth.NONE)  # designs written before the authenticated link: the thesis's
    if auth not in LinkAuth.values():
        raise WncsError(f"{where}: link.auth = {auth!r} must be {_alternatives(LinkAuth)}; set [link] auth and run "
                        "`wncs design` again")
    # the strings that reach generated files: typed by the design ABI (a label, an enum), refused here with the field
    try:
        abi.check_text("project", d.get("project", "unnamed"))
        abi.check_text("plant_method", d["plant_discrete"].get("method", Discretisation.ZOH))
    except WncsError as exc:
        raise WncsError(f"{where}: {exc}") from None
    return d


#: sampling.overrun of a design written before it (the built-in default's, wncs/data/default.toml)
DEFAULT_OVERRUN = 0.5


def overrun_fraction(d: dict):
    """A design's timing.overrun: the fraction of Ts past which a node's loop() is an overrun (as written:
    validate_design checks it)."""
    return d.get("timing", {}).get("overrun", DEFAULT_OVERRUN)


def pot_full_rps(d: dict) -> float:
    """The potentiometer's full scale (rps) of a design; designs written before it existed used the thesis's 200."""
    return float(d.get("setpoint", {}).get("pot_full_rps", THESIS_POT_FULL_RPS))


def thesis_design() -> dict:
    """The thesis reproduction's design: the thesis motor with the thesis's gains (:func:`thesis_config`)."""
    return build_design(thesis_config())


def load_design(path: str | Path | None) -> dict:
    """Read and validate ``design.json``; ``None`` builds the thesis reproduction's design (:func:`thesis_design`)."""
    if path is None:
        return thesis_design()
    return validate_design(read_json(path, "design file"), str(path))


def builtin_design_note(command: str) -> str:
    """The one stderr line of a command given no ``--design``: it runs the thesis motor, and how to pass yours."""
    return (f"{command}: no --design given: this is the built-in thesis motor's design; for your own motor pass "
            "--design design.json (from `wncs design`)")


def summary(d: dict) -> str:
    """A short human summary of a design: always the achieved phase margin, crossover, rise time,
    overshoot and delay margin (``n/a`` where a figure does not exist)."""
    c = d["controller"]
    a = c.get("achieved", {})
    pd = d["plant_discrete"]
    m = d.get("margins") or {}
    sp = d.get("setpoint", {})

    def fmt(v, f="{:.4g}", k=1.0):
        return "n/a" if v is None else f.format(v * k)

    theta = d["plant"].get("input_delay", 0.0) or 0.0
    lines = [
        f"wncs design '{d['project']}'  Ts = {d['ts'] * 1000:g} ms",
        f"  plant G(s)  = {d['plant']['num']} / {d['plant']['den']}"
        + (f" * exp(-{theta:g} s)" if theta else "")
        + f"   (PWM counts -> rps; from {d['plant'].get('source')})",
    ]
    if d["plant"].get("note"):
        lines.append(f"     {d['plant']['note']}")
    lines += [
        f"  plant G(z)  = {[round(x, 6) for x in pd['num']]} / {[round(x, 6) for x in pd['den']]}  ({pd['method']}, coefficients of z^0, z^-1, ...)",
        f"  PI ({c['design']}): kp = {c['kp']:.4g} counts/rps, ki = {c['ki']:.4g} counts/(rps s)  (ki*Ts = {c['ki_ts']:.4g}),"
        f" output {c['u_min']:g}..{c['u_max']:g} counts, anti-windup {c['anti_windup']}",
    ]
    if a.get("rule"):
        lines.append(f"     {a['rule']}")
    def figures(f):
        settle = fmt(f.get("settling_time_s"), "{:.0f}", 1000) + " ms" if f.get("settled", True) else "never"
        return (f"phase margin {fmt(f.get('phase_margin_deg'), '{:.1f}')} deg, gain margin "
                f"{fmt(f.get('gain_margin'), '{:.3g}')}, overshoot {fmt(f.get('overshoot_percent'), '{:.1f}')} %, "
                f"settling {settle}")

    lines += [
        f"     the loop the firmware closes (encoder mean speed of whole counts, limits, anti-windup): "
        f"{figures(a)}, rise time {fmt(a.get('rise_time_s'), '{:.0f}', 1000)} ms, crossover "
        f"{fmt(a.get('crossover_rad_s'), '{:.3g}')} rad/s (step to {a.get('step_rps', 0):.4g} rps)",
    ]
    if a.get("worst_case"):
        lines.append(f"     worst of the model and the {a['worst_case'].get('plants', 1) - 1} corners of its 95 % intervals: "
                     f"{figures(a['worst_case'])}, delay margin "
                     f"{fmt(a['worst_case'].get('delay_margin_s'), '{:.0f}', 1000)} ms")
    if a.get("network"):
        n = a["network"]
        lines.append(f"     over the link at a {n['rtt_s'] * 1000:g} ms round trip (adaptive Smith, exact delay): overshoot "
                     f"{fmt(n.get('overshoot_percent'), '{:.1f}')} %, settling {fmt(n.get('settling_time_s'), '{:.0f}', 1000)} ms"
                     " from the setpoint step")
    if a.get("model"):
        lines.append(f"     on the model with a perfect sensor (thesis 2.6.3): {figures(a['model'])}")
    lines += [
        f"     delay margin {fmt(m.get('delay_margin_s'), '{:.0f}', 1000)} ms of loop delay (PI alone, exact sampled loop;"
        f" round trip delay.tau = {d['delay']['tau'] * 1000:g} ms)",
        f"  delay model {d['delay']['model']} at tau = {d['delay']['tau'] * 1000:g} ms (round trip"
        + (f"; |T| x its error <= {d['delay']['robustness']['small_gain']:.2f} over "
           f"{d['delay']['robustness']['rtt_range_s'][0] * 1000:g}-{d['delay']['robustness']['rtt_range_s'][1] * 1000:g} ms"
           if d["delay"].get("robustness") else "") + ");"
        f" Smith predictor {d['smith']['mode']} (classical fixed delay {d['smith']['tau_fixed'] * 1000:g} ms)",
        f"  encoder {d['sensor']['slots']} counts/rev: {d['sensor']['rps_per_count']:.4g} rps per count at Ts",
    ]
    if sp.get("profile"):
        lines.append(f"  setpoints {', '.join(f'{r:g}' for _, r in sp['profile'])} rps"
                     f" ({sp.get('profile_source', 'given')}); pot full scale {pot_full_rps(d):g} rps;"
                     f" full duty gives {fmt(sp.get('reachable_rps'), '{:.4g}')} rps")
    for note in d.get("notes", []):
        lines.append(f"  warning: {note}")
    return "\n".join(lines)
