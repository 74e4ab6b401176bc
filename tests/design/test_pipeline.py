"""wncs design: the design artefact, its units, its validation and its CLI."""

import json
import re

import control
import numpy as np
import pytest

from conftest import assert_one_line_error
from wncs.design.config import load_config
from wncs.design.pipeline import build_design, load_design, summary, validate_design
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
    m = a["model"]
    assert m["phase_margin_deg"] == pytest.approx(83.76, abs=0.05)
    assert m["crossover_rad_s"] == pytest.approx(7.478, abs=0.005)
    assert m["rise_time_s"] == pytest.approx(0.256, abs=0.005)
    # the loop the firmware closes (the encoder's mean speed; tests/design/test_trueloop.py, errata 37)
    assert a["phase_margin_deg"] == pytest.approx(79.55, abs=0.05)
    assert a["settled"] and a["overshoot_percent"] < 1.0
    # PI loop without a predictor: unstable beyond ~186 ms of loop delay (errata 23, 37)
    assert thesis["margins"]["delay_margin_s"] == pytest.approx(0.186, abs=0.001)


def test_delay_model_is_the_tustin_dfr_at_the_round_trip(thesis):
    from wncs.design.delay import discrete

    num, den = discrete("dfr", 0.08, 0.02)
    assert thesis["delay"]["num"] == pytest.approx(list(num), abs=1e-15)
    assert sum(thesis["delay"]["num"]) / sum(thesis["delay"]["den"]) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind, kp, ki", [("root-locus", 11.169, 9.307 / 0.02), ("tuner", 1.290, 12.06)])
def test_design_methods(tmp_path, kind, kp, ki):
    p = tmp_path / "wncs.toml"
    # a whole-sample round trip: the root locus's gains (|T| 1.9 at Nyquist) are not robust to fractional ones
    p.write_text(f'[controller]\ndesign = "{kind}"\n[delay]\nrtt_range_s = [0.08, 0.08]\n')
    d = build_design(load_config(p))
    # root locus: wncs.design.pi's own tests (ZOH model), rounded there to 4 digits; the tuner: on the
    # encoder's mean speed (tests/design/test_tune.py checks its phase margin independently)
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
    res = run_cli("design", "--gains", "thesis", "-o", "d.json")
    assert res.rc == 0, res.stderr
    assert "PI (gains): kp = 1.69" in res.stdout and "delay margin 186 ms" in res.stdout
    d = json.loads((tmp_path / "d.json").read_text())
    assert d["wncs_design"] == 1 and d["ts"] == 0.02


def test_cli_design_tunes_by_default(run_cli, tmp_path):
    """Without --gains the thesis motor is tuned (60 deg at 2/tau = 7.77 rad/s), not given the thesis gains."""
    res = run_cli("design", "-o", "d.json")
    assert res.rc == 0, res.stderr
    d = json.loads((tmp_path / "d.json").read_text())
    assert d["controller"]["design"] == "tuner"
    a = d["controller"]["achieved"]
    assert a["phase_margin_deg"] == pytest.approx(60.0, abs=0.01)   # the closed form is exact at one crossover
    assert a["crossover_rad_s"] == pytest.approx(2 * 3.888, rel=2e-3)  # 2/tau, tau = 1/3.888 s
    for word in ("phase margin 60.0 deg", "rise time", "overshoot", "delay margin 135 ms"):
        assert word in res.stdout
    res = run_cli("design", "--phase-margin", "70", "-o", "d.json")
    assert json.loads((tmp_path / "d.json").read_text())["controller"]["achieved"]["phase_margin_deg"] == \
        pytest.approx(70.0, abs=0.01)
    assert_one_line_error(run_cli("design", "--gains", "thesis", "--crossover", "5", "-o", "e.json"),
                          "--phase-margin and --crossover are tuner targets")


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


# --------------------------------------------------------------------------- validation at design time

def _plant(num, den, **kw):
    return {"num": num, "den": den, "units": {"input": "pwm", "output": "rps"}, **kw}


@pytest.mark.parametrize("plant, needle", [
    (_plant([-1.0], [1.0, 2.0]), "non-positive DC gain"),
    (_plant([1.0], [1.0, -2.0]), "is not stable"),
    (_plant([1.0], [1.0, 0.0]), "is not stable"),                       # an integrator: not open-loop stable
    (_plant([1.0, 0.0, 0.0], [1.0, 2.0]), "non-causal"),
    (_plant([1.0], [1.0, 2.0], input_delay=-1), "input_delay must be a number of seconds >= 0"),
    (_plant([1.0], [0.1, 1.1, 1.0], input_delay=0.07), "the firmware's model runs at most order 4"),
    ({"num": [1.0], "den": [1.0, 2.0], "units": {"input": "pwm", "output": "furlongs"}}, "unknown speed unit"),
])
def test_bad_plants_are_refused_in_one_line(run_cli, tmp_path, plant, needle):
    (tmp_path / "p.json").write_text(json.dumps(plant))
    assert_one_line_error(run_cli("design", "--plant", "p.json", "-o", "d.json"), needle)
    assert not (tmp_path / "d.json").exists()


