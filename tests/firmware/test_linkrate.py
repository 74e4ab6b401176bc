"""The link UART's real rate per board (wncs.firmware.linkrate) against the chips' divider formulas."""

from __future__ import annotations

import pytest

from wncs.firmware.boards import load_board
from wncs.firmware.linkrate import MAX_ERROR, good_rates, uart_rate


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


def test_the_thesis_rate_is_above_the_limit_on_the_arduinos_and_the_report_says_so():
    from wncs.design.pipeline import thesis_design
    from wncs.firmware.project import render_project
    from wncs.firmware.request import GenOptions

    for board in ("uno", "due"):
        assert abs(uart_rate(load_board(board), 115200).error) > MAX_ERROR
        assert 57600 in [g.baud for g in good_rates(load_board(board))]
        _, report, _ = render_project(thesis_design(), GenOptions(board=board, role="plant"))
        line = next(ln for ln in report.splitlines() if ln.startswith("link:"))
        assert "NOTE: above the 1 %" in line and "57600" in line
    _, report, _ = render_project(thesis_design(), GenOptions(board="pico", role="plant"))
    assert "NOTE" not in next(ln for ln in report.splitlines() if ln.startswith("link:"))
