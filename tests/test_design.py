"""wncs design: the design artefact, its units, its validation and its CLI."""

import json

import control
import numpy as np
import pytest

from conftest import assert_one_line_error
from wncs.design.config import load_config
from wncs.design.pipeline import build_design, load_design, validate_design
from wncs.errors import WncsError


@pytest.fixture(scope="module")
def thesis():
    return load_design(None)


def test_thesis_units_full_duty_speed(thesis):
    """Errata 1: G(s) is PWM counts -> rps; full duty (255) gives 273 rps, above the 0..200 rps range."""
    g = thesis["plant"]
    full = g["num"][-1] / g["den"][-1] * thesis["controller"]["u_max"]
    assert full == pytest.approx(4.159 / 3.888 * 255, rel=1e-12)
    assert 200 < full < 300  # the thesis's 0..200 rps are reachable, with headroom
    assert thesis["units"] == {"input": "pwm", "output": "rps", "time": "s"}
    assert thesis["sensor"]["rps_per_count"] == pytest.approx(2.5)


def test_design_holds_an_independently_checked_zoh_model(thesis):
    ref = control.sample_system(control.tf([4.159], [1, 3.888]), 0.02, method="zoh")
    num = np.trim_zeros(ref.num[0][0], "f")
    den = ref.den[0][0]
    # z^-1 form: [0, b1] / [1, a1]; python-control gives b1 / (z + a1)
    assert thesis["plant_discrete"]["num"] == pytest.approx([0.0, num[0] / den[0]], abs=1e-12)
    assert thesis["plant_discrete"]["den"] == pytest.approx([1.0, den[1] / den[0]], abs=1e-12)


def test_design_gains_and_margins(thesis):
    c = thesis["controller"]
    assert (c["kp"], c["ki"], c["ki_ts"]) == (1.69, 7.44, pytest.approx(0.1488))
    a = c["achieved"]
    # wncs.design.pi's own tests check these against control.stability_margins; here: they are carried over
    assert a["phase_margin_deg"] == pytest.approx(83.76, abs=0.05)
    assert a["crossover_rad_s"] == pytest.approx(7.478, abs=0.005)
    assert a["rise_time_s"] == pytest.approx(0.256, abs=0.005)
    # PI loop without a predictor: unstable beyond ~196 ms of loop delay (errata 23)
    assert thesis["margins"]["delay_margin_s"] == pytest.approx(0.196, abs=0.001)


def test_delay_model_is_the_tustin_dfr_at_the_round_trip(thesis):
    from wncs.design.delay import discrete

    num, den = discrete("dfr", 0.08, 0.02)
    assert thesis["delay"]["num"] == pytest.approx(list(num), abs=1e-15)
    assert sum(thesis["delay"]["num"]) / sum(thesis["delay"]["den"]) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind, kp, ki", [("root-locus", 11.169, 9.307 / 0.02), ("tuner", 1.156, 12.83)])
def test_design_methods(tmp_path, kind, kp, ki):
    p = tmp_path / "wncs.toml"
    p.write_text(f'[controller]\ndesign = "{kind}"\n')
    d = build_design(load_config(p))
    # values from wncs.design.pi's own tests (ZOH model), rounded there to 4 digits
    assert d["controller"]["kp"] == pytest.approx(kp, rel=2e-3)
    assert d["controller"]["ki"] == pytest.approx(ki, rel=2e-3)


def test_identified_plant_in_rpm_is_converted_to_rps(tmp_path):
    plant = {"num": [60 * 4.159], "den": [1.0, 3.888], "units": {"input": "pwm", "output": "rpm"}, "fit_percent": 90.0}
    d = build_design(load_config(), plant, "p.json")
    assert d["plant"]["num"] == pytest.approx([4.159])
    assert "rpm" in d["plant"]["note"]


def test_unstable_plant_is_refused(tmp_path):
    with pytest.raises(WncsError, match="not stable"):
        build_design(load_config(), {"num": [1.0], "den": [1.0, -2.0]}, "p.json")


