"""Tests of ``wncs margins`` through the real command line."""

from __future__ import annotations

import json
import math

import control
import pytest

from conftest import assert_one_line_error
from wncs.design import stability as st

TABLE_5_1_DELAYS = [0.0, 0.04, 0.12, 0.18, 0.24, 0.3, 0.4, 0.6, 1.0, 2.0]


def _json(res):
    assert res.rc == 0, res.stderr
    return json.loads(res.stdout)


def test_default_is_table_5_1_as_json(run_cli):
    out = _json(run_cli("margins", "--json"))
    assert set(out) == {"loop", "rows", "delay_margin_s", "crossover_rad_s"}
    assert out["loop"] == "plant"
    assert [r["delay"] for r in out["rows"]] == TABLE_5_1_DELAYS
    w = math.sqrt(4.159**2 - 3.888**2)                  # |G(jw)| = 1 solved by hand
    pm0 = 180 - math.degrees(math.atan(w / 3.888))
    for r in out["rows"]:
        # eq. 5.16 by hand; 1e-6 deg is far above the solver tolerance
        assert r["phase_margin_deg"] == pytest.approx(pm0 - math.degrees(w * r["delay"]), abs=1e-6)
    assert out["crossover_rad_s"] == pytest.approx(w, rel=1e-10)
    assert out["delay_margin_s"] == pytest.approx(math.radians(pm0) / w, rel=1e-9)


def test_table_output_and_plots(run_cli, tmp_path):
    res = run_cli("margins", "--delays", "0,0.6", "--plot", "figs")
    assert res.rc == 0, res.stderr
    assert "108.44" in res.stdout and "159.20" in res.stdout      # rounded to 2 decimals
    assert "delay margin: 1.8816 s" in res.stdout
    pngs = sorted(p.name for p in (tmp_path / "figs").glob("*.png"))
    assert pngs == ["nyquist_00_tau0s.png", "nyquist_01_tau0.6s.png", "polar_overlay.png"]
    assert (tmp_path / "figs" / "polar_overlay.png").read_bytes()[:4] == b"\x89PNG"


def test_pi_discrete_loop_from_config(run_cli, tmp_path):
    # the config gives the gains (controller.design = "gains": the thesis's implemented Kp, Ki)
    (tmp_path / "wncs.toml").write_text('[controller]\ndesign = "gains"\nkp = 1.69\nki = 7.44\n')
    out = _json(run_cli("margins", "--config", "wncs.toml", "--loop", "pi-discrete", "--delays", "0,0.1", "--json"))
    assert out["loop"] == "pi-discrete"
    # the exact (pole) margin and the PM/w_gc estimate agree within Ts/10 (see test_stability)
    assert out["delay_margin_poles_s"] == pytest.approx(0.1960, abs=1e-3)
    assert out["delay_margin_s"] == pytest.approx(out["delay_margin_poles_s"], abs=0.002)
    assert out["rows"][0]["phase_margin_deg"] > out["rows"][1]["phase_margin_deg"] > 0


def test_default_config_analyses_the_gains_wncs_design_chooses(run_cli):
    """Built-in defaults (controller.design = "tuner"): the loop's gains are the tuner's, not the
    config's controller.kp/ki (which the tuner does not use): PM 60 deg at the tuner's crossover."""
    from wncs.design.config import load_config
    from wncs.design.pipeline import build_design

    achieved = build_design(load_config())["controller"]["achieved"]
    res = run_cli("margins", "--loop", "pi-encoder", "--delays", "0", "--json")
    out = _json(res)
    assert out["crossover_rad_s"] == pytest.approx(achieved["crossover_rad_s"], rel=1e-6)
    assert out["rows"][0]["phase_margin_deg"] == pytest.approx(achieved["phase_margin_deg"], abs=1e-6)
    design = build_design(load_config())
    assert out["delay_margin_poles_s"] == pytest.approx(design["margins"]["delay_margin_s"], abs=1e-5)
    model = _json(run_cli("margins", "--loop", "pi-discrete", "--delays", "0", "--json"))
    assert model["rows"][0]["phase_margin_deg"] == pytest.approx(achieved["model"]["phase_margin_deg"], abs=1e-6)
    text = run_cli("margins", "--loop", "pi-encoder", "--delays", "0").stdout
    assert "gains designed by the tuner rule" in text


def test_plant_and_design_files(run_cli, tmp_path):
    (tmp_path / "plant.json").write_text(json.dumps({"wncs_plant": 1, "num": [8.0], "den": [1.0, 2.0]}))
    out = _json(run_cli("margins", "--plant", "plant.json", "--delays", "0", "--json"))
    w = math.sqrt(60.0)                                  # |8/(jw+2)| = 1
    assert out["crossover_rad_s"] == pytest.approx(w, rel=1e-10)
    design = {"ts": 0.01, "plant": {"num": [8.0], "den": [1.0, 2.0]}, "controller": {"kp": 0.5, "ki": 3.0}}
    (tmp_path / "design.json").write_text(json.dumps(design))
    out = _json(run_cli("margins", "--design", "design.json", "--loop", "pi", "--delays", "0", "--json"))
    loop = st.pi_continuous(0.5, 3.0) * control.tf([8.0], [1.0, 2.0])
    _, pm, _, _, wc, _ = control.stability_margins(loop)
    assert out["crossover_rad_s"] == pytest.approx(wc, rel=1e-8)   # python-control root solver
    assert out["rows"][0]["phase_margin_deg"] == pytest.approx(pm, abs=1e-6)


@pytest.mark.parametrize("files,args,needles", [
    ({}, ["--delays", "0,abc"], ["--delays", "'abc'"]),
    ({}, ["--delays=-0.1"], ["--delays", ">= 0"]),
    ({}, ["--delays", "0,,1"], ["--delays", "empty"]),
    ({}, ["--plant", "missing.json"], ["missing.json", "does not exist"]),
    ({"p.json": "{not json"}, ["--plant", "p.json"], ["p.json", "not valid JSON"]),
    ({"p.json": '{"num": [1], "den": "s+1"}'}, ["--plant", "p.json"], ["den", "list"]),
    ({"p.json": '{"num": [1]}'}, ["--plant", "p.json"], ["missing key den"]),
    ({"d.json": '{"ts": 0.02, "plant": {"num": [1], "den": [1, 1]}, "controller": {"kp": 1}}'},
     ["--design", "d.json", "--loop", "pi"], ["controller.ki", "missing"]),
    ({"d.json": '{"ts": "fast", "plant": {"num": [1], "den": [1, 1]}, "controller": {"kp": 1, "ki": 1}}'},
     ["--design", "d.json", "--loop", "pi-discrete"], ["ts", "number"]),
    ({"d.json": '[1, 2]'}, ["--design", "d.json"], ["d.json", "JSON object"]),
    ({}, ["--config", "nope.toml"], ["nope.toml", "does not exist"]),
])
def test_bad_inputs_exit_2_with_one_line(run_cli, tmp_path, files, args, needles):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    res = run_cli("margins", *args)
    assert res.rc == 2
    assert_one_line_error(res, *needles)
