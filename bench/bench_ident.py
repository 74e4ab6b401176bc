#!/usr/bin/env python3
"""Wall time of identifying 2500 samples (the thesis's identification set, 2.4.5).

Simulates thesis-like data (G(s) = 4.159/(s + 3.888), encoder and PWM quantisation, noise) and
times wncs.design.ident.tfest for the 1st- and 2nd-order models and ARX(1,1,1) least squares, best of
5 runs each. Goal (issue): under a second for 2500 samples.

    python bench/bench_ident.py
"""

import sys

from timing import best
from wncs.design.ident import arx, make_data, tfest
from wncs.sim.plant import thesis_like_datasets


def main() -> int:
    ident, _ = thesis_like_datasets(seed=0)
    data = make_data(ident.t, ident.duty, ident.rps)
    print(f"{len(ident.t)} samples at 20 ms")
    for label, fn in [
        ("tfest order 1", lambda: tfest(data, order=1)),
        ("tfest order 1 + input delay", lambda: tfest(data, order=1, input_delay=True)),
        ("tfest order 2", lambda: tfest(data, order=2)),
        ("arx(1,1,1)", lambda: arx(ident.duty, ident.rps, 1, 1, 1)),
    ]:
        dt = best(fn)
        print(f"  {label:30s} {dt * 1000:8.1f} ms   (goal < 1000 ms: {'met' if dt < 1 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
