"""``wncs simulate``: flags, one-line errors, the --json object, the plot and the CSV."""

from __future__ import annotations

import csv
import json

import pytest

from conftest import assert_one_line_error

KEYS = ("iae", "ise", "overshoot_percent", "settling_time_s", "steady_state_error", "control_effort",
        "rtt_error_mean_ms", "rtt_error_max_ms", "iae_bound", "iae_ratio", "scenario", "network", "controller")


def test_list_names_every_scenario(run_cli):
    res = run_cli("simulate", "--list")
    assert res.rc == 0, res.stderr
    from wncs.sim import scenarios

    for s in scenarios.list_scenarios():
        assert s.name in res.stdout
    assert "3.22" in res.stdout and "4.38" in res.stdout


@pytest.mark.parametrize(
    "args, needles",
    [
        (["--scenario", "nope"], ["unknown scenario", "nope", "--list"]),
        (["--network", "bogus"], ["unknown network", "bogus"]),
        (["--network", "fixed:abc"], ["fixed:S"]),
        (["--network", "missing_trace.csv"], ["does not exist"]),
        (["--controller", "lqr"], ["--controller", "invalid choice"]),
        (["--delay-model", "marshall"], ["--delay-model", "invalid choice"]),
        (["--duration", "0"], ["--duration"]),
        (["--duration", "3600.5"], ["--duration", "(0, 3600]"]),
        (["--duration", "nan"], ["--duration"]),
        (["--duration", "abc"], ["--duration", "invalid float"]),
        (["--delay", "-0.1", "--controller", "smith"], ["--delay"]),
        (["--delay", "0.1", "--controller", "pi"], ["--delay", "--controller smith"]),
        (["--scenario", "pi-80", "--delay-model", "pade"], ["--delay-model", "Smith"]),
        (["--seed", "-3"], ["--seed"]),
        (["--board", "mega"], ["--board", "unknown board 'mega'", "pico"]),
        (["--controller-board", "mega"], ["--controller-board", "unknown board 'mega'"]),
        (["--design", "no_such_design.json"], ["design file", "does not exist"]),
        (["--plot", "out.jpg"], ["--plot", ".png"]),
        (["--csv", "."], ["--csv", "folder"]),
        (["--frobnicate"], ["unrecognized arguments"]),
    ],
)
def test_bad_flags_are_one_line_exit_2(run_cli, args, needles):
    res = run_cli("simulate", *args)
    assert res.rc == 2, res
    assert_one_line_error(res, *needles)


def test_bad_design_file_is_one_line(run_cli, tmp_path):
    (tmp_path / "d.json").write_text('{"wncs_design": 1, "ts": 0.02}')
    assert_one_line_error(run_cli("simulate", "--design", "d.json"), "d.json", "missing key")
    (tmp_path / "e.json").write_text("{not json")
    assert_one_line_error(run_cli("simulate", "--design", "e.json"), "not valid JSON")


