"""Project configuration: the ``wncs.toml`` format.

A project file overrides the built-in defaults (the thesis motor, in
``wncs/data/default.toml``). The whole file is validated before anything is
computed: unknown sections or keys and bad values are errors that name the
key, e.g. ``wncs.toml: controller.kp must be a number > 0 (got "abc")``.
"""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Callable

from wncs import abi
from wncs.errors import WncsError
from wncs.fileio import read_toml
from wncs.design.thesis import THESIS_GAINS
from wncs.registry import (TABLE_MAX_MS, AntiWindup, DelayModel, Discretisation, GainsChoice, LinkAuth,
                           PredictorModel, SmithMode)

__all__ = ["load_config", "default_config", "thesis_config", "apply_gains_choice", "GAINS_CHOICES", "SCHEMA",
           "validate_config"]

#: ``wncs design --gains``: the tuner (default), the thesis's root locus, or the thesis's own gains.
GAINS_CHOICES = GainsChoice.values()

#: The thesis's setpoint profile (rps) as played by the thesis-motor design and its sketches.
THESIS_SETPOINT_PROFILE = [[0.0, 100.0], [4.0, 150.0], [8.0, 60.0], [12.0, 120.0]]
#: The thesis's potentiometer full scale, 0..200 rps (3.10).
THESIS_POT_FULL_RPS = 200.0


def _num(lo=None, hi=None, lo_open=False, hi_open=False, integer=False):
    def check(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            return "an integer" if integer else "a number"
        if not math.isfinite(v):
            return "a finite number"
        if lo is not None and (v < lo or (lo_open and v == lo)):
            return f"a number {'>' if lo_open else '>='} {lo}"
        if hi is not None and (v > hi or (hi_open and v == hi)):
            return f"a number {'<' if hi_open else '<='} {hi}"
        return None

    return check


def _choice(*options):
    def check(v):
        if v not in options:
            return "one of " + ", ".join(f'"{o}"' for o in options)
        return None

    return check


def _str(v):
    return None if isinstance(v, str) and v else "a non-empty string"


def _project_name(v):
    """The design's name: the design ABI's ``project`` label (it reaches every generated file's banner)."""
    try:
        abi.check_text("project", v)
    except WncsError:
        t = abi.text("project")
        return f"a name of 1..{t.max_len} letters, digits, spaces, '-', '_' and '.'"
    return None


def _poly(v):
    if not isinstance(v, list) or not v or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v
    ):
        return "a non-empty list of numbers (coefficients, descending powers of s)"
    if v[0] == 0:
        return "a list whose first (highest-power) coefficient is not 0"
    return None


def _profile(v):
    msg = "\"auto\" or a list of [time_s, rps] pairs with increasing times >= 0 and speeds >= 0"
    if v == "auto":
        return None
    if not isinstance(v, list) or not v:
        return msg
    last = -1.0
    for p in v:
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p)):
            return msg
        if p[0] < 0 or p[0] <= last or p[1] < 0 or not all(math.isfinite(x) for x in p):
            return msg
        last = p[0]
    return None


def _auto_or(check):
    """``"auto"`` or whatever ``check`` accepts."""
    def inner(v):
        if v == "auto":
            return None
        need = check(v)
        return f'"auto" or {need}' if need else None

    return inner


def _rtt_range(v):
    """``[lo, hi]`` round trips in s, ``0 <= lo <= hi``, at most the firmware's delay table."""
    ok = isinstance(v, list) and len(v) == 2 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    if not ok or not 0 <= v[0] <= v[1] <= TABLE_MAX_MS / 1000:
        return f"[lo, hi] in seconds with 0 <= lo <= hi <= {TABLE_MAX_MS / 1000:g}"
    return None


def _ts_ms(v):
    """Sampling times the boards can run: a whole number of ms within the design ABI's ``ts_ms`` range."""
    lo, hi = abi.param("ts_ms").lo, abi.param("ts_ms").hi
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return "a number of seconds"
    ms = v * 1000.0
    if abs(ms - round(ms)) > 1e-6 or not lo <= round(ms) <= hi:
        return f"a whole number of milliseconds between {lo / 1000:g} and {hi / 1000:g} s (the boards' timer)"
    return None