@pytest.mark.parametrize("toml, needle", [
    ("[sampling]\nts = 0.0125\n", "sampling.ts must be a whole number of milliseconds"),
    ("[sampling]\nts = 0.3\n", "sampling.ts must be a whole number of milliseconds"),
    ("[delay]\ntau = -1\n", "delay.tau must be a number >= 0"),
    ("[smith]\ntau_fixed = -0.06\n", "smith.tau_fixed must be a number >= 0"),
    ("[plant]\ninput_delay = -0.01\n", "plant.input_delay must be a number >= 0"),
    ("[setpoint]\nprofile = [[0, 500]]\n", "reaches 500 rps but the motor's steady speed at full duty is 272.8"),
    ("[setpoint]\npot_full_rps = 300\n", "above the speed at full duty"),
])
def test_bad_configs_are_refused_in_one_line(run_cli, tmp_path, toml, needle):
    (tmp_path / "wncs.toml").write_text(toml)
    assert_one_line_error(run_cli("design", "--config", "wncs.toml", "-o", "d.json"), needle)
    assert not (tmp_path / "d.json").exists()


def test_invalid_utf8_config_is_one_line(run_cli, tmp_path):
    (tmp_path / "wncs.toml").write_bytes(b"[plant]\nnum = [1.0]\n# \xff\xfe\x00 binary\n")
    assert_one_line_error(run_cli("design", "--config", "wncs.toml", "-o", "d.json"), "is not UTF-8 text")


def test_a_hand_edited_negative_delay_is_refused_by_gen_firmware(run_cli, run_gen_firmware, tmp_path, thesis):
    bad = json.loads(json.dumps(thesis))
    bad["delay"]["tau"] = -1.0
    (tmp_path / "d.json").write_text(json.dumps(bad))
    res = run_gen_firmware("--design", "d.json", "--board", "uno", "--role", "controller", "-o", "proj")
    assert_one_line_error(res, "delay.tau = -1.0 must be a delay in seconds")
    assert not (tmp_path / "proj").exists()


# --------------------------------------------------------------------------- units and the plant's source

def test_plant_in_rad_per_s_is_converted(tmp_path):
    plant = {"num": [2 * np.pi * 4.159], "den": [1.0, 3.888], "units": {"input": "pwm", "output": "rad/s"}}
    d = build_design(load_config(), plant, "p.json")
    assert d["plant"]["num"] == pytest.approx([4.159], rel=1e-12)
    assert "rad/s" in d["plant"]["note"]


def test_config_output_units_rpm_is_converted(tmp_path):
    p = tmp_path / "wncs.toml"
    p.write_text(f'[plant]\nnum = [{60 * 4.159!r}]\noutput_units = "rpm"\n')
    d = build_design(load_config(p))
    assert d["plant"]["num"] == pytest.approx([4.159], rel=1e-12)
    ref = build_design(load_config())
    assert d["controller"]["kp"] == pytest.approx(ref["controller"]["kp"], rel=1e-9)


def test_plant_file_in_the_config_is_used(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "motor.json").write_text(json.dumps(
        {"num": [12.05], "den": [1.0, 4.33], "input_delay": 0.02, "units": {"input": "pwm", "output": "rpm"}}))
    p = tmp_path / "sub" / "wncs.toml"
    p.write_text('[plant]\nfile = "motor.json"\n')
    d = build_design(load_config(p))
    assert d["plant"]["num"] == pytest.approx([12.05 / 60], rel=1e-12)
    assert d["plant"]["input_delay"] == 0.02
    assert "motor.json" in d["plant"]["source"]
    # the dead time is in the predictor's model (z^-1 more; order 1 + 1 for the encoder's mean speed + 1)
    assert d["plant_discrete"]["num"][:2] == [0.0, 0.0] and len(d["plant_discrete"]["den"]) == 4


