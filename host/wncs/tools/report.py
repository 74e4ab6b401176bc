"""Plots, progress and the Markdown report of ``wncs reproduce``.

:func:`reproduce` recomputes the thesis's tables beside the values it
printed and regenerates its figures:

* the PI gains of section 2.6.3 (root locus eq. 2.59-2.66 and the tuner of
  2.6.3.1) with :mod:`wncs.design.pi`;
* Table 4.1 (online delay estimate) with :mod:`wncs.design.rtt` from the table's own
  send/receive stamps;
* Table 4.3 (ISE of the delay series) with :func:`wncs.design.delay.ise_table`, and
  the step responses of fig. 4.9;
* Table 5.1 (phase margin against delay) and the delay margins with
  :mod:`wncs.design.stability`, with the Nyquist/polar plots of fig. 5.1-5.11;
* the scenario responses of fig. 2.26, 3.19-3.22, 4.19-4.38 from the emulator
  (:mod:`wncs.sim.scenarios`), with a metrics table comparing PI, classical and
  adaptive Smith and the DFR, Pade and exact delay models.

Everything is rendered into a staging folder inside the output folder; only
when every step succeeded are the files moved into place (each with
:func:`os.replace`), ``README.md`` last, so a failed run leaves no
half-written report (an older report in the folder stays as it was; a folder
the failed run created is removed). The folder must be new, empty or an
earlier report (its ``.wncs-reproduce`` manifest): the same rule as
``gen-firmware`` (:func:`wncs.fileio.claim_folder`), so another folder's files
are never overwritten.

The thesis's printed values (the "thesis" columns) are transcribed from it;
every "wncs" value is computed here.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import control
import numpy as np
from matplotlib.figure import Figure

from wncs import __version__
from wncs.design import delay
from wncs.design import stability as st
from wncs.design.discretize import DiscreteTF, c2d
from wncs.design.pi import PIGains, analyse_gains, design_root_locus, design_tuner, loop_margins
from wncs.design.pipeline import load_design, summary
from wncs.design.rtt import estimate_trace
from wncs.errors import WncsError
from wncs.fileio import atomic_savefig, atomic_write_text, check_writable_tree, claim_folder, write_manifest
from wncs.registry import SERIES_DELAY_MODELS, ControllerKind, Discretisation, NetworkPreset
from wncs.sim import scenarios
from wncs.sim.runner import run_scenario

__all__ = [
    "Progress",
    "save_figure",
    "plot_result",
    "plot_delay_steps",
    "md_table",
    "fmt",
    "pi_gain_rows",
    "table_4_1",
    "table_4_3",
    "table_5_1",
    "margin_rows",
    "THESIS_TABLE_4_1",
    "THESIS_TABLE_4_3",
    "THESIS_TABLE_5_1",
    "QUICK_SCENARIOS",
    "ERRATA_LINK",
    "MANIFEST",
    "ReproduceResult",
    "reproduce",
]

#: The list of files ``reproduce`` wrote into its folder (:func:`wncs.fileio.claim_folder`).
MANIFEST = ".wncs-reproduce"

#: Relative link from ``DIR/README.md`` to the errata (maintained in docs/).
ERRATA_LINK = "../docs/thesis-errata.md"

from wncs.design.thesis import (  # noqa: E402  (re-exported: the report's reference values)
    THESIS_EQ_2_44,
    THESIS_GAINS,
    THESIS_RL_TARGET,
    THESIS_TABLE_4_1,
    THESIS_TABLE_4_3,
    THESIS_TABLE_4_3_AVERAGE,
    THESIS_TABLE_5_1,
)

#: The scenarios ``--quick`` runs (each family once, and the relay-network comparison).
QUICK_SCENARIOS = ("wired-pi", "pi-80", "pi-400", "pi-relay", "smith-300", "smith60-relay-1",
                   "adaptive-dfr-relay", "adaptive-pade-relay", "adaptive-exact-relay")


# --------------------------------------------------------------------------- progress


class Progress:
    """A progress bar on stderr: one updating line per step on a terminal, plain lines otherwise.

    Parameters
    ----------
    total : int
        Number of steps.
    stream : file, optional
        Default ``sys.stderr``.
    width : int
        Bar width in characters.
    """
    def __init__(self, total: int, stream=None, width: int = 28):
        self.total = max(int(total), 1)
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.n = 0
        self.t0 = time.monotonic()
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())

    def step(self, label: str) -> None:
        """Announce the next step (``label``)."""
        self.n += 1
        n = min(self.n, self.total)
        if self.tty:
            fill = int(round(self.width * (n - 1) / self.total))
            bar = "#" * fill + "-" * (self.width - fill)
            self.stream.write(f"\r\x1b[K[{bar}] {n}/{self.total} {label}")
        else:
            self.stream.write(f"[{n}/{self.total}] {label}\n")
        self.stream.flush()

    def done(self, label: str = "done") -> None:
        """Finish the bar (a full bar and a newline on a terminal)."""
        dt = time.monotonic() - self.t0
        if self.tty:
            self.stream.write(f"\r\x1b[K[{'#' * self.width}] {self.total}/{self.total} {label} ({dt:.1f} s)\n")
        else:
            self.stream.write(f"[{self.total}/{self.total}] {label} ({dt:.1f} s)\n")
        self.stream.flush()


# --------------------------------------------------------------------------- figures


def save_figure(fig, path) -> Path:
    """Render ``fig`` to PNG at ``path`` atomically (:func:`wncs.fileio.atomic_savefig`)."""
    path = Path(path)
    atomic_savefig(fig, path, dpi=100)
    return path


def _get(res, *names):
    for n in names:
        v = getattr(res, n, None)
        if v is not None:
            return np.asarray(v, dtype=float)
    return None


def plot_result(res, path, title: str, metrics=None, bound=None) -> Path:
    """The thesis-style response of one run: speed, duty and the delay estimate against time.

    Panels (shared time axis: the controller's clock, s, as the thesis
    logged on the controller node): (a) setpoint and speed (rps; measured,
    the true speed at each sample's plant tick when the result has it, and
    the eq. 4.16 bound if given); (b) duty (PWM counts 0..255, the C controller's and the float
    reference's if present); (c) RTT estimate and the true round trip (ms),
    omitted for a loop without a link.

    Parameters
    ----------
    res : emulator result
    path : str or Path
        PNG written atomically.
    title : str
    metrics : ScenarioMetrics, optional
        Shown in the title line.
    bound : array_like, optional
        The eq. 4.16 bound ``y_b`` at ``res.t``.
    """
    t = _get(res, "t")
    rtt_est, rtt_true = _get(res, "rtt_est"), _get(res, "rtt_true")
    has_link = rtt_est is not None and np.any(np.isfinite(rtt_est)) and np.nanmax(np.abs(rtt_est)) > 0
    n_ax = 3 if has_link else 2
    fig = Figure(figsize=(9, 2.6 * n_ax + 0.6))
    axes = fig.subplots(n_ax, 1, sharex=True)
    ax = axes[0]
    ax.step(t, _get(res, "r"), where="post", color="k", lw=1.0, label="setpoint")
    ax.plot(t, _get(res, "y"), color="tab:blue", lw=0.9, label="measured speed (encoder)")
    yt = _get(res, "speed_true")
    if yt is not None and yt.shape == t.shape:
        ax.plot(t, yt, color="tab:orange", lw=0.8, alpha=0.9, label="true speed at the sample's tick")
    if bound is not None:
        ax.plot(t, bound, "g--", lw=0.8, label="eq. 4.16 bound (delay-free loop, delayed)")
    ax.set_ylabel("speed (rps)")
    ax.set_ylim(bottom=min(0.0, ax.get_ylim()[0]))
    ax.grid(True, lw=0.3)
    ax.legend(loc="lower right", fontsize=7)
    ax = axes[1]
    ax.step(t, _get(res, "duty"), where="post", color="tab:red", lw=0.8, label="duty (C controller)")
    dref = _get(res, "duty_ref")
    if dref is not None and dref.shape == t.shape and np.any(np.isfinite(dref)):
        ax.step(t, dref, where="post", color="0.4", lw=0.6, ls=":", label="duty (float reference)")
    ax.set_ylabel("duty (PWM counts)")
    ax.set_ylim(-5, 260)
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper right", fontsize=7)
    if has_link:
        ax = axes[2]
        if rtt_true is not None:
            ax.plot(t, rtt_true * 1e3, color="k", lw=0.9, label="true round trip")
        ax.step(t, rtt_est * 1e3, where="post", color="tab:purple", lw=0.8, label="RTT estimate (C)")
        ax.set_ylabel("delay (ms)")
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time (s)")
    line = title
    if metrics is not None:
        line += (f"\nIAE {fmt(metrics.iae)} rps s (bound {fmt(metrics.iae_bound)}, ratio {fmt(metrics.iae_ratio, 3)}),"
                 f" overshoot {fmt(metrics.overshoot_percent, 3)} %")
    fig.suptitle(line, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_delay_steps(path, taus=(0.04, 0.12, 0.24, 0.30, 1.0), kinds=None, horizon_factor: float = 4.0) -> Path:
    """Fig. 4.9: unit-step responses of the exact delay and each series of Table 4.2.

    One panel per delay; each series is :func:`wncs.design.delay.continuous`
    simulated by :func:`control.step_response` on a grid of ``tau/200``.
    """


    kinds = SERIES_DELAY_MODELS if kinds is None else kinds
    fig = Figure(figsize=(11, 2.4 * math.ceil(len(taus) / 2) + 0.5))
    axes = np.atleast_1d(fig.subplots(math.ceil(len(taus) / 2), 2)).ravel()
    for ax, tau in zip(axes, taus):
        tt = np.linspace(0.0, horizon_factor * tau, 801)
        ax.step([0, tau, tt[-1]], [0, 1, 1], where="post", color="k", lw=1.4, label="exact delay")
        for k in kinds:
            resp = control.step_response(delay.continuous(k, tau), T=tt)
            ax.plot(resp.time, np.squeeze(resp.outputs), lw=0.9, label=k)
        ax.set_title(f"tau = {tau:g} s", fontsize=9)
        ax.set_ylim(-1.2, 1.6)
        ax.grid(True, lw=0.3)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("output")
    for ax in axes[len(taus):]:
        ax.axis("off")
    axes[0].legend(fontsize=7, ncol=2, loc="lower right")
    fig.suptitle("Step responses of the delay and its approximations (thesis fig. 4.9)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


# --------------------------------------------------------------------------- tables


def fmt(v, digits: int = 4) -> str:
    """A number for a table: ``digits`` significant figures, '-' for None/nan."""
    if v is None:
        return "-"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def md_table(header, rows) -> str:
    """A GitHub Markdown table."""
    out = ["| " + " | ".join(map(str, header)) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def pi_gain_rows(design: dict) -> list[tuple]:
    """Section 2.6.3: (quantity, thesis, wncs, note) rows of the root locus and the tuner.

    The root locus is redrawn on the thesis's own model (eq. 2.44) and on the
    correct ZOH model; the tuner is run at the margins the thesis gains
    achieve (which must return 1.69 / 7.44) and at its default target.
    """
    ts = float(design["ts"])
    # the thesis's section works on the ZOH model with the speed at the tick (not the predictor's model,
    # which by default is the plant as the encoder measures it)
    zoh = c2d(design["plant"]["num"], design["plant"]["den"], ts, input_delay=design["plant"].get("input_delay", 0.0))
    thesis_model = DiscreteTF(THESIS_EQ_2_44[0], THESIS_EQ_2_44[1], ts)
    zeta, wdws = THESIS_RL_TARGET
    rl = design_root_locus(thesis_model, zeta, wdws, ts)
    rlz = design_root_locus(zoh, zeta, wdws, ts)
    rl_rise = analyse_gains(zoh, rl.gains).step.rise_time
    tg = PIGains(THESIS_GAINS["tuner_kp"], THESIS_GAINS["tuner_ki"], ts)
    m = loop_margins(tg.tf() * zoh.as_control())
    # the tuner run back at the thesis gains' own margins: only where they have a gain crossover (on a
    # plant whose loop gain with them stays below 1, e.g. a motor 20x weaker, PM and crossover are inf)
    has_pm = math.isfinite(m.phase_margin_deg) and math.isfinite(m.crossover_rad_s)
    back = design_tuner(zoh, ts, m.phase_margin_deg, m.crossover_rad_s) if has_pm else None
    default = design_tuner(zoh, ts)
    tuner_rise = analyse_gains(zoh, tg).step.rise_time
    g = THESIS_GAINS
    back_note = (f"tuner at the thesis gains' own PM {fmt(m.phase_margin_deg)} deg / {fmt(m.crossover_rad_s)} rad/s; "
                 if has_pm else "the thesis gains have no gain crossover on this plant (|L| < 1): nothing to tune "
                 "back to; ")
    return [
        ("root locus: PI zero Kp/K (eq. 2.63)", g["rl_zero"], fmt(rl.zero), f"ZOH model: {fmt(rlz.zero)}"),
        ("root locus: K (eq. 2.65)", g["rl_K"], fmt(rl.K), f"ZOH model: {fmt(rlz.K)}"),
        ("root locus: Kp (eq. 2.66)", g["rl_kp"], fmt(rl.kp), f"ZOH model: {fmt(rlz.kp)}"),
        ("root locus: Ki per sample (eq. 2.66)", g["rl_ki_ts"], fmt(rl.ki_ts),
         f"ZOH model: {fmt(rlz.ki_ts)}; = {fmt(rl.ki)} 1/s continuous"),
        ("root locus: rise time (s, 2.7)", g["rl_rise_s"], fmt(rl_rise, 3), "10-90 %, ZOH model, linear loop"),
        ("tuner: Kp (2.6.3.1)", g["tuner_kp"], fmt(back.kp if back else None),
         back_note + f"default target (60 deg, 2/tau): {fmt(default.kp)}"),
        ("tuner: Ki (1/s, eq. 2.68)", g["tuner_ki"], fmt(back.ki if back else None),
         f"default target: {fmt(default.ki)}"),
        ("tuner: rise time (s, 2.7)", g["tuner_rise_s"], fmt(tuner_rise, 3), "10-90 %, ZOH model, linear loop"),
        ("tuner gains: phase margin (deg)", "-", fmt(m.phase_margin_deg), f"at {fmt(m.crossover_rad_s)} rad/s"),
        ("tuner gains: gain margin", "-", fmt(m.gain_margin), "at the Nyquist frequency"),
    ]


def table_4_1(ts: float = 0.02) -> list[tuple]:
    """Table 4.1 recomputed: (sample ms, thesis t_m, wncs t_m) from the table's own stamps.

    Events: each byte is sent at its row's ``t_1``; a byte reappears in the
    "Received data" column at that row's ``t_2`` (0 = nothing came back).
    """
    sent = {row[0]: row[1] for row in THESIS_TABLE_4_1}
    events = [(t1, "send", b) for b, t1, *_ in THESIS_TABLE_4_1]
    events += [(t2, "recv", rb) for _, _, t2, rb, _, _ in THESIS_TABLE_4_1 if rb and rb in sent]
    events.sort(key=lambda e: (e[0], e[1] == "send"))  # a receive at t counts before the send it triggers
    est = dict(estimate_trace(events, ts))
    return [(s, tm, fmt(est.get(float(s)), 6)) for *_, tm, s in THESIS_TABLE_4_1]


def table_4_3() -> list[tuple]:
    """Table 4.3 recomputed: (series, [(thesis, wncs) per tau], (thesis avg, wncs avg))."""
    got = delay.ise_table()
    rows = []
    for k in SERIES_DELAY_MODELS:
        vals = got[k]
        rows.append((k, list(zip(THESIS_TABLE_4_3[k], vals)), (THESIS_TABLE_4_3_AVERAGE[k], float(np.mean(vals)))))
    return rows


def _plant_tf(design: dict):
    return control.tf(design["plant"]["num"], design["plant"]["den"])


def table_5_1(design: dict) -> list[tuple]:
    """Table 5.1 recomputed with eq. 5.16: (delay s, thesis PM, wncs PM) of the plant ``G(s)``."""
    delays = [d for d, _ in THESIS_TABLE_5_1]
    pm = st.phase_margin_vs_delay(_plant_tf(design), delays)
    return [(d, th, float(p)) for (d, th), p in zip(THESIS_TABLE_5_1, pm)]


def margin_rows(design: dict) -> list[tuple]:
    """Delay margins: (loop, phase margin deg, crossover rad/s, delay margin s, how)."""
    ts = float(design["ts"])
    c = design["controller"]
    plant = _plant_tf(design)

    zoh = control.sample_system(plant, ts, method=Discretisation.ZOH.control_method)
    loops = [
        ("G(s) (thesis ch. 5)", plant),
        ("(kp + ki/s) G(s)", st.pi_continuous(c["kp"], c["ki"]) * plant),
        ("C(z) G_zoh(z), the loop that runs", PIGains(c["kp"], c["ki"], ts).tf() * zoh),
    ]
    rows = []
    for name, loop in loops:
        dm = st.delay_margin(loop)
        rows.append((name, dm.phase_margin_deg, dm.crossover_rad_s, dm.delay_s, "eq. 5.16: PM / w_gc"))
    exact = st.discrete_critical_delay(plant, PIGains(c["kp"], c["ki"], ts).tf(), ts)
    rows.append(("C(z) with ZOH[G(s) e^(-s tau)]", math.nan, math.nan, exact,
                 "exact sampled-data: a closed-loop pole reaches the unit circle"))
    return rows


# --------------------------------------------------------------------------- reproduce


@dataclass
class ReproduceResult:
    """What :func:`reproduce` wrote.

    Attributes
    ----------
    readme : Path
    figures : list of Path
    metrics : dict
        Scenario name -> :class:`wncs.sim.scenarios.ScenarioMetrics`.
    seconds : float
        Wall time of the run.
    """

    readme: Path
    figures: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    seconds: float = 0.0


def _scenario_list(quick: bool):
    if quick:
        return [scenarios.get(n) for n in QUICK_SCENARIOS]
    return scenarios.list_scenarios()


def _run_scenario(sc, design, board, quick):
    """Simulate and score one scenario (shortened with --quick); returns (result, metrics, bound, profile)."""
    over = {}
    if quick:
        period = QUICK_PERIOD_S
        profile = scenarios.step_profile(period=period)
        # thesis-scale levels, scaled to the design's reachable range (x1 for the thesis motor)
        over = {"duration": period * len(profile), "setpoint": scenarios.for_design(profile, design)}
    run = run_scenario(scenarios.sim_config(sc, design, board, **over))
    m2 = run.metrics_after_first_step or run.metrics
    return run.result, (run.metrics, m2), run.y_bound, run.profile


#: Seconds per setpoint level with --quick.
QUICK_PERIOD_S = 2.0


def _scenario_section(results, quick) -> list[str]:
    out = ["## 5. Scenario responses and metrics", ""]
    if quick:
        out += [f"*Quick run*: {len(results)} scenarios, {QUICK_PERIOD_S:g} s per setpoint level. "
                "Run without `--quick` for every scenario at the full length.", ""]
    out += ["IAE and ISE over the whole record (rps s, rps^2 s) on the true motor speed at each sample's tick, "
            "on the controller's clock (the encoder's 2.5 rps quantisation, which no controller removes, is left "
            "out; `wncs simulate --json` also gives `iae_measured`); overshoot and settling "
            "time (2 % band) of the worst setpoint step; steady-state error the largest of the steps (rps); "
            "control effort = int duty^2 dt (counts^2 s); RTT error = |estimate - true round trip| after the C "
            "estimator's first measurement; bound = IAE of the eq. 4.16 limit (the delay-free float loop "
            "delayed by the true round trip), ratio = IAE / bound.", ""]
    rows = []
    for name, (sc, res, m, fig, m2) in results.items():
        rows.append((f"`{name}`", sc.figure or "-", sc.controller, sc.delay_model if ControllerKind(sc.controller).predictor else "-",
                     sc.network, fmt(m.iae), fmt(m.iae_bound), fmt(m.iae_ratio, 3), fmt(m2.iae_ratio, 3),
                     fmt(m.overshoot_percent, 3), fmt(m.settling_time_s, 3), fmt(m.steady_state_error, 3),
                     fmt(m.control_effort, 3), f"{fmt(m.rtt_error_mean_ms, 3)} / {fmt(m.rtt_error_max_ms, 3)}"))
    out.append(md_table(("scenario", "thesis fig.", "controller", "delay model", "network", "IAE", "bound",
                         "ratio", "ratio after 1st step", "overshoot %", "settling s", "sse rps", "effort",
                         "RTT err mean/max ms"), rows))
    out += ["", "*ratio after 1st step*: the same from the second setpoint step on, which separates the start-up "
            "transient (the adaptive predictors run on the estimator's initial 0 and its vacant-sampling ramp "
            "until the first echo returns, thesis 4.2).", ""]
    # PI vs classical vs adaptive, per delay
    by = {n: v[4] for n, v in results.items()}
    cols = [("PI", "pi-{}"), ("classical Smith", "smith-{}"), ("adaptive DFR", "adaptive-dfr-{}"),
            ("adaptive Pade", "adaptive-pade-{}"), ("adaptive exact", "adaptive-exact-{}")]
    relay = NetworkPreset.RELAY
    keys = ["80", "240", "300", "400", relay]
    comp = []
    for k in keys:
        cells = [by.get(tmpl.format(k)) for _, tmpl in cols]
        if k == relay:
            cells[1] = by.get(f"{ControllerKind.SMITH}60-{relay}-1")
        if sum(c is not None for c in cells) >= 2:
            comp.append([("relay network" if k == relay else f"{k} ms")]
                        + [f"{fmt(c.iae)} ({fmt(c.iae_ratio, 3)}x)" if c is not None else "-" for c in cells])
    if comp:
        out += ["### PI vs classical vs adaptive Smith; DFR vs Pade vs exact", "",
                "IAE (rps s) from the second setpoint step on and, in brackets, its ratio to the eq. 4.16 bound. "
                "On the relay network the classical predictor is the thesis's, fixed at 60 ms (fig. 4.20-4.23).",
                ""]
        out.append(md_table(["round trip"] + [c for c, _ in cols], comp))
        out.append("")
    out += ["### Figures", ""]
    for name, (sc, res, m, fig, _m2) in results.items():
        cap = f"{sc.title}" + (f" (thesis fig. {sc.figure})" if sc.figure else "")
        out += [f"![{name}]({fig.name})", "", f"*{cap}.*", ""]
    return out


def reproduce(outdir, quick: bool = False, design: dict | None = None, board: str = "due",
              progress: Callable[[int], Progress] | None = None, stream=None) -> ReproduceResult:
    """Write ``outdir/README.md`` and its figures (see the module docstring).

    Parameters
    ----------
    outdir : str or Path
        Created if missing; must not be a file.
    quick : bool
        Run :data:`QUICK_SCENARIOS` only, :data:`QUICK_PERIOD_S` per setpoint
        level, and fewer Nyquist plots.
    design : dict, optional
        Default: the thesis motor's design (:func:`wncs.design.pipeline.load_design`).
    board : str
        Board the emulator runs (``due`` or ``uno``).
    progress : callable, optional
        ``progress(total) -> Progress``; default a :class:`Progress` on ``stream``.
    stream : file, optional
        Progress stream (default stderr).

    Returns
    -------
    ReproduceResult
    """
    t_start = time.monotonic()
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise WncsError(f"output folder {outdir} is a file; give a folder with -o")
    previous = claim_folder(outdir, MANIFEST, "wncs reproduce")  # never write into someone else's folder
    created = not outdir.exists()
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WncsError(f"cannot create output folder {outdir}: {exc.strerror}") from None
    try:
        return _reproduce_into(outdir, previous, t_start, quick, design, board, progress, stream)
    except BaseException:
        if created:  # a failed first run leaves nothing, not even the folder it made
            shutil.rmtree(outdir, ignore_errors=True)
        raise


def _reproduce_into(outdir: Path, previous: set, t_start: float, quick, design, board, progress, stream):
    """The body of :func:`reproduce`, writing into the claimed folder ``outdir``."""

    if design is None:
        design = load_design(None)
    scen = _scenario_list(quick)
    nyq_delays = (0.0, 0.4, 1.0, 2.0) if quick else tuple(d for d, _ in THESIS_TABLE_5_1)
    steps = 6 + len(scen)
    bar = (progress or (lambda n: Progress(n, stream)))(steps)
    stage = Path(tempfile.mkdtemp(prefix=".wncs-reproduce-", dir=outdir))
    try:
        md: list[str] = []
        bar.step("PI gains (2.6.3)")
        gains = pi_gain_rows(design)
        bar.step("Table 4.1 (RTT estimate)")
        t41 = table_4_1(float(design["ts"]))
        bar.step("Table 4.3 (delay series ISE) and fig. 4.9")
        t43 = table_4_3()
        plot_delay_steps(stage / "fig4_9_delay_steps.png")
        bar.step("Table 5.1 and delay margins")
        t51 = table_5_1(design)
        margins = margin_rows(design)
        bar.step("Nyquist/polar plots (fig. 5.1-5.11)")
        nyq = st.plot_nyquist(_plant_tf(design), nyq_delays, stage / "nyquist", name="G")
        results = {}
        for sc in scen:
            bar.step(f"scenario {sc.name}")
            res, (m, m2), yb, _ = _run_scenario(sc, design, board, quick)
            fig = plot_result(res, stage / f"scenario_{sc.name}.png", sc.title, m, yb)
            results[sc.name] = (sc, res, m, fig, m2)
        bar.step("writing README.md")

        md += [
            "# wncs: the thesis reproduced",
            "",
            f"Generated by `wncs reproduce{' --quick' if quick else ''}` (wncs {__version__}); do not edit. "
            "Reference: *Development of Embedded Speed Control System for DC Servo Motor using Wireless "
            "Communication*, NIT Silchar 2019. Where the thesis is wrong, see the errata: "
            f"[docs/thesis-errata.md]({ERRATA_LINK}).",
            "",
            "Design used:",
            "",
            "```",
            summary(design),
            "```",
            "",
            "## 1. PI controller gains (thesis 2.6.3)",
            "",
            md_table(("quantity", "thesis", "wncs", "note"), [(a, fmt(b), c, d) for a, b, c, d in gains]),
            "",
            "The thesis drew its root locus on eq. 2.44, `0.0831/(z - 0.92)`, which is forward Euler, not ZOH "
            "(errata); the ZOH column shows the correct model. The thesis's rise times are not those of its "
            "gains on either model.",
            "",
            "## 2. Online delay estimate (Table 4.1)",
            "",
            "Recomputed with `wncs.design.rtt` from the table's own send (`t_1`) and receive (`t_2`, received byte) "
            "stamps, Ts = 20 ms.",
            "",
            md_table(("sample (ms)", "t_m thesis (ms)", "t_m wncs (ms)"), t41),
            "",
            "## 3. Delay approximations (Table 4.3, fig. 4.9)",
            "",
            "ISE of each series' unit-step response against the exact delay (eq. 4.3) over 20 s, computed "
            "exactly (`wncs.design.delay.ise_table`). Each cell: thesis / wncs.",
            "",
        ]
        taus = ("0.04", "0.12", "0.24", "0.30", "1")
        md.append(md_table(["series"] + [f"tau = {t} s" for t in taus] + ["average"],
                           [[k] + [f"{fmt(a)} / {fmt(b)}" for a, b in cells] + [f"{fmt(avg[0])} / {fmt(avg[1])}"]
                            for k, cells, avg in t43]))
        best = min(t43, key=lambda r: r[2][1])[0]
        off = [f"{k} {fmt(avg[0])} vs {fmt(float(np.mean([a for a, _ in cells])))}" for k, cells, avg in t43
               if abs(avg[0] - float(np.mean([a for a, _ in cells]))) > 5e-4 * max(1.0, avg[0])]
        md += ["", f"Smallest average ISE: **{best}** (the thesis: DFR)."
               + (" The thesis's average column is not the mean of its own row for: " + "; ".join(off) + "."
                  if off else ""), "",
               "![fig. 4.9](fig4_9_delay_steps.png)", "",
               "*Step responses of the exact delay and the six series (thesis fig. 4.9).*", "",
               "## 4. Phase margin against delay (Table 5.1) and delay margins", "",
               "Eq. 5.16 on the plant alone, `G(s) = " f"{design['plant']['num']} / {design['plant']['den']}` "
               "(as the thesis did).", ""]
        md.append(md_table(("delay (s)", "PM thesis (deg)", "PM wncs (deg)", "difference (deg)"),
                           [(f"{d:g}", f"{th:g}", f"{p:.2f}", f"{p - th:+.2f}") for d, th, p in t51]))
        md += ["", "Delay margins (the round-trip delay at which each loop becomes unstable):", ""]
        md.append(md_table(("loop", "phase margin (deg)", "crossover (rad/s)", "delay margin (s)", "how"),
                           [(a, fmt(b), fmt(c), fmt(d), e) for a, b, c, d, e in margins]))
        md += ["", "Nyquist (a) and polar (b) plots of `G(jw) e^(-jw tau)` (thesis fig. 5.1-5.11):", ""]
        for f in nyq.files:
            md += [f"![{f.stem}](nyquist/{f.name})", ""]
        md += [f"![polar overlay](nyquist/{nyq.overlay.name})", "", "*Polar plot for every delay (fig. 5.11).*", ""]
        md += _scenario_section(results, quick)
        md += ["## Errata", "", f"Where the thesis's printed numbers are wrong and why: [thesis-errata.md]({ERRATA_LINK})"
               " (repository path `docs/thesis-errata.md`).", ""]
        text = "\n".join(md)

        # move into place: the manifest first (so the folder stays ours even if this is interrupted),
        # then the figures, stale files of the last run removed, README.md last (each an os.replace)
        rels = sorted(str(src.relative_to(stage)) for src in stage.rglob("*.png")) + ["README.md"]
        check_writable_tree(outdir, rels)
        write_manifest(outdir, MANIFEST, previous | set(rels))
        figures = []
        for rel in rels[:-1]:
            dst = outdir / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / rel, dst)
            figures.append(dst)
        for rel in sorted(previous - set(rels)):
            stale = outdir / rel
            if stale.is_file() and stale.resolve().is_relative_to(outdir.resolve()):
                stale.unlink()
        readme = outdir / "README.md"
        atomic_write_text(readme, text)
        write_manifest(outdir, MANIFEST, rels)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    bar.done(f"report written to {outdir / 'README.md'}")
    return ReproduceResult(readme, figures, {n: v[2] for n, v in results.items()}, time.monotonic() - t_start)
