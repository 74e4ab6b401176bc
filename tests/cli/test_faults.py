"""``wncs faults``: the sweep's table, JSON and plot; reproducible from the seed; one-line errors."""

from __future__ import annotations

import json

import pytest

from conftest import assert_one_line_error
from wncs.sim.faults import AXES, OUTAGE_START_S, axis_spec


def test_axis_specs():
    assert axis_spec("p2p", "loss", 0.0) == "p2p"
    assert axis_spec("p2p", "loss", 0.2) == "p2p+loss=0.2"
    assert axis_spec("relay", "ber", 1e-3) == "relay+ber=0.001"
    assert axis_spec("p2p", "outage", 2.0) == f"p2p+blackout={OUTAGE_START_S:g}:2:hold"
    assert axis_spec("p2p", "spikes", 0.1) == "p2p+outage=0.5:0.1:hold"
    assert set(AXES) == {"loss", "ber", "outage", "spikes"}


@pytest.mark.parametrize("args, needles", [
    (["--axes", "loss,wind"], ["--axes", "loss, ber, outage, spikes"]),
    (["--network", "p2p+loss=0.1"], ["base network without modifiers"]),
    (["--network", "bogus"], ["unknown network"]),
    (["--duration", "0.5"], ["--duration must be in [1, 600]"]),
    (["--seeds", "0"], ["--seeds in 1..20"]),
    (["--plot", "out.txt"], ["must be a .png"]),
    (["--axes", "outage", "--duration", "8"], ["--duration must be >= 11 s for the outage axis"]),
])
def test_bad_flags_are_one_line_errors(run_cli, args, needles):
    assert_one_line_error(run_cli("faults", *args), *needles)


def test_sweep_is_reproducible_and_plots(run_cli, tmp_path):
    args = ["faults", "--axes", "loss", "--duration", "6", "--seeds", "1", "--seed", "3"]
    a = run_cli(*args, "--json")
    assert a.rc == 0, a.stderr
    b = run_cli(*args, "--json")
    assert a.stdout == b.stdout                               # same seed, same figures
    pts = json.loads(a.stdout)["points"]
    assert [p["value"] for p in pts] == list(AXES["loss"][0])
    assert pts[0]["iae_vs_clean"] == 1.0 and pts[0]["motor_stops"] == 0 and pts[0]["wrong"] == 0
    assert all(p["wrong"] == 0 for p in pts)                  # the plant never applies a wrong duty
    # 50 % loss each way: no motor stop (the controller answers overdue samples), but it costs: measured
    # IAE/clean 1.08 at 20 %, 1.45 at 50 % (seed 3, 6 s), growing with the loss
    assert all(p["motor_stops"] == 0 for p in pts) and pts[-1]["iae_vs_clean"] > 1.2
    assert [p["iae_vs_clean"] for p in pts] == sorted(p["iae_vs_clean"] for p in pts)
    png = tmp_path / "f.png"
    t = run_cli(*args, "--plot", png)
    assert t.rc == 0, t.stderr
    assert "IAE ratio" in t.stdout and "p2p+loss=0.5" in t.stdout and png.stat().st_size > 10000