def test_dead_time_reduces_the_delay_margin_by_itself(tmp_path):
    """Same gains, 20 ms of plant dead time: the added loop delay the PI survives is 20 ms less."""
    cfg = load_config()
    cfg["controller"]["design"] = "gains"
    d0 = build_design(cfg)
    cfg["plant"]["input_delay"] = 0.02
    d1 = build_design(cfg)
    assert d1["margins"]["delay_margin_s"] == pytest.approx(d0["margins"]["delay_margin_s"] - 0.02, abs=1e-6)


def test_margins_converts_an_rpm_plant(run_cli, tmp_path):
    for name, k, unit in (("rps.json", 1.0, "rps"), ("rpm.json", 60.0, "rpm")):
        (tmp_path / name).write_text(json.dumps({"num": [k * 4.159], "den": [1.0, 3.888],
                                                 "units": {"input": "pwm", "output": unit}}))
    (tmp_path / "gains.toml").write_text('[controller]\ndesign = "gains"\nkp = 1.69\nki = 7.44\n')
    out = [json.loads(run_cli("margins", "--plant", n, "--config", "gains.toml", "--loop", "pi-discrete",
                              "--json").stdout)
           for n in ("rps.json", "rpm.json")]
    assert out[1]["delay_margin_poles_s"] == pytest.approx(out[0]["delay_margin_poles_s"], rel=1e-9)
    assert out[0]["delay_margin_poles_s"] == pytest.approx(0.196, abs=0.0005)   # thesis gains, errata 23


# --------------------------------------------------------------------------- setpoints follow the design

def test_thesis_reproduction_keeps_the_thesis_setpoints(thesis):
    assert thesis["setpoint"]["profile"] == [[0.0, 100.0], [4.0, 150.0], [8.0, 60.0], [12.0, 120.0]]
    assert thesis["setpoint"]["pot_full_rps"] == 200.0


def test_scenarios_and_simulate_play_the_designs_setpoints(thesis):
    from types import SimpleNamespace

    from wncs.commands.simulate import resolve
    from wncs.sim import scenarios

    plant = {"num": [0.2009], "den": [1.0, 4.332], "units": {"input": "pwm", "output": "rps"}}
    d = build_design(load_config(), plant, "p.json")
    k = d["setpoint"]["pot_full_rps"] / 200.0
    cfg = scenarios.sim_config("pi-80", d)
    assert cfg.setpoint == [[t, r * k] for t, r in scenarios.THESIS_PROFILE]
    assert scenarios.sim_config("pi-80", thesis).setpoint == scenarios.THESIS_PROFILE     # x1, unchanged
    args = SimpleNamespace(scenario=None, network=None, controller=None, delay_model=None, delay=None,
                           duration=None, seed=None, board=None)
    assert resolve(args, d)["setpoint"] == d["setpoint"]["profile"]


def test_generated_pot_full_scale_follows_the_design():
    from wncs.firmware.linkauth import TEST_KEY
    from wncs.firmware.project import render_project
    from wncs.firmware.request import GenOptions

    plant = {"num": [0.2009], "den": [1.0, 4.332], "units": {"input": "pwm", "output": "rps"}}
    d = build_design(load_config(), plant, "p.json")
    files, _, _ = render_project(d, GenOptions(board="uno", role="controller", controller="pi"), key=TEST_KEY)
    header = next(t for rel, t in files.items() if rel.endswith("wncs_design.h"))
    pot = next(line for line in header.splitlines() if line.startswith("#define WNCS_POT_FULL "))
    assert pot.endswith(f": {d['setpoint']['pot_full_rps']:g} rps */")
    assert d["setpoint"]["pot_full_rps"] == pytest.approx(0.75 * 0.2009 / 4.332 * 255, rel=5e-3)


# --------------------------------------------------------------------------- a user's own motor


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


def _identified(**over):
    plant = {"num": [4.159], "den": [1.0, 3.888], "input_delay": 0.02, "units": {"input": "pwm", "output": "rps"},
             "uncertainty": {"gain": {"value": 1.0697, "std": 0.02, "ci95": [1.03, 1.11]},
                             "time_constant": {"value": 0.2572, "std": 0.005, "ci95": [0.247, 0.267]},
                             "input_delay": {"value": 0.02, "std": 0.003, "ci95": [0.014, 0.026]}}}
    plant.update(over)
    return plant


def test_an_identified_plant_gets_the_worst_case_over_its_intervals():
    d = build_design(load_config(), _identified(), "p.json")
    a = d["controller"]["achieved"]
    w = a["worst_case"]
    assert w["plants"] == 9 and w["settled"]      # the model and the 8 corners
    assert w["phase_margin_deg"] < a["phase_margin_deg"] and w["gain_margin"] < a["gain_margin"]
    assert w["overshoot_percent"] >= a["overshoot_percent"]
    assert d["margins"]["worst_case_delay_margin_s"] < d["margins"]["delay_margin_s"]
    assert "worst of the model and the 8 corners of its 95 % intervals" in summary(d)
    assert "worst_case" not in build_design(load_config(), _identified(uncertainty=None), "p.json")["controller"]["achieved"]


