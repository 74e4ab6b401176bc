"""The Uno's own link UART driver (templates/boards/uno_link_uart.h.j2, wncs.firmware.avr_uart).

The baud setting and the receiver tolerance against the ATmega328P datasheet, the ring sizes, which
roles get the driver, and, with avr-gcc, that the core's HardwareSerial is not linked (and cannot be:
its interrupt vectors clash with the driver's). The driver on the simulated chip is in
tests/sim/test_simavr.py.
"""

from __future__ import annotations

import subprocess

import pytest

from conftest import assert_one_line_error
from wncs.errors import WncsError
from wncs.firmware import avr_uart
from wncs.firmware.project import generate, render_project
from wncs.firmware.request import GenOptions
from wncs.firmware.protocol import PROTOCOL
from wncs.firmware.toolchain import build_avr_project, toolchain_available

needs_avr = pytest.mark.skipif(not toolchain_available("avr-gcc"), reason="avr-gcc not installed (scripts/setup.sh)")

F_CPU = 16_000_000


@pytest.fixture(scope="module")
def design():
    from wncs.design.pipeline import load_design

    return load_design(None)


@pytest.mark.parametrize("baud,ubrr,error_pct", [(9600, 207, 0.16), (38400, 51, 0.16), (115200, 16, 2.12)])
def test_baud_setting_is_the_cores_with_its_error(baud, ubrr, error_pct):
    """The Arduino core's rule at 16 MHz: U2X0, UBRR = (f/4/baud - 1) / 2; the rate is f / (8 (UBRR + 1))
    (datasheet table "Examples of UBRRn Settings", U2Xn = 1: 207 / 51 / 16, errors 0.2 / 0.2 / 2.1 %).
    The error to 0.01 % (the table rounds to 0.1 %)."""
    s = avr_uart.usart_setting(F_CPU, baud)
    assert (s.ubrr, s.u2x) == (ubrr, True)
    assert s.ubrr == (F_CPU // 4 // baud - 1) // 2
    assert s.actual == pytest.approx(F_CPU / (8 * (ubrr + 1)), rel=1e-12)
    assert 100 * s.error == pytest.approx(error_pct, abs=0.01)


def test_57600_at_16_mhz_uses_normal_speed_as_the_core_does():
    s = avr_uart.usart_setting(F_CPU, 57600)
    assert (s.ubrr, s.u2x) == (16, False)
    assert s.actual == pytest.approx(F_CPU / (16 * 17))


@pytest.mark.parametrize("baud, ubrr, u2x, error_pct", [(115200, 16, True, 2.12), (57600, 34, True, -0.79),
                                                       (38400, 51, True, 0.16), (9600, 207, True, 0.16)])
def test_the_drivers_setting_is_the_nearest_of_both_modes(baud, ubrr, u2x, error_pct):
    """The board layer's driver takes, of normal and double speed, the UBRR nearest the rate (the datasheet's
    "Examples of UBRRn Settings" at 16 MHz: 57600 is -0.8 % with U2Xn = 1, +2.1 % without)."""
    s = avr_uart.usart_setting_best(F_CPU, baud)
    assert (s.ubrr, s.u2x) == (ubrr, u2x) and 100 * s.error == pytest.approx(error_pct, abs=0.01)


def test_receiver_tolerance_matches_the_datasheet_tables():
    """Datasheet "Recommended Maximum Receiver Baud Rate Error", D = 8 (8N1): normal speed 95.36 / 104.58 %,
    double speed 96.00 / 103.90 % (two decimals, as printed)."""
    lo, hi = avr_uart.receiver_tolerance(u2x=False)
    assert (round(100 * lo, 2), round(100 * hi, 2)) == (95.36, 104.58)
    lo, hi = avr_uart.receiver_tolerance(u2x=True)
    assert (round(100 * lo, 2), round(100 * hi, 2)) == (96.00, 103.90)


def test_115200_is_within_the_tolerance_and_a_far_rate_is_refused():
    s = avr_uart.usart_setting(F_CPU, 115200)
    assert s.tolerance[0] <= 115200 / s.actual <= s.tolerance[1]
    with pytest.raises(WncsError, match=r"\+8\.5 % off"):  # 460800: UBRR 3 gives 500000 baud
        avr_uart.usart_setting(F_CPU, 460800)
    with pytest.raises(WncsError, match="not a positive rate"):
        avr_uart.usart_setting(F_CPU, 0)


def test_ring_sizes_from_the_rate_and_the_longest_loop_pass():
    """115200 baud, a 2 ms pass: ceil(2e-3 * 11520) + 1 = 25 bytes -> 32; 9600: 3 -> the 32-byte floor; the
    TX ring holds the longest frame; a need above 128 bytes is refused."""
    r = avr_uart.ring_sizes(115200, 2e-3, PROTOCOL.max_frame_len, 32)
    assert (r.rx_need, r.rx, r.tx) == (25, 32, 16)
    r = avr_uart.ring_sizes(9600, 2e-3, 10, 32)
    assert (r.rx_need, r.rx) == (3, 32)
    assert avr_uart.ring_sizes(115200, 5e-3, 10, 16).rx == 64  # 59 bytes
    with pytest.raises(WncsError, match="128"):
        avr_uart.ring_sizes(115200, 20e-3, 10, 32)


#: role -> uses the board layer's own driver (link roles whose Serial is the link and nothing else)
OWN_DRIVER = {"plant": True, "controller": True, "echo-master": True, "echo-slave": True,
              "wired": False, "ident": False, "hc05-at": False}


@pytest.mark.parametrize("role", sorted(OWN_DRIVER))
def test_which_roles_get_the_driver(design, role):
    files, _, _ = render_project(design, GenOptions(board="uno", role=role))
    board = files["include/wncs_board.h"]
    if OWN_DRIVER[role]:
        assert "ISR(USART_RX_vect)" in board and "#define WNCS_LINK wncs_link_uart0" in board
        assert "#define WNCS_LINK_UBRR 34u" in board and "#define WNCS_LINK_RX_RING 32u" in board
        assert "Serial." not in files["src/main.cpp"]
    else:
        assert "USART_RX_vect" not in board and "#define WNCS_LINK Serial" in board


def test_a_bad_driver_name_in_a_board_file_is_one_line(run_cli, tmp_path):
    from wncs.assets import boards_dir

    text = (boards_dir() / "uno.toml").read_text(encoding="utf-8").replace('driver = "usart0"', 'driver = "dma"')
    (tmp_path / "myuno.toml").write_text(text, encoding="utf-8")
    res = run_cli("gen-firmware", "--board", str(tmp_path / "myuno.toml"), "--role", "plant", "-o", str(tmp_path / "out"))
    assert_one_line_error(res, 'link.driver must be "usart0" or "core"')
    assert not (tmp_path / "out").exists()


@needs_avr
@pytest.mark.parametrize("role", ["plant", "controller", "echo-master", "echo-slave"])
def test_hardware_serial_is_not_linked(design, role, tmp_path_factory):
    """The driver's ELF has its own USART vectors and no HardwareSerial (object, vtable, buffers)."""
    tmp = tmp_path_factory.mktemp(role)
    generate(design, GenOptions(board="uno", role=role), tmp / "p")
    build = build_avr_project(tmp / "p", tmp_path_factory.getbasetemp() / "avr-build")
    syms = subprocess.run(["avr-nm", "-C", str(build.elf)], capture_output=True, text=True, check=True).stdout
    assert "HardwareSerial" not in syms and " Serial" not in syms
    assert "__vector_18" in syms and "__vector_19" in syms and "wncs_link_rx_overruns" in syms


@needs_avr
def test_naming_serial_next_to_the_driver_fails_at_link_time(design, tmp_path_factory):
    """Two drivers of USART0 cannot be linked: a sketch that also uses Serial pulls in HardwareSerial0, whose
    USART_RX/UDRE vectors are the driver's (the check the board layer relies on)."""
    tmp = tmp_path_factory.mktemp("clash")
    generate(design, GenOptions(board="uno", role="echo-slave"), tmp / "p")
    main = tmp / "p" / "src" / "main.cpp"
    main.write_text(main.read_text(encoding="utf-8") + "\nvoid wncs_test_clash(void) { Serial.write('x'); }\n",
                    encoding="utf-8")
    with pytest.raises(WncsError, match=r"link failed: .*multiple definition of `__vector_(18|19)'"):
        build_avr_project(tmp / "p", tmp_path_factory.getbasetemp() / "avr-build")
