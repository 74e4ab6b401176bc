#!/usr/bin/env python3
"""The MicroPython tick's jitter, hard timer against soft, on the project's 32-bit VM.

The generated Pico plant takes its sample in a ``machine.Timer(hard=True)`` callback (MicroPython 1.26+;
the scheduled one on older firmware). What that buys: a 20 ms timer (a real SIGALRM,
``wncs_vm32.timer``) drives a tick-like callback while the main loop makes 8 ms calls of viper code
(a node's step is native code, a blocking driver call is C); ``wncs.sim.vm32.tick_jitter`` measures
the period error (against 20 ms) over 80 periods, hard (the callback in the signal handler, heap and scheduler locked,
as MicroPython runs a hard IRQ) and soft (scheduled). The figures are the host's timer, not the
RP2040's; run it on an idle machine (another process on the cores delays the signal too).

    python bench/bench_tick.py [--runs 10] [--busy-us 8000]
"""

import argparse
import sys

from wncs.sim.vm32 import tick_jitter


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--busy-us", type=int, default=8000, help="length of the main loop's viper calls (us)")
    a = ap.parse_args(argv)
    runs = [tick_jitter(busy_us=a.busy_us) for _ in range(a.runs)]
    print(f"20 ms tick behind {a.busy_us} us viper calls, 32-bit VM, {a.runs} runs of {runs[0]['callbacks']} callbacks:")
    for kind in ("hard", "soft"):
        def span(key, unit=1):
            v = [r[kind][key] / unit for r in runs]
            return f"{min(v):g}-{max(v):g}"
        inside = sum(r[kind]["inside"] for r in runs)
        print(f"  {kind}: |period - 20 ms| median {span('p50_us')} us, 90th percentile {span('p90_us')} us, "
              f"worst {span('max_us')} us; {inside} of {a.runs * runs[0]['callbacks']} callbacks inside a call")
    return 0


if __name__ == "__main__":
    sys.exit(main())