def test_validate_design_names_the_key(thesis):
    bad = json.loads(json.dumps(thesis))
    del bad["controller"]["kp"]
    with pytest.raises(WncsError, match="missing key controller.kp"):
        validate_design(bad)
    bad = json.loads(json.dumps(thesis))
    bad["controller"]["ki_ts"] = 1.0
    with pytest.raises(WncsError, match="ki_ts must equal"):
        validate_design(bad)


def test_cli_design_writes_json_and_summary(run_cli, tmp_path):
    res = run_cli("design", "-o", "d.json")
    assert res.rc == 0, res.stderr
    assert "PI (gains): kp = 1.69" in res.stdout and "unstable beyond 196 ms" in res.stdout
    d = json.loads((tmp_path / "d.json").read_text())
    assert d["wncs_design"] == 1 and d["ts"] == 0.02


@pytest.mark.parametrize(
    "args, needle",
    [
        (["design", "-o", "d.json", "--config", "nope.toml"], "config file nope.toml does not exist"),
        (["design", "-o", "d.json", "--plant", "nope.json"], "plant file nope.json does not exist"),
        (["design"], "the following arguments are required: -o"),
    ],
)
def test_cli_design_bad_input(run_cli, tmp_path, args, needle):
    assert_one_line_error(run_cli(*args), needle)
    assert not (tmp_path / "d.json").exists()


def test_cli_design_bad_plant_file(run_cli, tmp_path):
    (tmp_path / "p.json").write_text('{"num": "x", "den": [1, 2]}')
    assert_one_line_error(run_cli("design", "-o", "d.json", "--plant", "p.json"), "'num' must be a non-empty list")
    (tmp_path / "p.json").write_text("[1, 2]")
    assert_one_line_error(run_cli("design", "-o", "d.json", "--plant", "p.json"), "is not a JSON object")


# --------------------------------------------------------------------------- issue 8 defects


def test_design_is_named_after_its_own_source(tmp_path):
    """design.json said project 'thesis-motor' for any design: it is named by project.name, else its plant file,
    else its config file (its folder for wncs.toml); 'thesis-motor' only for the built-in defaults."""
    plant = {"num": [4.0], "den": [1.0, 4.0]}
    assert build_design(load_config())["project"] == "thesis-motor"
    assert build_design(load_config(), plant, str(tmp_path / "motor2.json"))["project"] == "motor2"
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "wncs.toml").write_text('[sampling]\nts = 0.02\n')
    (tmp_path / "fast.toml").write_text('[sampling]\nts = 0.01\n')
    (tmp_path / "named.toml").write_text('[project]\nname = "rig-A"\n')
    assert build_design(load_config(tmp_path / "bench" / "wncs.toml"))["project"] == "bench"
    assert build_design(load_config(tmp_path / "fast.toml"))["project"] == "fast"
    assert build_design(load_config(tmp_path / "named.toml"), plant, "motor2.json")["project"] == "rig-A"


def test_binary_or_non_utf8_files_are_one_line(run_cli, tmp_path):
    """A binary file as JSON or TOML was a UnicodeDecodeError traceback in design, gen-firmware, simulate,
    margins and reproduce; now one line from wncs.fileio's shared reader."""
    (tmp_path / "bin").write_bytes(b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)))
    (tmp_path / "latin1.toml").write_bytes("[project]\nname = \"mot\xf6r\"\n".encode("latin-1"))
    (tmp_path / "nul.json").write_bytes(b'{"a": 1}\x00\x00')
    cases = [
        (["design", "--config", "bin", "-o", "d.json"], "config file bin"),
        (["design", "--config", "latin1.toml", "-o", "d.json"], "config file latin1.toml"),
        (["design", "--plant", "bin", "-o", "d.json"], "plant file bin"),
        (["gen-firmware", "--board", "due", "--role", "plant", "--design", "bin", "-o", "fw"], "design file bin"),
        (["simulate", "--design", "nul.json"], "design file nul.json"),
        (["margins", "--plant", "bin"], "plant file bin"),
        (["margins", "--design", "bin"], "design file bin"),
        (["reproduce", "--design", "bin", "-o", "rep"], "design file bin"),
    ]
    for args, needle in cases:
        res = run_cli(*args)
        assert_one_line_error(res, needle, "is not a text file")
    assert not (tmp_path / "d.json").exists() and not (tmp_path / "fw").exists() and not (tmp_path / "rep").exists()
