"""Emulator speed against python-control, and the wall time of ``wncs reproduce``.

Prints, in one run:

1. emulated seconds per wall second of one closed loop in :mod:`wncs.sim.emulator`
   (the generated C controller and plant nodes over the relay network,
   adaptive Smith with DFR), best of ``--repeat`` runs;
2. the same figure for :func:`control.forced_response` on the linear loop
   with the same plant model, PI and duration (``C(z) G(z) z^-d`` in unity
   feedback, ``d`` = the relay network's mean round trip in samples);
3. the wall time of ``wncs reproduce`` (``--quick`` unless ``--full``), in a
   subprocess, into a temporary folder.

Goals (bench/README.md): the emulator >= 1000x real time and faster than
``forced_response``. Run: ``python bench/bench_emulator.py [--duration S] [--full]``.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["bench_emulator", "bench_forced_response", "bench_reproduce", "main"]

ROOT = Path(__file__).resolve().parents[1]


def bench_emulator(duration: float, repeat: int, scenario: str = "adaptive-dfr-relay") -> tuple[float, float, float]:
    """(best wall time s of simulate(), emulated s per wall s, best wall s of the event loop alone).

    ``simulate()`` renders the node sources and finds the cached build on every call; the emulator
    records the event loop's own wall time in ``meta["wall_run_s"]``.
    """
    from wncs.sim import scenarios
    from wncs.design.pipeline import load_design
    from wncs.sim.emulator import simulate

    design = load_design(None)
    profile = scenarios.step_profile(period=duration / 4)
    cfg = scenarios.sim_config(scenario, design, duration=duration, setpoint=profile)
    simulate(cfg)  # warm-up: builds/loads the C nodes once
    best = run = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(cfg)
        best = min(best, time.perf_counter() - t0)
        run = min(run, float(res.meta.get("wall_run_s", math.inf)))
    return best, duration / best, run


def bench_forced_response(duration: float, repeat: int, rtt: float = 0.28) -> tuple[float, float]:
    """(best wall time s, emulated s per wall s) of control.forced_response on the linear delayed loop."""
    import control

    from wncs.sim import scenarios
    from wncs.design.pipeline import load_design

    d = load_design(None)
    ts = d["ts"]
    pd = d["plant_discrete"]
    g = control.tf(pd["num"], pd["den"], ts)
    c = control.tf([d["controller"]["kp"] + d["controller"]["ki_ts"], -d["controller"]["kp"]], [1, -1], ts)
    nd = int(round(rtt / ts))
    delay = control.tf([1.0], [1.0] + [0.0] * nd, ts)
    loop = control.feedback(c * g * delay, 1)
    n = int(round(duration / ts)) + 1
    t = np.arange(n) * ts
    r = scenarios.setpoint_at(scenarios.step_profile(period=duration / 4), t)
    control.forced_response(loop, T=t, U=r)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        control.forced_response(loop, T=t, U=r)
        best = min(best, time.perf_counter() - t0)
    return best, duration / best


def bench_reproduce(full: bool) -> float:
    """Wall time (s) of ``wncs reproduce [--quick]`` in a subprocess."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT / "host") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    with tempfile.TemporaryDirectory() as tmp:
        args = [sys.executable, "-m", "wncs", "reproduce", "-o", str(Path(tmp) / "report")]
        if not full:
            args.append("--quick")
        t0 = time.perf_counter()
        proc = subprocess.run(args, env=env, capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"wncs reproduce failed (rc {proc.returncode}): {proc.stderr.strip()}")
    return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="emulated seconds per run (default 60)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement, best taken (default 3)")
    ap.add_argument("--full", action="store_true", help="time the full `wncs reproduce` (default: --quick)")
    ap.add_argument("--no-reproduce", action="store_true", help="skip timing `wncs reproduce`")
    a = ap.parse_args(argv)
    w_emu, x_emu, w_loop = bench_emulator(a.duration, a.repeat)
    w_fr, x_fr = bench_forced_response(a.duration, a.repeat)
    print(f"emulator (C nodes, adaptive Smith DFR, relay network): {a.duration:g} s emulated in {w_emu * 1e3:.1f} ms"
          f" -> {x_emu:,.0f} x real time (simulate() call, incl. source rendering and build lookup)")
    print(f"  of which the event loop: {w_loop * 1e3:.1f} ms -> {a.duration / w_loop:,.0f} x real time")
    print(f"control.forced_response (same linear loop, delay {0.28 * 1e3:g} ms): {w_fr * 1e3:.1f} ms"
          f" -> {x_fr:,.0f} x real time")
    print(f"emulator / forced_response speed: {x_emu / x_fr:.2f}   goals: >= 1000 x real time "
          f"[{'met' if x_emu >= 1000 else 'NOT met'}], faster than forced_response "
          f"[{'met' if x_emu > x_fr else 'NOT met'}]")
    if not a.no_reproduce:
        dt = bench_reproduce(a.full)
        print(f"wncs reproduce{'' if a.full else ' --quick'}: {dt:.1f} s wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
