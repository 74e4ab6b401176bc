"""``wncs reproduce``: a --quick smoke run whose report carries the reproduced numbers."""

from __future__ import annotations

import io
import math
import re

import pytest

from conftest import assert_one_line_error
from wncs.design import delay
from wncs.tools import report
from wncs.design import stability
from wncs.errors import WncsError

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    """One `wncs reproduce --quick` in a subprocess (stderr is a pipe: plain progress lines)."""
    from conftest import _run

    tmp = tmp_path_factory.mktemp("reproduce")
    res = _run(["-m", "wncs", "reproduce", "-o", "out", "--quick"], tmp, None, 600)
    assert res.rc == 0, res.stderr
    return res, tmp / "out", (tmp / "out" / "README.md").read_text(encoding="utf-8")


def test_progress_is_plain_lines_when_stderr_is_not_a_tty(quick_report):
    res, _, _ = quick_report
    lines = res.stderr.splitlines()
    n = len(report.QUICK_SCENARIOS) + 6
    assert "\r" not in res.stderr and "\x1b" not in res.stderr
    assert lines[0].startswith(f"[1/{n}] ") and any(l.startswith(f"[{n}/{n}] ") for l in lines)
    assert "wrote" in res.stdout


def test_tables_carry_the_reproduced_numbers(quick_report):
    _, _, md = quick_report
    # Table 4.1: every row's recomputed t_m equals the thesis's (integer ms, exact)
    for *_, tm, sample in report.THESIS_TABLE_4_1:
        assert f"| {sample} | {tm} | {tm} |" in md
    # Table 4.3: the exact ISE of each series at each tau, as formatted in the report (4 significant digits)
    ise = delay.ise_table()
    for k, vals in ise.items():
        for th, v in zip(report.THESIS_TABLE_4_3[k], vals):
            assert f"{report.fmt(th)} / {report.fmt(v)}" in md, (k, v)
    # Table 5.1: eq. 5.16 margins to 0.01 deg beside the printed ones
    import control

    delays = [d for d, _ in report.THESIS_TABLE_5_1]
    pm = stability.phase_margin_vs_delay(control.tf([4.159], [1, 3.888]), delays)
    for (d, th), p in zip(report.THESIS_TABLE_5_1, pm):
        assert f"| {d:g} | {th:g} | {p:.2f} |" in md
    # the thesis gains are recovered by the tuner from their own margins
    assert "| tuner: Kp (2.6.3.1) | 1.69 | 1.69 |" in md and "| tuner: Ki (1/s, eq. 2.68) | 7.44 | 7.44 |" in md
    # the PI loop's exact delay margin (196 ms for the thesis design, design.json margins.delay_margin_s)
    assert re.search(r"\| C\(z\) with ZOH\[G\(s\) e\^\(-s tau\)\] \| - \| - \| 0\.19\d* \|", md)
    # the errata link, relative to the report folder
    assert "(../docs/thesis-errata.md)" in md


def test_scenario_table_and_every_figure_exists(quick_report):
    _, out, md = quick_report
    for name in report.QUICK_SCENARIOS:
        assert f"| `{name}` |" in md
    assert "### PI vs classical vs adaptive Smith; DFR vs Pade vs exact" in md
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(links) >= len(report.QUICK_SCENARIOS) + 1 + 4
    for link in links:
        assert (out / link).read_bytes()[:8] == PNG, link
    assert not list(out.glob(".wncs-reproduce-*")) and not list(out.rglob(".*.tmp"))


def test_failure_leaves_no_half_written_report(tmp_path, monkeypatch):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "README.md").write_text("old report\n")
    (out / report.MANIFEST).write_text("README.md\n")  # an earlier report of ours

    def boom(*a, **k):
        raise WncsError("simulated failure in the Nyquist step")

    monkeypatch.setattr(stability, "plot_nyquist", boom)
    with pytest.raises(WncsError, match="simulated failure"):
        report.reproduce(out, quick=True, stream=io.StringIO())
    assert (out / "README.md").read_text() == "old report\n"  # untouched
    assert sorted(p.name for p in out.iterdir()) == [report.MANIFEST, "README.md"]  # no figures, no staging folder


def test_output_that_is_a_file_is_one_line(run_cli, tmp_path):
    (tmp_path / "afile").write_text("x")
    res = run_cli("reproduce", "-o", "afile")
    assert res.rc == 2
    assert_one_line_error(res, "afile", "folder")
    assert_one_line_error(run_cli("reproduce"), "-o")


def test_progress_bar_on_a_terminal_is_one_updating_line():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    s = Tty()
    p = report.Progress(3, s, width=10)
    for label in ("a", "b", "c"):
        p.step(label)
    p.done("ok")
    out = s.getvalue()
    assert out.count("\n") == 1 and out.endswith("\n")  # one line, rewritten in place with \r
    assert out.count("\r\x1b[K") == 4
    assert "[###-------] 2/3 b" in out and "[##########] 3/3 ok" in out


# --------------------------------------------------------------------------- a user's own design


def test_manifest_lists_every_file_of_the_report(quick_report):
    _, out, _ = quick_report
    listed = set((out / report.MANIFEST).read_text().split())
    on_disk = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != report.MANIFEST}
    assert listed == on_disk and "README.md" in listed and len(listed) > len(report.QUICK_SCENARIOS)


