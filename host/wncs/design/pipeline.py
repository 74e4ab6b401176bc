"""The design artefact: everything the firmware generator and the emulator need.

``build_design(cfg, plant)`` runs the pipeline on a validated configuration
(:func:`wncs.design.config.load_config`) and an optional identified plant
(``plant.json`` from ``wncs identify``):

1. the continuous plant G(s) (thesis eq. 2.26, or the identified one), in PWM
   counts -> rps;
2. its discretisation at Ts (eq. 2.40-2.44; ZOH by default — the thesis's
   eq. 2.44 is in fact forward Euler, see docs/thesis-errata.md);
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
from pathlib import Path

from wncs.design.config import load_config
from wncs.errors import WncsError
from wncs.fileio import read_json
from wncs.registry import AntiWindup, DelayModel, SmithMode

__all__ = ["build_design", "validate_design", "load_design", "summary", "DESIGN_VERSION"]

DESIGN_VERSION = 1


def _alternatives(variants) -> str:
    """``a, b or c``: a registry enum's names for an error message."""
    names = list(variants)
    return ", ".join(names[:-1]) + " or " + names[-1]


def _finite_or_none(v):
    """JSON has no nan/inf: unreachable or unbounded figures are written as null."""
    return float(v) if v is not None and math.isfinite(float(v)) else None


