#!/usr/bin/env python3
"""Wall time of ``wncs design`` for 10 random motors of the target range (min / median / max).

Motors (seeded): DC gain log-uniform in 0.01x..10x the thesis's 1.07 rps per PWM count, first or
second order with time constants uniform in 0.1..1 s, dead time uniform in 0..2 samples (0..40 ms).
Each is written as a plant.json and designed by the real command, ``python -m wncs design --plant
plant.json`` in a subprocess (imports, tuner, delay margin, the firmware check, the JSON write: what
a user waits for), and also in-process (``build_design`` + ``check_design``, without the start-up).
Goal: under 3 s for any first- or second-order plant.

    python bench/bench_design.py [--n 10] [--seed 1]
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wncs.design.config import load_config
from wncs.design.pipeline import build_design
from wncs.firmware.fixeddesign import check_design

K_THESIS = 4.159 / 3.888


def motors(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        k = K_THESIS * 10 ** rng.uniform(-2, 1)
        taus = rng.uniform(0.1, 1.0, size=int(rng.integers(1, 3)))
        den = [1.0]
        for t in taus:
            den = list(np.polymul(den, [t, 1.0]))
        theta = round(float(rng.uniform(0, 0.04)), 4)
        out.append({"num": [k], "den": [float(x) for x in den], "input_delay": theta,
                    "units": {"input": "pwm", "output": "rps"}})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root / "host") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cli, cli_cpu, inproc, inproc_cpu = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i, m in enumerate(motors(a.n, a.seed)):
            p = Path(tmp) / f"plant{i}.json"
            p.write_text(json.dumps(m))
            t = time.perf_counter()
            ru = resource.getrusage(resource.RUSAGE_CHILDREN)
            r = subprocess.run([sys.executable, "-m", "wncs", "design", "--plant", str(p), "-o",
                                str(Path(tmp) / f"d{i}.json"), "-q"], env=env, capture_output=True, text=True)
            cli.append(time.perf_counter() - t)
            ru2 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cli_cpu.append(ru2.ru_utime + ru2.ru_stime - ru.ru_utime - ru.ru_stime)
            if r.returncode:
                print(f"motor {i}: {r.stderr.strip()}")
                continue
            t, c = time.perf_counter(), time.process_time()
            d = build_design(load_config(), m, "bench")
            check_design(d)
            inproc.append(time.perf_counter() - t)
            inproc_cpu.append(time.process_time() - c)
            ac = d["controller"]["achieved"]
            print(f"  motor {i}: K {m['num'][0] / m['den'][-1]:8.4g} rps/count, order {len(m['den']) - 1}, "
                  f"dead time {m['input_delay'] * 1000:4.1f} ms -> PM {ac['phase_margin_deg']:.1f} deg at "
                  f"{ac['crossover_rad_s']:.3g} rad/s, delay margin {d['margins']['delay_margin_s'] * 1000:.0f} ms; "
                  f"wncs design {cli[-1]:.2f} s, in-process {inproc[-1]:.2f} s")
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs: wall time is inflated on a "
          "shared machine; CPU time is what the command itself costs)")
    for label, v in (("wncs design, wall", cli), ("wncs design, CPU", cli_cpu),
                     ("in-process, wall", inproc), ("in-process, CPU", inproc_cpu)):
        if v:
            print(f"{label:28s} min {min(v):.2f} s  median {statistics.median(v):.2f} s  max {max(v):.2f} s"
                  f"   (goal < 3 s: {'met' if max(v) < 3 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
