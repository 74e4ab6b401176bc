"""The link UART's real rate per board (wncs.firmware.linkrate) against the chips' divider formulas."""

from __future__ import annotations

import pytest

from wncs.firmware.boards import load_board
from wncs.firmware.linkrate import MAX_ERROR, REFUSE_ERROR, good_rates, link_rate_problem, uart_rate


@pytest.mark.parametrize("board, baud, actual, setting", [
    ("uno", 115200, 16e6 / (8 * 17), "U2X, UBRR 16"),        # datasheet table, U2Xn = 1: +2.1 %
    ("uno", 57600, 16e6 / (8 * 35), "U2X, UBRR 34"),         # -0.8 % (normal speed would be +2.1 %)
    ("uno", 38400, 16e6 / (8 * 52), "U2X, UBRR 51"),
    ("due", 115200, 84e6 / (16 * 45), "BRGR 45"),            # the SAM core: (MCK / baud) >> 4, +1.27 %
    ("due", 57600, 84e6 / (16 * 91), "BRGR 91"),
])
def test_the_rate_is_the_dividers(board, baud, actual, setting):
    r = uart_rate(load_board(board), baud)
    assert r.actual == pytest.approx(actual, rel=1e-12) and r.setting == setting
    assert r.error == pytest.approx(actual / baud - 1, rel=1e-12)


@pytest.mark.parametrize("board", ["pico", "esp32"])
def test_fractional_dividers_make_every_hc05_rate(board):
    b = load_board(board)
    assert [g.baud for g in good_rates(b)] == [460800, 230400, 115200, 57600, 38400, 19200, 9600]
    assert all(abs(g.error) < 2.5e-3 for g in good_rates(b))   # ESP32 at 460800: divider 10.8750, -0.22 %


def test_the_default_rate_is_within_1_percent_on_every_shipped_board():
    """The default design's link (57600) needs no note in any board's report."""
    from wncs.design.pipeline import thesis_design
    from wncs.firmware.project import render_project
    from wncs.firmware.request import GenOptions

    d = thesis_design()
    assert d["link"]["baud"] == 57600
    for board in ("uno", "due", "pico", "esp32"):
        assert abs(uart_rate(load_board(board), 57600).error) <= MAX_ERROR
        _, report, _ = render_project(d, GenOptions(board=board, role="plant"))
        line = next(ln for ln in report.splitlines() if ln.startswith("link:"))
        assert line.startswith("link: 57600 baud 8N1") and "NOTE" not in line


def test_the_thesis_rate_is_refused_on_the_uno_and_noted_on_the_due():
    """115200 (thesis 3.10): +2.12 % on the Uno, past REFUSE_ERROR: one line naming the good rates; +1.27 % on
    the Due: generated, with the report's note. A wired node (no HC-05 link) is not refused."""
    import copy

    from wncs.design.pipeline import thesis_design
    from wncs.errors import WncsError
    from wncs.firmware.project import render_project
    from wncs.firmware.request import GenOptions

    d = copy.deepcopy(thesis_design())
    d["link"]["baud"] = 115200
    assert MAX_ERROR < abs(uart_rate(load_board("due"), 115200).error) <= REFUSE_ERROR \
        < abs(uart_rate(load_board("uno"), 115200).error)
    with pytest.raises(WncsError) as e:
        render_project(d, GenOptions(board="uno", role="plant"))
    msg = str(e.value)
    assert "\n" not in msg and "+2.12 %" in msg and "57600 (-0.79 %), 38400 (+0.16 %)" in msg and "wncs.toml" in msg
    render_project(d, GenOptions(board="uno", role="wired"))
    _, report, _ = render_project(d, GenOptions(board="due", role="plant"))
    line = next(ln for ln in report.splitlines() if ln.startswith("link:"))
    assert "+1.27 %" in line and "NOTE: above the 1 %" in line and "57600" in line
    assert link_rate_problem(load_board("uno"), 230400).startswith("link baud 230400 is too fast for the uno's UART")


def test_gen_firmware_refuses_a_bad_rate_in_one_line_and_writes_nothing(run_gen_firmware, tmp_path):
    import json

    from conftest import assert_one_line_error
    from wncs.design.pipeline import thesis_design

    d = json.loads(json.dumps(thesis_design()))
    d["link"]["baud"] = 115200
    (tmp_path / "d.json").write_text(json.dumps(d))
    res = run_gen_firmware("--design", "d.json", "--board", "uno", "--role", "controller", "-o", "proj")
    assert_one_line_error(res, "link baud 115200 is +2.12 % off on the uno", "57600")
    assert not (tmp_path / "proj").exists()