def _plant_from_json(pj: dict, where: str) -> tuple[list, list, dict]:
    for key in ("num", "den"):
        v = pj.get(key)
        if not (isinstance(v, list) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise WncsError(f"{where}: '{key}' must be a non-empty list of numbers (continuous, descending powers of s)")
    units = pj.get("units", {})
    if units.get("output", "rps") == "rpm":
        # the design works in rps (2.5 rps per encoder count at 20 slots, 20 ms): rescale G by 1/60
        num = [x / 60.0 for x in pj["num"]]
        note = "converted from rpm to rps (divided by 60)"
    else:
        num = list(pj["num"])
        note = None
    info = {"source": where, "fit_percent": pj.get("fit_percent")}
    if note:
        info["note"] = note
    return num, list(pj["den"]), info


def build_design(cfg: dict, plant_json: dict | None = None, plant_where: str | None = None) -> dict:
    """Run the design pipeline.

    Parameters
    ----------
    cfg : dict
        A validated configuration (:func:`wncs.design.config.load_config`).
    plant_json : dict, optional
        An identified plant (``plant.json``); overrides ``cfg["plant"]``.
    plant_where : str, optional
        Where ``plant_json`` came from, for error messages and provenance.

    Returns
    -------
    dict
        The ``design.json`` content (docs/formats.md).
    """
    # deferred: python-control and scipy add 1-5 s (measured); gen-firmware and simulate load a
    # design file through this module and need neither
    import control

    from wncs.design import delay as delay_mod
    from wncs.design import pi as pi_mod
    from wncs.design import stability
    from wncs.design.discretize import c2d
    from wncs.design.metrics import simulate_loop

    ts = float(cfg["sampling"]["ts"])
    if plant_json is not None:
        num, den, pinfo = _plant_from_json(plant_json, plant_where or "plant.json")
    else:
        num, den = list(cfg["plant"]["num"]), list(cfg["plant"]["den"])
        pinfo = {"source": cfg.get("_source", "built-in defaults")}
    method = cfg["controller"]["discretization"]
    gz = c2d(num, den, ts, method)
    if not all(abs(p) < 1 for p in gz.poles):
        raise WncsError("the plant model is not stable (a pole outside the unit circle); check plant.num/plant.den")

    c = cfg["controller"]
    u_min, u_max = float(cfg["actuator"]["min"]), float(cfg["actuator"]["max"])
    kind = c["design"]
    achieved = {}
    if kind == "gains":
        kp, ki = float(c["kp"]), float(c["ki"])
    elif kind == "root-locus":
        rl = pi_mod.design_root_locus(gz, c["zeta"], c["wd_ws"], ts)
        kp, ki = float(rl.kp), float(rl.ki)
        achieved["dominant_pole"] = [float(rl.pole.real), float(rl.pole.imag)]
        achieved["zero"] = float(rl.zero)
    else:
        tn = pi_mod.design_tuner(gz, ts, phase_margin_deg=c["phase_margin_deg"], crossover_rad_s=c.get("crossover_rad_s"))
        kp, ki = float(tn.kp), float(tn.ki)
    gains = pi_mod.PIGains(kp, ki, ts)
    m = pi_mod.loop_margins(gains.tf() * gz.as_control())
    achieved.update(
        {
            "phase_margin_deg": _finite_or_none(m.phase_margin_deg),
            "crossover_rad_s": _finite_or_none(m.crossover_rad_s),
            "gain_margin": _finite_or_none(m.gain_margin),
        }
    )
    # a mid-range step (half the actuator range's steady speed), with the actuator limits
    r_step = 0.5 * (u_max + u_min) * gz.dc_gain
    ctrl = pi_mod.PIController(gains, u_min, u_max, anti_windup=c["anti_windup"],
                               integral_threshold=c.get("integral_threshold"), backcalc_gain=c["backcalc_gain"])
    sm = simulate_loop(gz, ctrl, [r_step] * 150, 150).metrics()
    achieved.update(
        {
            "step_rps": r_step,
            "rise_time_s": _finite_or_none(sm.rise_time_max),
            "settling_time_s": _finite_or_none(sm.settling_time_max),
            "overshoot_percent": _finite_or_none(sm.overshoot_pct_max),
        }
    )

    dcfg = cfg["delay"]
    tau = float(dcfg["tau"])
    model = dcfg["model"]
    dnum, dden = delay_mod.discrete(model, tau, ts)
    plant_c = control.tf(num, den)
    dm = stability.delay_margin(gains.tf() * gz.as_control())
    margin = {
        "phase_margin_deg": achieved["phase_margin_deg"],
        "crossover_rad_s": achieved["crossover_rad_s"],
        "delay_margin_s": _finite_or_none(stability.discrete_critical_delay(
            plant_c, gains.tf(), ts)),
        "delay_margin_pm_estimate_s": _finite_or_none(dm.delay_s),
        "note": "loop delay (round trip) at which the PI loop without a predictor becomes unstable "
                "(exact sampled-data analysis, wncs.design.stability.discrete_critical_delay)",
    }

    slots = int(cfg["sensor"]["slots"])
    integral_threshold = c.get("integral_threshold", u_max)
    design = {
        "wncs_design": DESIGN_VERSION,
        "project": cfg["project"]["name"],
        "ts": ts,
        "units": {"input": cfg["plant"]["input_units"], "output": "rps", "time": "s"},
        "plant": {"num": [float(x) for x in num], "den": [float(x) for x in den], **pinfo},
        "plant_discrete": gz.to_dict(),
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
        "delay": {"model": model, "tau": tau, "num": [float(x) for x in dnum], "den": [float(x) for x in dden]},
        "smith": {"mode": cfg["smith"]["mode"], "tau_fixed": float(cfg["smith"]["tau_fixed"])},
        "sensor": {"slots": slots, "rps_per_count": 1.0 / (slots * ts)},
        "link": {"baud": int(cfg["link"]["baud"]), "missed_frames_stop": int(cfg["link"]["missed_frames_stop"])},
        "setpoint": {"profile": [[float(a), float(b)] for a, b in cfg["setpoint"]["profile"]]},
        "margins": margin,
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
    if not 0 < d["ts"] <= 1:
        raise WncsError(f"{where}: ts must be in (0, 1] s (got {d['ts']})")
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
    if not (isinstance(prof, list) and prof and all(isinstance(p, list) and len(p) == 2 for p in prof)):
        raise WncsError(f"{where}: setpoint.profile must be a list of [time_s, rps] pairs")
    return d


def load_design(path: str | Path | None) -> dict:
    """Read and validate ``design.json``; ``None`` builds the thesis motor's design."""
    if path is None:
        return build_design(load_config())
    return validate_design(read_json(path, "design file"), str(path))


def summary(d: dict) -> str:
    """A short human summary of a design."""
    c = d["controller"]
    a = c.get("achieved", {})
    pd = d["plant_discrete"]

    def fmt(v, f="{:.4g}"):
        return "n/a" if v is None else f.format(v)

    lines = [
        f"wncs design '{d['project']}'  Ts = {d['ts'] * 1000:g} ms",
        f"  plant G(s)  = {d['plant']['num']} / {d['plant']['den']}   (PWM counts -> rps; from {d['plant'].get('source')})",
        f"  plant G(z)  = {[round(x, 6) for x in pd['num']]} / {[round(x, 6) for x in pd['den']]}  ({pd['method']}, coefficients of z^0, z^-1, ...)",
        f"  PI ({c['design']}): kp = {c['kp']:.4g} counts/rps, ki = {c['ki']:.4g} counts/(rps s)  (ki*Ts = {c['ki_ts']:.4g}),"
        f" output {c['u_min']:g}..{c['u_max']:g} counts, anti-windup {c['anti_windup']}",
        f"     phase margin {fmt(a.get('phase_margin_deg'), '{:.1f}')} deg at {fmt(a.get('crossover_rad_s'), '{:.2f}')} rad/s,"
        f" rise time {fmt(a.get('rise_time_s') and a['rise_time_s'] * 1000, '{:.0f}')} ms,"
        f" overshoot {fmt(a.get('overshoot_percent'), '{:.1f}')} %",
        f"  delay model {d['delay']['model']} at tau = {d['delay']['tau'] * 1000:g} ms (round trip);"
        f" Smith predictor {d['smith']['mode']} (classical fixed delay {d['smith']['tau_fixed'] * 1000:g} ms)",
    ]
    m = d.get("margins") or {}
    if m.get("delay_margin_s") is not None:
        lines.append(f"  PI loop without predictor goes unstable beyond {m['delay_margin_s'] * 1000:.0f} ms of loop delay")
    return "\n".join(lines)
