"""``wncs identify``: the end-to-end command and every bad input (one line, exit 2).

The happy paths run the real console entry point in a subprocess (``run_cli``);
the bad-input matrix runs the same dispatcher in-process (``wncs.cli._run`` with
only this command registered) to stay fast; one bad input also goes through
the subprocess to prove the user sees one line and no traceback.
"""

import json
import os
import stat

import pytest

from conftest import CliResult, DATA, assert_one_line_error
from wncs import cli
from wncs.commands import identify

REAL = DATA / "real-motor" / "step_pwm255_20ms.csv"


def _identify_in_process(capsys, *args):
    parser = cli._Parser(prog="wncs")
    sub = parser.add_subparsers(dest="command", parser_class=cli._Parser)
    identify.register(sub)
    try:
        rc = cli._run(parser, ["identify", *map(str, args)])
    except SystemExit as exc:  # argparse usage errors
        rc = exc.code
    out = capsys.readouterr()
    return CliResult(rc, out.out, out.err)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    """Thesis-like ident.csv / val.csv, written by the command itself."""
    d = tmp_path_factory.mktemp("sim")
    parser = cli._Parser(prog="wncs")
    sub = parser.add_subparsers(dest="command", parser_class=cli._Parser)
    identify.register(sub)
    assert cli._run(parser, ["identify", "--simulate-thesis", str(d)]) == 0
    return d


def test_simulate_then_identify_end_to_end(run_cli, tmp_path, sim_dir):
    header = (sim_dir / "ident.csv").read_text().splitlines()
    # the thesis logger's pairing said in the file, then the columns
    assert header[:2] == ["#wncs-ident v1 pairing=next-tick", "time_ms,pwm,rps"] and len(header) == 2502
    assert len((sim_dir / "val.csv").read_text().splitlines()) == 1000
    res = run_cli("identify", sim_dir / "ident.csv", "--validate", sim_dir / "val.csv", "-o", "plant.json")
    assert res.rc == 0, res.stderr
    assert "time stamps in ms" in res.stdout and "chosen: order 1" in res.stdout
    doc = json.loads((tmp_path / "plant.json").read_text())
    assert doc["order"] == 1 and doc["units"]["output"] == "rps"
    # thesis model K = 4.159/3.888, tau = 1/3.888; acceptance 2 % / 3 %, fit >= 80 %
    assert doc["gain"] == pytest.approx(4.159 / 3.888, rel=0.02)
    assert doc["time_constant"] == pytest.approx(1 / 3.888, rel=0.03)
    assert doc["fit_percent"] >= 80.0
    assert [c["order"] for c in doc["candidates"]] == [1, 2]
    assert doc["source"]["validation"] == "val.csv" and doc["source"]["time_unit_detected"] == "ms"
    assert f"K = {doc['gain']:.5g}" in res.stdout


def test_real_rpm_recording_reports_rps_too(run_cli, tmp_path):
    res = run_cli("identify", REAL, "-o", "real.json")
    assert res.rc == 0, res.stderr
    doc = json.loads((tmp_path / "real.json").read_text())
    assert doc["units"]["output"] == "rpm" and doc["order"] == 1  # within 2 points of order 2
    assert doc["fit_percent"] >= 85.0
    assert "in rps:" in res.stdout and "rps/count" in res.stdout
    assert "constant" in res.stdout  # the single-step input is pointed out


def test_output_units_are_given_or_the_guess_is_stated(capsys, tmp_path):
    """A column named only 'speed' holding rpm: without --output-units the rps guess is printed; with it the
    model is the same as from the 'rpm' column (K = 2.78 rpm/count)."""
    (tmp_path / "speed.csv").write_text(REAL.read_text().replace("time_ms,pwm,rpm", "time_ms,pwm,speed"))
    res = _identify_in_process(capsys, tmp_path / "speed.csv", "--order", "1", "-o", tmp_path / "a.json")
    assert res.rc == 0 and "speed unit rps: assumed" in res.stdout and "--output-units" in res.stdout
    assert json.loads((tmp_path / "a.json").read_text())["units"]["output"] == "rps"
    res = _identify_in_process(capsys, tmp_path / "speed.csv", "--order", "1", "--output-units", "rpm",
                               "-o", tmp_path / "b.json")
    assert res.rc == 0 and "speed unit rpm: given (--output-units)" in res.stdout
    b = json.loads((tmp_path / "b.json").read_text())
    ref = _identify_in_process(capsys, REAL, "--order", "1", "-o", tmp_path / "c.json")
    assert ref.rc == 0 and "from the column name 'rpm'" in ref.stdout
    c = json.loads((tmp_path / "c.json").read_text())
    assert b["units"]["output"] == "rpm" and b["num"] == pytest.approx(c["num"], rel=1e-12)
    res = _identify_in_process(capsys, tmp_path / "speed.csv", "--order", "1", "--output-units", "rad/s",
                               "-o", tmp_path / "d.json")
    assert res.rc == 0 and "in rps:" in res.stdout


