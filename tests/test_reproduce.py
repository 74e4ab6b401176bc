"""``wncs reproduce``: a --quick smoke run whose report carries the reproduced numbers."""

from __future__ import annotations

import io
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

    def boom(*a, **k):
        raise WncsError("simulated failure in the Nyquist step")

    monkeypatch.setattr(stability, "plot_nyquist", boom)
    with pytest.raises(WncsError, match="simulated failure"):
        report.reproduce(out, quick=True, stream=io.StringIO())
    assert (out / "README.md").read_text() == "old report\n"  # untouched
    assert sorted(p.name for p in out.iterdir()) == ["README.md"]  # no figures, no staging folder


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
