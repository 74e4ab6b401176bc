#!/usr/bin/env python3
"""The README's table of the design's figures against the generated firmware, for the catalog's motors.

For each motor of wncs.sim.catalog: ``wncs design`` on the defaults plus the motor (build_design),
the figures it reports of the loop the firmware closes, and the same step (from rest to half the
range) run by the generated wired firmware in the host emulator on the motor. Prints the markdown
table; ``--write`` puts it into README.md between its markers; ``--check`` exits 1 when README.md's
table is not this one (tests/package/test_readme_tables.py runs the check).

    python bench/readme_tables.py [--write | --check]
"""

import argparse
import sys
import tempfile
from pathlib import Path

from wncs.design.config import load_config
from wncs.design.pipeline import build_design
from wncs.sim.catalog import RANGE_MOTORS, config_for
from wncs.sim.runner import emulated_step

README = Path(__file__).resolve().parents[1] / "README.md"
BEGIN = "<!-- bench/readme_tables.py: true-loop (regenerate with python bench/readme_tables.py --write) -->"
END = "<!-- end bench/readme_tables.py -->"


def _fmt(v, f):
    return "n/a" if v is None else format(v, f)


def true_loop_table(build_dir) -> str:
    rows = ["| motor | kp, ki | PM (deg) | GM | delay margin (ms) | overshoot: design / firmware (%) "
            "| settling: design / firmware (s) |", "|---|---|---|---|---|---|---|"]
    for m in RANGE_MOTORS.values():
        d = build_design(config_for(m, load_config()))
        a, c = d["controller"]["achieved"], d["controller"]
        s = emulated_step(d, build_dir=build_dir)
        rows.append(f"| {m.what} | {c['kp']:.3g}, {c['ki']:.3g} | {_fmt(a['phase_margin_deg'], '.1f')} "
                    f"| {_fmt(a['gain_margin'], '.2f')} | {_fmt(d['margins']['delay_margin_s'] * 1000, '.0f')} "
                    f"| {_fmt(a['overshoot_percent'], '.2f')} / {s.overshoot_pct:.2f} "
                    f"| {_fmt(a['settling_time_s'], '.2f')} / {s.settling_time:.2f} |")
    return "\n".join(rows)


def readme_block(text: str) -> str:
    """The table between the markers of ``text`` (README.md)."""
    if BEGIN not in text or END not in text:
        raise SystemExit(f"README.md has no {BEGIN!r} ... {END!r} block")
    return text.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--write", action="store_true", help="put the table into README.md")
    g.add_argument("--check", action="store_true", help="exit 1 when README.md's table is stale")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        table = true_loop_table(tmp)
    print(table)
    text = README.read_text()
    if args.check:
        if readme_block(text) != table:
            print("README.md's true-loop table is stale: python bench/readme_tables.py --write", file=sys.stderr)
            return 1
        return 0
    if args.write:
        head, rest = text.split(BEGIN, 1)
        README.write_text(head + BEGIN + "\n" + table + "\n" + END + rest.split(END, 1)[1])
        print(f"wrote the table into {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