def test_missing_file_through_the_real_entry_point(run_cli):
    assert_one_line_error(run_cli("identify", "nope.csv"), "nope.csv does not exist")


def test_order_option_and_columns(capsys, tmp_path, sim_dir):
    out = tmp_path / "p.json"
    res = _identify_in_process(capsys, sim_dir / "ident.csv", "--order", "2", "--time-col", "time_ms",
                               "--input-col", "pwm", "--output-col", "rps", "-o", out)
    assert res.rc == 0, res.stderr
    doc = json.loads(out.read_text())
    assert doc["order"] == 2 and len(doc["candidates"]) == 1 and "gain" not in doc


def _csv(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = "time_ms,pwm,rps\n" + "".join(f"{20 * i},{100 + (i // 10) * 20},{2.5 * (i % 5)}\n" for i in range(40))


@pytest.mark.parametrize(
    "make_args, needles",
    [
        (lambda p: [p / "nope.csv"], ["does not exist"]),
        (lambda p: [p], ["is a folder"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--output-col", "speed"], ["no output column 'speed'", "available columns: time_ms, pwm, rps"]),
        (lambda p: [_csv(p, "a.csv", "when,pwm,rps\n" + "0,1,2\n" * 30)], ["cannot find the time column", "--time-col"]),
        (lambda p: [_csv(p, "a.csv", GOOD.replace("\n60,", "\n60x,", 1))], ["line 5", "is not a number"]),
        (lambda p: [_csv(p, "a.csv", GOOD.replace(",100,2.5\n", ",100,nan\n", 1))], ["line 3", "not a finite number"]),
        (lambda p: [_csv(p, "a.csv", GOOD.replace("\n100,", "\n70,", 1))], ["not increasing at line 7"]),
        (lambda p: [_csv(p, "a.csv", GOOD.replace("\n100,", "\n110,", 1))], ["uneven sampling at line 7"]),
        (lambda p: [_csv(p, "a.csv", "\n".join(GOOD.splitlines()[:15]) + "\n")], ["only 14 samples"]),
        (lambda p: [_csv(p, "a.csv", "time_ms,pwm,rps\n" + "".join(f"{20 * i},5,3\n" for i in range(30)))], ["constant"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--validate", p / "missing.csv"], ["missing.csv does not exist"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--order", "3"], ["invalid choice", "--order"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "-o", p], ["is a directory"]),
        (lambda p: [], ["missing DATA.csv"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--simulate-thesis", p / "s"], ["either DATA.csv or --simulate-thesis"]),
        (lambda p: ["--simulate-thesis", _csv(p, "f.txt", "x")], ["is a file"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--slots", "0"], ["--slots", "must be an integer > 0"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--slots", "20"], ["--slots 20", "is a speed (rps)"]),
        (lambda p: [_csv(p, "a.csv", GOOD.replace("rps", "counts", 1))], ["encoder counts", "--slots N"]),
        (lambda p: [_csv(p, "a.csv", GOOD), "--pairing", "sometimes"], ["invalid choice", "--pairing"]),
        (lambda p: [_csv(p, "a.csv", "#wncs-ident v1 pairing=next-tick\n" + GOOD), "--pairing", "same-tick"],
         ["--pairing same-tick contradicts line 1"]),
    ],
    ids=["missing", "dir", "unknown-col", "no-time-col", "text", "nan", "not-increasing", "uneven", "short",
         "flat-output", "bad-validation", "bad-order", "out-is-dir", "no-data", "both", "sim-into-file",
         "slots-0", "slots-on-speed", "counts-no-slots", "bad-pairing", "pairing-contradicts"],
)
def test_bad_inputs_are_one_line_exit_2(capsys, tmp_path, make_args, needles):
    res = _identify_in_process(capsys, *make_args(tmp_path))
    assert res.rc == 2
    assert_one_line_error(res, *needles)


def test_a_csv_past_the_input_limit_is_refused_before_it_is_read(capsys, tmp_path):
    """A 41 MB recording once took 1.09 GB to identify: the size is checked before the file is read."""
    big = _csv(tmp_path, "big.csv", GOOD)
    with open(big, "ab") as f:
        f.truncate(41_000_000)                         # sparse: the size is what is checked
    res = _identify_in_process(capsys, big)
    assert_one_line_error(res, "big.csv is 39.1 MiB, more than the 16 MiB", "split a long recording")


def test_output_that_is_not_a_regular_file_is_refused(capsys, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    res = _identify_in_process(capsys, _csv(tmp_path, "a.csv", GOOD), "-o", fifo)
    assert_one_line_error(res, "is not a regular file")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # left alone, not renamed over


def test_failed_run_leaves_the_old_plant_json(capsys, tmp_path):
    out = tmp_path / "plant.json"
    out.write_text('{"old": true}\n')
    bad = _csv(tmp_path, "a.csv", GOOD.replace("\n100,", "\n70,", 1))
    assert _identify_in_process(capsys, bad, "-o", out).rc == 2
    assert out.read_text() == '{"old": true}\n'


# ----------------------------------------------------------------------------- a user's own motor


@pytest.mark.parametrize("sep, decimal", [(";", "."), (";", ","), ("\t", "."), ("\t", ",")])
def test_semicolon_and_tab_csv_read_as_the_comma_file(capsys, tmp_path, sep, decimal):
    """A spreadsheet's semicolon (or tab) CSV, with decimal points or commas, gives the comma file's model exactly.

    It used to suggest --time-col: the whole header was taken as one column name.
    """
    text = REAL.read_text()
    other = "\n".join(sep.join(c.replace(".", decimal) for c in line.split(",")) for line in text.splitlines())
    p = tmp_path / "semi.csv"
    p.write_text(other + "\n")
    assert _identify_in_process(capsys, REAL, "--order", "1", "-o", tmp_path / "a.json").rc == 0
    res = _identify_in_process(capsys, p, "--order", "1", "-o", tmp_path / "b.json")
    assert res.rc == 0, res.stderr
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert (a["num"], a["den"]) == (b["num"], b["den"])   # the same numbers parsed: bit-identical fit


def test_one_column_header_names_the_separator_problem(capsys, tmp_path):
    p = tmp_path / "space.csv"
    p.write_text("time_ms pwm rpm\n" + "".join(f"{20 * k} 255 {k}\n" for k in range(30)))
    res = _identify_in_process(capsys, p, "-o", tmp_path / "x.json")
    assert_one_line_error(res, "1 column(s)", "commas, semicolons or tabs")
    assert "--time-col" not in res.stderr


def test_a_capture_is_read_as_it_says_a_bare_file_with_a_warning(capsys, tmp_path):
    """The capture's line (same-tick, 20 slots) over encoder counts: no warning, the pairing said; the same
    rows without it: the model still written, and one warning line after it naming the line to add."""
    from wncs.sim.motor import Motor
    from wncs.sim.plant import random_potentiometer

    m = Motor((4.159,), (1.0, 3.888), ts=0.02, slots=20)   # the thesis motor, logged as the sketch does
    m.reset()
    rows = "time_ms,pwm,counts\n"
    for i, d in enumerate(random_potentiometer(500, 0.02, seed=3)):
        m.hold(d, 0.02)
        rows += f"{20 * (i + 1)},{int(d)},{m.read_encoder()}\n"
    res = _identify_in_process(capsys, _csv(tmp_path, "cap.csv", "#wncs-ident v1 pairing=same-tick slots=20\n" + rows),
                               "--order", "1", "-o", tmp_path / "a.json")
    assert res.rc == 0 and res.stderr == "", res.stderr
    assert "pairing same-tick: line 1 (#wncs-ident)" in res.stdout and "encoder counts of the column 'counts'" in res.stdout
    res = _identify_in_process(capsys, _csv(tmp_path, "bare.csv", rows), "--slots", "20", "--order", "1",
                               "-o", tmp_path / "b.json")
    assert res.rc == 0 and (tmp_path / "b.json").is_file()
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("wncs identify: warning: ") and "#wncs-ident v1 pairing=same-tick" in lines[0]