def test_json_object_plot_and_csv(run_cli, tmp_path):
    res = run_cli("simulate", "--scenario", "adaptive-dfr-relay", "--duration", "3", "--json",
                  "--plot", "out.png", "--csv", "out.csv")
    assert res.rc == 0, res.stderr
    lines = [l for l in res.stdout.splitlines() if l.strip()]
    assert len(lines) == 1  # ONE object
    obj = json.loads(lines[0])
    for k in KEYS:
        assert k in obj, k
    assert (obj["scenario"], obj["network"], obj["controller"], obj["delay_model"]) == (
        "adaptive-dfr-relay", "relay", "adaptive-smith", "dfr")
    assert obj["iae"] > 0 and obj["iae_bound"] > 0
    assert obj["iae_ratio"] == pytest.approx(obj["iae"] / obj["iae_bound"], rel=1e-9)  # the definition
    assert (tmp_path / "out.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(tmp_path / "out.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {"t_s", "r_rps", "y_rps", "duty", "rtt_est_s", "rtt_true_s"} <= set(rows[0])
    # 3 s at 20 ms: about 150 controller samples (the first frames are in flight for one round trip)
    assert 130 <= len(rows) <= 152
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_explicit_flags_override_the_scenario(run_cli):
    res = run_cli("simulate", "--scenario", "smith-240", "--delay", "0.3", "--network", "fixed:0.3",
                  "--duration", "2", "--json")
    assert res.rc == 0, res.stderr
    obj = json.loads(res.stdout)
    assert (obj["scenario"], obj["controller"], obj["delay"], obj["network"], obj["duration"]) == (
        "smith-240", "smith", 0.3, "fixed:0.3", 2.0)


def test_text_output_has_the_metrics(run_cli):
    res = run_cli("simulate", "--scenario", "wired-pi", "--duration", "2")
    assert res.rc == 0, res.stderr
    for word in ("IAE", "bound", "overshoot", "settling", "RTT"):
        assert word in res.stdout


def test_plot_of_a_heavy_outage_run(run_cli, tmp_path):
    """relay+outage=5:2 delivers the queued frames bunched: --plot works as --csv does. The controller steps
    its PI (and logs a line) only on the first frame of a bunch, so the sample times never repeat."""
    res = run_cli("simulate", "--network", "relay+outage=5:2", "--duration", "9", "--plot", "o.png", "--csv", "o.csv")
    assert res.rc == 0, res.stderr
    assert (tmp_path / "o.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(tmp_path / "o.csv", newline="") as fh:
        t = [float(r["t_s"]) for r in csv.DictReader(fh)]
    # mostly outage (5/s of mean 2 s): ~60 PI steps on frames on time in 9 s (the rest predicted or bunched)
    assert len(t) > 30 and all(b > a for a, b in zip(t, t[1:]))


def test_csv_has_no_empty_column_and_duty_ref_is_the_float_reference(run_cli, tmp_path):
    res = run_cli("simulate", "--duration", "4", "--csv", "o.csv", "--controller", "pi", "--network", "p2p")
    assert res.rc == 0, res.stderr
    with open(tmp_path / "o.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = list(rows[0])
    assert cols == ["t_s", "r_rps", "y_rps", "duty", "duty_ref", "rtt_est_s", "rtt_true_s"]
    for c in cols:
        assert all(r[c] != "" for r in rows), c  # every cell filled
    # the C controller and the float reference agree to one PWM count (the rounding of the fixed-point
    # output; the design's quantisation report bounds it below 1 count for the thesis gains)
    assert max(abs(float(r["duty"]) - float(r["duty_ref"])) for r in rows) <= 1.0


def test_unwritable_output_fails_before_the_run(run_cli, tmp_path):
    (tmp_path / "afile").write_text("x")
    res = run_cli("simulate", "--duration", "1000", "--csv", "afile/o.csv")  # 1000 s would take ~20 s to run
    assert_one_line_error(res, "--csv", "afile", "not a folder")


def test_a_design_profile_longer_than_the_cap_is_refused_with_the_way_out(run_cli, tmp_path):
    """A two-point profile whose last step is at 10^5 s (28 hours) would make the run last that long (and take
    gigabytes): refused with one line before anything runs, and --duration runs a part of it."""
    from wncs.design.pipeline import load_design

    d = load_design(None)
    d["setpoint"]["profile"] = [[0.0, 50.0], [1.0e5, 60.0]]
    (tmp_path / "long.json").write_text(json.dumps(d))
    res = run_cli("simulate", "--design", "long.json", timeout=120)
    assert_one_line_error(res, "setpoint profile lasts", "more than the 3600 s", "--duration")
    ok = run_cli("simulate", "--design", "long.json", "--duration", "2", "--json", timeout=300)
    assert ok.rc == 0, ok.stderr


def test_without_a_design_one_line_names_the_thesis_motor_and_errors_are_apart_from_rejections(run_cli, tmp_path):
    """No --design: exit 0 and exactly one stderr line, that this is the built-in thesis motor and how to pass
    one's own (gen-firmware too). On a lossless relay run the parsers drop nothing (parser_errors 0) while
    the controller still rejects its late frames (controller_rejected, a field of its own)."""
    res = run_cli("simulate", "--scenario", "adaptive-dfr-relay", "--duration", "5", "--json")
    assert res.rc == 0, res.stderr
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and "built-in thesis motor" in err[0] and "--design design.json" in err[0]
    obj = json.loads(res.stdout)
    assert obj["frames_lost"] == 0 and obj["parser_errors"] == 0 and obj["controller_rejected"] > 0
    gen = run_cli("gen-firmware", "--board", "due", "--role", "controller", "-o", str(tmp_path / "p"))
    assert gen.rc == 0 and gen.stderr.strip().splitlines() == [err[0].replace("wncs simulate", "gen-firmware")]
    design = run_cli("design", "-o", str(tmp_path / "d.json"))
    assert design.rc == 0, design.stderr
    own = run_cli("simulate", "--design", str(tmp_path / "d.json"), "--duration", "1", "--json")
    assert own.rc == 0 and "built-in thesis motor" not in own.stderr


def test_check_fails_a_loop_that_swings_and_passes_one_that_settles(run_cli):
    """The plain PI over the relay network (a 160-400 ms round trip it was not designed for) swings to 135 %
    overshoot and on: settled false with no settling time, a limit cycle, and --check exits 1 with one line
    saying so. The adaptive Smith predictor on the same network settles every step: exit 0."""
    res = run_cli("simulate", "--controller", "pi", "--network", "relay", "--duration", "12", "--json", "--check")
    assert res.rc == 1, res.stderr
    obj = json.loads(res.stdout)
    assert obj["settled"] is False and obj["settling_time_s"] is None
    assert obj["limit_cycle"] is True and obj["diverging"] is False
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("wncs simulate: --check: the loop does not settle, limit-cycles"), last
    ok = run_cli("simulate", "--controller", "adaptive-smith", "--network", "relay", "--duration", "12", "--json",
                 "--check")
    assert ok.rc == 0, ok.stderr
    obj = json.loads(ok.stdout)
    assert obj["settled"] is True and obj["limit_cycle"] is False and obj["diverging"] is False
    assert 0 < obj["settling_time_s"] < 2.0
