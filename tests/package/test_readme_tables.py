"""README.md's table of the design's figures against the firmware is the one bench/readme_tables.py makes now.

A change to the design, the generator or the emulator that moves a figure fails here until the table is
regenerated (``python bench/readme_tables.py --write``).
"""

from __future__ import annotations

import importlib.util

import pytest

from conftest import ROOT
from wncs.sim.catalog import RANGE_MOTORS
from wncs.sim.emulator import host_compiler_available

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host gcc/g++")


def _bench():
    spec = importlib.util.spec_from_file_location("readme_tables", ROOT / "bench" / "readme_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_true_loop_table_is_current(tmp_path):
    bench = _bench()
    table = bench.true_loop_table(str(tmp_path))
    assert bench.readme_block((ROOT / "README.md").read_text()) == table, \
        "README.md's true-loop table is stale: python bench/readme_tables.py --write"
    assert table.count("\n") == 1 + len(RANGE_MOTORS)   # the header, its rule and one row a motor