def test_gain_rows_of_a_plant_the_thesis_gains_do_not_cross_over():
    """A motor 20x weaker than the thesis's: the thesis gains give |L| < 1 (PM inf); the rows say so."""
    from wncs.design.pipeline import load_design

    d = load_design(None)
    d = dict(d, plant=dict(d["plant"], num=[x / 20.0 for x in d["plant"]["num"]]))
    rows = {r[0]: r for r in report.pi_gain_rows(d)}
    kp = rows["tuner: Kp (2.6.3.1)"]
    assert kp[2] == "-" and "no gain crossover" in kp[3]
    assert rows["tuner: Ki (1/s, eq. 2.68)"][2] == "-"
    assert rows["tuner gains: phase margin (deg)"][2] == "inf"


def test_foreign_folder_is_refused_and_left_alone(run_cli, tmp_path):
    """reproduce -o follows gen-firmware's rule: a non-empty folder without our manifest is not written."""
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "README.md").write_text("someone's notes\n")
    res = run_cli("reproduce", "--quick", "-o", "theirs")
    assert_one_line_error(res, "theirs", "not empty and was not written by wncs reproduce")
    assert (tmp_path / "theirs" / "README.md").read_text() == "someone's notes\n"
    assert sorted(p.name for p in (tmp_path / "theirs").iterdir()) == ["README.md"]


def test_failed_first_run_leaves_no_folder(tmp_path, monkeypatch):
    out = tmp_path / "new" / "rep"

    def boom(*a, **k):
        raise WncsError("simulated failure in the Nyquist step")

    monkeypatch.setattr(stability, "plot_nyquist", boom)
    with pytest.raises(WncsError, match="simulated failure"):
        report.reproduce(out, quick=True, stream=io.StringIO())
    assert not out.exists()


def test_rerun_replaces_its_own_report_and_removes_stale_files(tmp_path, monkeypatch):
    """A second run into its own folder is allowed; files of the last run it no longer writes are removed."""
    out = tmp_path / "rep"
    out.mkdir()
    (out / "scenario_gone.png").write_bytes(PNG)
    (out / "README.md").write_text("old report\n")
    (out / report.MANIFEST).write_text("README.md\nscenario_gone.png\n")
    monkeypatch.setattr(report, "QUICK_SCENARIOS", ("wired-pi",))  # one scenario: the run stays short
    res = report.reproduce(out, quick=True, stream=io.StringIO())
    assert not (out / "scenario_gone.png").exists()
    assert (out / "README.md").read_text().startswith("# wncs: the thesis reproduced")
    listed = set((out / report.MANIFEST).read_text().split())
    assert listed == {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and p.name != report.MANIFEST}
    assert len(res.metrics) == 1


@pytest.fixture(scope="module")
def real_motor_design(tmp_path_factory):
    """The real motor's data (tests/data/real-motor) taken through identify and design, as a user does."""
    from conftest import DATA, _run

    tmp = tmp_path_factory.mktemp("real")
    res = _run(["-m", "wncs", "identify", str(DATA / "real-motor" / "step_pwm255_20ms.csv"), "-o", "plant.json"],
               tmp, None, 300)
    assert res.rc == 0, res.stderr
    # the timeouts are for a loaded 2-core CI machine (standalone: design 27 s, reproduce --quick 2-5 min)
    res = _run(["-m", "wncs", "design", "--plant", "plant.json", "-o", "design.json", "-q"], tmp, None, 1800)
    assert res.rc == 0, res.stderr
    return tmp


def test_reproduce_of_the_real_motor_design_completes(real_motor_design):
    """reproduce --design of a non-thesis design failed with "phase_margin_deg must be a finite number (got inf)"."""
    from conftest import _run

    res = _run(["-m", "wncs", "reproduce", "--quick", "--design", "design.json", "-o", "rep"], real_motor_design,
               None, 1800)
    assert res.rc == 0, res.stderr
    md = (real_motor_design / "rep" / "README.md").read_text(encoding="utf-8")
    for name in report.QUICK_SCENARIOS:
        assert f"| `{name}` |" in md
    for link in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (real_motor_design / "rep" / link).read_bytes()[:8] == PNG, link


@pytest.mark.parametrize("board", ["due", "uno"])
def test_full_length_scenario_18_smith60_relay_2_runs_on_both_boards(board):
    """The full `wncs reproduce` stopped at scenario 18/31 (smith60-relay-2): "t must be finite and strictly
    increasing" -- two sensor frames reached the controller in the same millisecond."""
    import numpy as np

    from wncs.design.pipeline import load_design
    from wncs.sim import scenarios

    sc = scenarios.get("smith60-relay-2")
    names = [s.name for s in scenarios.list_scenarios()]
    assert (5 + names.index("smith60-relay-2") + 1, 6 + len(names)) == (18, 31)   # progress step 18/31
    res, (m, m2), yb, _ = report._run_scenario(sc, load_design(None), board, quick=False)
    # a bunched delivery: the controller steps (and logs) only the first frame of a bunch (the others step the
    # model and are answered with the duty in use), so t does not repeat
    assert np.all(np.diff(res.t) > 0)
    assert yb.shape == res.t.shape and m.iae_bound > 0 and math.isfinite(m.iae_ratio) and math.isfinite(m2.iae_ratio)