#: section -> key -> (validator, required). Validators return None or the
#: description of what the value must be.
SCHEMA: dict[str, dict[str, tuple[Callable[[Any], str | None], bool]]] = {
    "project": {"name": (_project_name, True)},
    "plant": {
        "num": (_poly, True),
        "den": (_poly, True),
        "input_units": (_choice("pwm", "volts"), True),
        "output_units": (_choice("rps", "rpm", "rad/s"), True),
        "input_delay": (_num(0, 10), True),
        "file": (_str, False),
    },
    "sampling": {"ts": (_ts_ms, True), "overrun": (_num(0, 1, lo_open=True), True)},
    "actuator": {"min": (_num(), True), "max": (_num(), True)},
    "sensor": {"slots": (_num(1, 10000, integer=True), True)},
    "controller": {
        "design": (_choice("gains", "root-locus", "tuner"), True),
        "kp": (_num(0), True),
        "ki": (_num(0), True),
        "anti_windup": (_choice(*AntiWindup.values()), True),
        "backcalc_gain": (_num(0, 1), True),
        "integral_threshold": (_num(), False),
        "zeta": (_num(0, 1, lo_open=True, hi_open=True), True),
        "wd_ws": (_num(0, 0.5, lo_open=True, hi_open=True), True),
        "phase_margin_deg": (_num(1, 89), True),
        "crossover_rad_s": (_num(0, lo_open=True), False),
        "min_delay_margin_s": (_auto_or(_num(0, 10)), True),
        "discretization": (_choice(*Discretisation.values()), True),
    },
    "delay": {
        "model": (_choice(*DelayModel.values()), True),
        "tau": (_num(0, 10), True),
        "rtt_range_s": (_rtt_range, True),
    },
    "smith": {
        "mode": (_choice(*SmithMode.values()), True),
        "model": (_choice(*PredictorModel.values()), True),
        "tau_fixed": (_num(0, 10), True),
    },
    "link": {
        "baud": (_choice(9600, 19200, 38400, 57600, 115200, 230400, 460800), True),
        # the failsafe: the plant stops the motor after this long without fresh control (s); the
        # older form missed_frames_stop (samples) is still accepted instead of it, not with it
        "failsafe_s": (_num(0, 5.0, lo_open=True), False),
        "missed_frames_stop": (_num(1, 254, integer=True), False),  # the plant counts missed samples in 8 bits
        # the controller predicts a sensor frame this long after its expected arrival (s, < Ts; "auto": Ts/2)
        "overdue_s": (_auto_or(_num(0, 1.0, lo_open=True)), False),
        # the link's frames tagged with the pair's key (Chaskey-12, 32 bits) or not ("none": the thesis's link)
        "auth": (_choice(*LinkAuth.values()), False),
    },
    "setpoint": {"profile": (_profile, True), "pot_full_rps": (_auto_or(_num(0, lo_open=True)), True)},
}