@pytest.mark.parametrize("unc, needle", [
    ([1, 2], "'uncertainty' must be an object of gain, time_constant, input_delay"),
    ({"speed": {}}, "'uncertainty' must be an object"),
    ({"gain": {"value": 1.0, "std": 0.1, "ci95": [1.1, 1.2]}}, "uncertainty.gain must be"),
    ({"time_constant": {"value": 0.2, "std": 0.1, "ci95": [0.0, 0.4]}}, "uncertainty.time_constant must be"),
    ({"input_delay": {"value": 0.01, "std": "x", "ci95": [0.0, 0.02]}}, "uncertainty.input_delay must be"),
])
def test_a_bad_uncertainty_is_one_line(unc, needle):
    with pytest.raises(WncsError, match=re.escape(needle)):
        build_design(load_config(), _identified(uncertainty=unc), "p.json")


def test_a_fractional_dead_time_too_long_for_the_model_is_rounded_for_the_predictor():
    """Second order with 40.4 ms of dead time: order 5 exact, so the predictor's model takes 40 ms (order 4),
    and says so; the reported figures keep the exact dead time."""
    plant = {"num": [16.85], "den": [1.0, 26.95, 42.13], "input_delay": 0.0404, "units": {"input": "pwm", "output": "rps"}}
    d = build_design(load_config(), plant, "p.json")
    assert len(d["plant_discrete"]["den"]) - 1 == 4
    assert any("takes the dead time 40.4 ms as 40 ms" in n for n in d["notes"])
    assert any("the predictor's plant model is the sampled one: the encoder model would be order 5" in n
               for n in d["notes"])
    assert d["plant_discrete"]["model"] == "sampled"
    assert d["plant"]["input_delay"] == 0.0404


def test_the_predictor_runs_the_plant_as_the_encoder_measures_it():
    """By default plant_discrete is the sensed plant (wncs.design.trueloop.sensed_plant, checked against the
    motor's exact angle there); the thesis reproduction keeps the thesis's G(z)."""
    from wncs.design.pipeline import thesis_design
    from wncs.design.trueloop import sensed_plant

    d = build_design(load_config())
    g = sensed_plant([4.159], [1.0, 3.888], 0.02)
    assert d["plant_discrete"]["model"] == "encoder" and d["smith"]["model"] == "encoder"
    assert d["plant_discrete"]["num"] == pytest.approx(list(g.num), abs=1e-15)
    assert d["plant_discrete"]["den"] == pytest.approx(list(g.den), abs=1e-15)
    t = thesis_design()
    assert t["plant_discrete"]["model"] == "sampled" and len(t["plant_discrete"]["den"]) == 2


def test_given_gains_too_hot_for_the_motor_are_warned():
    """The thesis gains x3 on the thesis motor with 60 ms of dead time: the loop the firmware closes is below
    GM 2 and PM 30 deg, and the design says both."""
    plant = {"num": [4.159], "den": [1.0, 3.888], "input_delay": 0.06, "units": {"input": "pwm", "output": "rps"}}
    cfg = load_config()
    cfg["controller"].update(design="gains", kp=5.0, ki=40.0)
    d = build_design(cfg, plant, "p.json")
    notes = " ".join(d["notes"])
    assert "gain margin" in notes and "below 2" in notes and "phase margin" in notes and "below 30 deg" in notes


def test_gains_the_exact_predictor_cannot_hold_are_refused_with_the_fix():
    """The root locus's gains (thesis 2.6.3.2, kp 11.2, ki 465 /s) peak |T| near Nyquist, where the exact model's
    linear interpolation of a fractional round trip is off by up to 1: refused, naming slower gains as the fix.
    Forced, the design also says why: on the loop the firmware closes their gain margin is below 2."""
    cfg = load_config()
    cfg["controller"]["design"] = "root-locus"
    with pytest.raises(WncsError, match=r"delay model exact is not robustly stable.*use slower gains"):
        build_design(cfg)
    d = build_design(cfg, force=True)
    assert d["delay"]["robustness"]["small_gain"] > 1.0
    assert any("gain margin" in n and "below 2" in n for n in d["notes"])
    a = d["controller"]["achieved"]                          # errata 38
    assert a["gain_margin"] == pytest.approx(1.01, abs=0.01) and a["phase_margin_deg"] < 1.0