def default_config() -> dict:
    """The built-in project (the thesis motor) as a plain dict."""
    text = resources.files("wncs").joinpath("data/default.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def validate_config(cfg: dict, where: str = "wncs.toml") -> dict:
    """Check every section and key of ``cfg`` against :data:`SCHEMA`.

    Raises
    ------
    WncsError
        On the first unknown section/key, missing required key or bad value,
        naming it as ``section.key``.
    """
    for section, body in cfg.items():
        if section not in SCHEMA:
            raise WncsError(f"{where}: unknown section [{section}]; known sections: {', '.join(SCHEMA)}")
        if not isinstance(body, dict):
            raise WncsError(f"{where}: [{section}] must be a table of keys")
        for key, value in body.items():
            if key not in SCHEMA[section]:
                raise WncsError(
                    f"{where}: unknown key {section}.{key}; known keys of [{section}]: {', '.join(SCHEMA[section])}"
                )
            check, _ = SCHEMA[section][key]
            need = check(value)
            if need:
                raise WncsError(f"{where}: {section}.{key} must be {need} (got {value!r})")
    for section, keys in SCHEMA.items():
        for key, (_, required) in keys.items():
            if required and key not in cfg.get(section, {}):
                raise WncsError(f"{where}: missing key {section}.{key}")
    link = cfg.get("link", {})
    if ("failsafe_s" in link) == ("missed_frames_stop" in link):
        raise WncsError(f"{where}: give exactly one of link.failsafe_s (s without fresh control before the plant "
                        f"stops the motor, e.g. 0.3) and the older link.missed_frames_stop (samples)")
    if cfg["actuator"]["max"] <= cfg["actuator"]["min"]:
        raise WncsError(f"{where}: actuator.max must be greater than actuator.min")
    if len(cfg["plant"]["num"]) > len(cfg["plant"]["den"]):
        raise WncsError(f"{where}: plant.num has more coefficients than plant.den (the plant must be proper)")
    return cfg


def load_config(path: str | Path | None = None) -> dict:
    """Load a project file over the built-in defaults and validate it.

    Parameters
    ----------
    path : str or Path, optional
        A ``wncs.toml``. Without it the built-in thesis-motor project is used.

    Returns
    -------
    dict
        The merged, validated configuration. ``cfg["_source"]`` names where it
        came from, ``cfg["_dir"]`` the folder relative paths resolve from and
        ``cfg["_named"]`` whether the file set ``project.name``, ``cfg["_file"]``
        the file (None for the built-in defaults).
    """
    cfg = default_config()
    where = "built-in defaults"
    base = Path.cwd()
    if path is not None:
        path = Path(path)
        where = str(path)
        if not path.exists():
            raise WncsError(f"config file {path} does not exist; check the path or omit --config for the thesis defaults")
        user = read_toml(path, "config file")  # binary, invalid UTF-8 or bad TOML: one line
        # validate the user's own keys first so errors name their file
        for section, body in user.items():
            if section not in SCHEMA:
                raise WncsError(f"{path}: unknown section [{section}]; known sections: {', '.join(SCHEMA)}")
            if not isinstance(body, dict):
                raise WncsError(f"{path}: [{section}] must be a table of keys")
            if section == "link" and "missed_frames_stop" in body and "failsafe_s" not in body:
                cfg["link"].pop("failsafe_s", None)  # the older form replaces the default failsafe time
            cfg.setdefault(section, {}).update(copy.deepcopy(body))
        base = path.resolve().parent
    validate_config(cfg, where)
    cfg["_source"] = where
    cfg["_dir"] = str(base)
    # whether project.name was given by the user (else the design is named after its plant file or
    # its config file: "thesis-motor" only for the built-in defaults, wncs.design.pipeline.design_name)
    cfg["_named"] = path is not None and "name" in user.get("project", {})
    cfg["_file"] = str(path) if path is not None else None
    return cfg


def apply_gains_choice(cfg: dict, choice: str | None) -> dict:
    """``--gains``: ``tuner`` / ``root-locus`` set ``controller.design``; ``thesis`` the thesis's
    implemented gains (Kp = 1.69, Ki = 7.44 1/s, 2.6.3.1) as ``design = "gains"``."""
    if choice is None:
        return cfg
    if choice not in GAINS_CHOICES:
        raise WncsError(f"--gains must be one of {', '.join(GAINS_CHOICES)} (got {choice!r})")
    c = cfg["controller"]
    if choice == GainsChoice.THESIS:
        c.update(design="gains", kp=THESIS_GAINS["tuner_kp"], ki=THESIS_GAINS["tuner_ki"])
    else:
        c["design"] = choice
    return cfg


def thesis_config() -> dict:
    """The thesis reproduction's project: the built-in motor with the thesis's gains, anti-windup, delay model,
    predictor model, setpoints and pot.

    ``wncs reproduce``, the scenarios and the goldens use it (:func:`wncs.design.pipeline.load_design`
    with no file), so their numbers do not depend on the tuner.
    """
    cfg = load_config()
    apply_gains_choice(cfg, "thesis")
    cfg["controller"]["anti_windup"] = AntiWindup.THESIS.value   # its section 2.7 rule, as the thesis ran it
    cfg["delay"]["model"] = DelayModel.DFR.value                 # its best approximation (4.9, Table 4.3)
    cfg["smith"]["model"] = PredictorModel.SAMPLED.value         # its G(z), the speed at the tick
    cfg["setpoint"]["profile"] = [list(p) for p in THESIS_SETPOINT_PROFILE]
    cfg["setpoint"]["pot_full_rps"] = THESIS_POT_FULL_RPS
    cfg["link"]["auth"] = LinkAuth.NONE.value  # the thesis's link, as its figures were measured on
    validate_config({k: v for k, v in cfg.items() if not k.startswith("_")}, "thesis project")
    cfg["_source"] = "built-in thesis motor (thesis gains)"
    return cfg
