"""wncs.tools.serialtools over REAL pseudo-terminals (os.openpty), with fake devices in threads.

pyserial is not mocked: the code under test opens the pty's slave side by path
(or gets a pyserial port opened on it); a fake HC-05 or a fake node answers on
the master side.  Every read has a timeout and every thread is joined.
The fakes are tests/serial_fakes.py (tests/cli/test_serial_commands.py uses them too).
"""

from __future__ import annotations

import threading
import time

import pytest
import serial

from serial_fakes import GARBAGE, FakeHc05, FakeNode, ident_line, pty_pair  # noqa: F401  (pty_pair: a fixture)
from wncs.errors import WncsError
from wncs.firmware import protocol as P
from wncs.tools import serialtools as S

def test_configure_master_issues_table_3_3_and_verifies(pty_pair):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path, timeout=1.0) as hc:
        got = hc.configure(role="master", name="WNCS-C", pin="4321", bind="98:D3:31:FB:12:34")
    assert fake.commands == [
        "AT", "AT+NAME=WNCS-C", "AT+ROLE=1", "AT+PSWD=4321", "AT+UART=57600,0,0", "AT+CMODE=0",
        "AT+BIND=98d3,31,fb1234", "AT+NAME?", "AT+ROLE?", "AT+PSWD?", "AT+UART?", "AT+CMODE?", "AT+BIND?",
        "AT+ADDR?"]
    assert got == {"role": "master", "name": "WNCS-C", "pin": "4321", "uart": "57600,0,0", "cmode": 0,
                   "bind": "98d3,31,fb1234", "address": "98d3:31:fb1234"}
    assert fake.state["ROLE"] == "1" and fake.state["BIND"] == "98d3:31:fb1234"


def test_configure_slave(pty_pair):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path) as hc:
        got = hc.configure(role="slave", name="WNCS-P", pin="7391")
    assert not any(c.startswith(("AT+CMODE", "AT+BIND")) for c in fake.commands) and got["address"] == "98d3:31:fb1234"
    assert fake.state["ROLE"] == "0" and fake.state["UART"] == "57600,0,0"


@pytest.mark.parametrize("kwargs, needle", [
    (dict(role="slave", pin="1234"), "'1234' is a factory PIN"),
    (dict(role="slave", pin="0000"), "'0000' is a factory PIN"),
    (dict(role="slave", pin="739"), "'739' is shorter than 4 characters"),
    (dict(role="master", pin="7391"), "the master needs --bind ADDR"),
    (dict(role="master", pin="7391", cmode=1, bind="98d3:31:fb1234"), "cmode 1 lets the master connect to any"),
])
def test_guessable_pins_and_an_unbound_master_are_refused_before_sending(pty_pair, kwargs, needle):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match=needle):
            hc.configure(name="WNCS-X", **kwargs)
    assert fake.commands == []                                  # refused before the module is touched


def test_insecure_pin_accepts_the_factory_pin(pty_pair):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path) as hc:
        got = hc.configure(role="slave", name="WNCS-P", pin="1234", insecure_pin=True)
    assert got["pin"] == "1234" and "AT+PSWD=1234" in fake.commands


@pytest.mark.parametrize("errors, needles", [
    ({"AT+ROLE=1": "1D"}, ["ERROR:(1D)", "AT+ROLE=1", "undocumented error code 1D"]),
    ({"AT+PSWD=7391": "10"}, ["ERROR:(10)", "pass key too long"]),
    ({"AT+UART=57600,0,0": "12"}, ["ERROR:(12)", "invalid baud rate"]),
])
def test_error_answers_are_one_line_with_meaning(pty_pair, errors, needles):
    with FakeHc05(pty_pair, errors=errors), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError) as ei:
            hc.configure(role="master", name="WNCS-C", pin="7391", bind="98d3:31:fb1234")
    msg = str(ei.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg


def test_verification_catches_a_setting_that_did_not_stick(pty_pair):
    with FakeHc05(pty_pair, stuck_name=True), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match="reports NAME 'HC-05' after setting 'WNCS-C'"):
            hc.configure(role="slave", name="WNCS-C", pin="7391")


def test_silent_module_times_out_bounded(pty_pair):
    with FakeHc05(pty_pair, silent=True) as fake, S.Hc05(pty_pair.path, timeout=0.3) as hc:
        t0 = time.monotonic()
        with pytest.raises(S.Hc05NoAnswer, match="no answer to AT from .* within 0.3 s"):
            hc.ping(tries=2)
        elapsed = time.monotonic() - t0
    assert fake.commands == ["AT", "AT"]
    assert 0.5 < elapsed < 1.5      # two tries of 0.3 s, plus scheduling slack


def test_ping_retries_while_board_boots_and_query_without_ok(pty_pair):
    with FakeHc05(pty_pair, ignore_first=1, no_ok_queries=True) as fake, S.Hc05(pty_pair.path, timeout=0.3) as hc:
        hc.ping()
        assert hc.query("VERSION") == "2.0-20100601"     # thesis table form: +VERSION:... without OK
        assert hc.at("AT+ROLE?") == ["+ROLE:0"]
    assert fake.commands == ["AT", "AT", "AT+VERSION?", "AT+ROLE?"]


def test_unknown_command_maps_error_0(pty_pair):
    with FakeHc05(pty_pair), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match=r"ERROR:\(0\) to AT\+FOO\?: invalid AT command"):
            hc.at("AT+FOO?")


@pytest.mark.parametrize("bad", ["hello", "AT+ORGL\r\nAT+RESET", "AT+NAME=\x01"])
def test_at_rejects_malformed_commands(pty_pair, bad):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match="must start with AT and be printable ASCII"):
            hc.at(bad)
    assert fake.commands == []


@pytest.mark.parametrize("kwargs, needle", [
    (dict(role="boss", name="A", pin="7391"), "master or slave"),
    (dict(role="master", name="bad name!", pin="7391"), "name"),
    (dict(role="master", name="A", pin="12345678901234567"), "pin"),
    (dict(role="master", name="A", pin="7391", baud=12345), "baud 12345"),
    (dict(role="master", name="A", pin="7391", cmode=0), "needs --bind"),
    (dict(role="slave", name="A", pin="7391", bind="1:2:3"), "master only"),
    (dict(role="master", name="A", pin="7391", bind="zz:2:3"), "Bluetooth address"),
])
def test_configure_validates_before_sending(pty_pair, kwargs, needle):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match=needle):
            hc.configure(**kwargs)
    assert fake.commands == []


def test_bt_address_forms():
    v = 0x98D3 << 32 | 0x31 << 24 | 0xFB1234
    assert S.normalise_bt_address("98d3:31:fb1234") == (v, "98d3,31,fb1234")
    assert S.normalise_bt_address("98D3,31,FB1234") == (v, "98d3,31,fb1234")
    assert S.normalise_bt_address("98:d3:31:fb:12:34") == (v, "98d3,31,fb1234")
    assert S.normalise_bt_address("98-D3-31-FB-12-34")[0] == v
    assert S.normalise_bt_address("14:3:51f05") == (0x14 << 32 | 0x3 << 24 | 0x51F05, "14,3,51f05")
    for bad in ["", "98d3:31", "98d3:31:fb12345", "12345:1:1", "98:d3:31:fb:12", "g:1:1"]:
        with pytest.raises(WncsError):
            S.normalise_bt_address(bad)


def test_open_failure_is_one_line():
    with pytest.raises(WncsError, match="cannot open serial port /dev/does-not-exist: No such file") as ei:
        S.Hc05("/dev/does-not-exist")
    assert "\n" not in str(ei.value)


# ----------------------------------------------------------------------------- log streams


def _scripted_ident() -> tuple[bytes, list[int]]:
    lines = [(P.log_header("ident") + "\r\n").encode()]
    good = []
    for k in range(30):
        if k == 12:
            continue                      # a lost line: a gap in the sample counter
        lines.append(ident_line(k))
        good.append(k)
        if k % 5 == 4:
            lines.append(GARBAGE[k // 5 % len(GARBAGE)])
    lines.append(b"980,49,")              # an unterminated tail is never a record
    return b"".join(lines), good


def test_read_log_scripted_counts_exact(pty_pair):
    script, good = _scripted_ident()
    recs = []
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, script):
            res = S.read_log(ser, duration=0.6, on_record=recs.append)
    assert [r["sample"] for r in recs] == good
    assert recs[3] == {"role": "ident", "t_s": 0.06, "sample": 3, "duty": 21, "counts": 3}
    # 6 garbage lines (one of them over-long), 1 header, nothing dropped as partial (header first)
    assert (res.stream.records, res.garbage, res.overlong, res.stream.headers, res.partial) == (29, 6, 1, 1, 0)
    assert res.stream.role == "ident" and 0.55 < res.seconds < 1.5


def test_first_line_is_dropped_as_partial(pty_pair):
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, b"0,1,2,3\r\n" + ident_line(2) + ident_line(3)):
            res = S.read_log(ser, duration=0.4, role="ident")
    assert (res.partial, res.stream.records, res.garbage) == (1, 2, 0)


def test_line_reader_times_out_on_silence(pty_pair):
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        t0 = time.monotonic()
        assert S.LineReader(ser).readline(0.2) is None
        assert time.monotonic() - t0 < 1.0


def test_capture_writes_identify_csv(pty_pair, tmp_path):
    script, good = _scripted_ident()
    out = tmp_path / "ident.csv"
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, script):
            res, info = S.capture(ser, out, duration=0.6)
    rows = out.read_text().splitlines()
    # the sketch's pairing (a row: the duty of a tick and its counts) and slots, then the columns
    assert rows[:2] == ["#wncs-ident v1 pairing=same-tick slots=20", "time_ms,pwm,rps"]
    assert rows[2:5] == ["0,0,0", "20,7,2.5", "40,14,5"]          # rps = counts * 2.5 (20 slots, 20 ms)
    assert len(rows) == 2 + len(good) and info == {"rows": 29, "missing_samples": 1}
    assert rows[-1] == "580,203,72.5"


def test_capture_rescales_duty_and_counts(pty_pair, tmp_path):
    out = tmp_path / "ident.csv"
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, (P.log_header("ident") + "\n").encode() + b"100,5,4095,63\n"):
            S.capture(ser, out, duration=0.4, slots=315, ts=0.02, duty_max=4095)
    assert out.read_text().splitlines()[:3] == ["#wncs-ident v1 pairing=same-tick slots=315", "time_ms,pwm,rps",
                                                "100,255.0,10"]      # 63 / 315 / 0.02 = 10 rps


def test_capture_of_another_role_is_an_error(pty_pair, tmp_path):
    out = tmp_path / "ident.csv"
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, (P.log_header("plant") + "\n0,1,2,3,4\n").encode()):
            with pytest.raises(WncsError, match=r"no ident lines .*\(saw role=plant"):
                S.capture(ser, out, duration=0.3)
    assert not out.exists()


@pytest.mark.parametrize("keep, names", [(0, ["run.5.csv", "run.4.csv", "run.3.csv", "run.2.csv", "run.1.csv", "run.csv"]),
                                         (2, ["run.2.csv", "run.1.csv", "run.csv"])])
def test_log_csv_rotates_by_size_and_keeps_the_newest(pty_pair, tmp_path, keep, names):
    """Rotation at 1 KiB over 200 rows (5.2 KiB of rows, the headers on top): each file starts with the header, the rotated ones
    reached the limit; with keep=2 the oldest file is deleted and the rest is the newest rows, in order."""
    out = tmp_path / "run.csv"
    rows = [f"{20 * k},{k},{k % 50},{k % 256},0,0,0,900,0" for k in range(200)]
    script = (P.log_header("plant") + "\r\n" + "".join(r + "\r\n" for r in rows)).encode()
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, script, close_after=True):
            with pytest.raises(WncsError, match="failed while reading"):
                S.log_csv(ser, out, duration=5.0, rotate_mb=1 / 1024, keep=keep)
    files = sorted(tmp_path.iterdir(), key=lambda p: -int(p.name.split(".")[1]) if p.name != "run.csv" else 0)
    assert [p.name for p in files] == names
    got = []
    for p in files:
        text = p.read_text()
        assert text.startswith("t_ms,sample,counts,duty,missed,fault,glitches,step_max_us,overruns\n")
        if p != out:
            assert 1024 <= len(text) <= 1024 + max(len(r) for r in rows)   # past the limit by one row at most
        got += text.splitlines()[1:]
    assert got == rows[len(rows) - len(got):] and (keep == 0) == (len(got) == len(rows))


def test_log_csv_flushes_periodically_and_keeps_data_when_port_dies(pty_pair, tmp_path):
    out = tmp_path / "run.csv"
    script = (P.log_header("plant") + "\r\n").encode() + b"".join(
        f"{20 * k},{k},{k % 50},{k % 256},0,0,0,900,0\r\n".encode() for k in range(40))
    seen_during_run = {}

    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        node = FakeNode(pty_pair, script, close_after=True)

        def watch():
            deadline = time.monotonic() + 3
            while time.monotonic() < deadline and not (out.exists() and out.stat().st_size):
                time.sleep(0.01)
            seen_during_run["text"] = out.read_text() if out.exists() else None

        w = threading.Thread(target=watch)
        with node:
            w.start()
            with pytest.raises(WncsError, match="failed while reading"):
                S.log_csv(ser, out, duration=5.0, flush_every=0.1)
        w.join(timeout=5)
        assert not w.is_alive()
    # the periodic flush put whole lines on disk before the port died
    first = seen_during_run["text"]
    assert first is not None and first.startswith("t_ms,sample,counts,duty,missed,fault,glitches,step_max_us,overruns\n") \
        and first.endswith("\n")
    rows = out.read_text().splitlines()
    assert rows[0] == "t_ms,sample,counts,duty,missed,fault,glitches,step_max_us,overruns" and len(rows) == 41
    assert rows[13] == "240,12,12,12,0,0,0,900,0"
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]      # no temp file left behind


def test_monitor_prints_engineering_units(pty_pair):
    import io

    buf = io.StringIO()
    script = (P.log_header("controller") + "\n1240,62,10000,9750,180,80,-125,0,532,0\n1260,63,10000,0,0,80,-125,1,532,2\n"
              ).encode()
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, script):
            S.monitor(ser, duration=0.3, out=buf)
    assert buf.getvalue() == ("t=1.240s sample=62 setpoint=100.00rps speed=97.50rps duty=180 rtt=0.080s "
                              "fb=-1.25rps fault=none step_max=532us overruns=0\n"
                              "t=1.260s sample=63 setpoint=100.00rps speed=0.00rps duty=0 rtt=0.080s "
                              "fb=-1.25rps fault=STALL step_max=532us overruns=2\n")


def test_monitor_with_nothing_is_an_error(pty_pair):
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with pytest.raises(WncsError, match="no log lines from .* in 0.[23] s at 115200 baud"):
            S.monitor(ser, duration=0.2)


# ----------------------------------------------------------------------------- more bad answers


def test_configure_failing_at_the_pin_says_what_was_already_applied(pty_pair):
    """A PIN refused after NAME and ROLE were set: the line names both (read back) and what was not applied."""
    with FakeHc05(pty_pair, errors={"AT+PSWD=7391": "10"}) as fake, S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError) as ei:
            hc.configure(role="master", name="WNCS-C", pin="7391", bind="98d3:31:fb1234")
    msg = str(ei.value)
    assert "\n" not in msg
    assert "ERROR:(10)" in msg and "AT+PSWD=7391" in msg
    assert "already applied: NAME=WNCS-C (reads back WNCS-C), ROLE=1 (reads back 1)" in msg
    assert "not applied: UART, CMODE" in msg
    assert fake.state["NAME"] == "WNCS-C" and fake.state["ROLE"] == "1"   # really changed on the module
    assert "AT+UART=57600,0,0" not in fake.commands                      # and nothing after the failure


def test_configure_failing_at_the_first_setting_changed_nothing(pty_pair):
    with FakeHc05(pty_pair, errors={"AT+NAME=WNCS-P": "3"}), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match=r"nothing was changed; not applied: ROLE, PSWD, UART"):
            hc.configure(role="slave", name="WNCS-P", pin="7391")


def test_at_answer_reports_whether_ok_came(pty_pair):
    with FakeHc05(pty_pair, no_ok_queries=True, raw={"AT+NAME=X": ["+NAME:?"]}) as fake, \
            S.Hc05(pty_pair.path, timeout=0.3) as hc:
        assert hc.at_answer("AT") == S.AtAnswer([], True)
        assert hc.at_answer("AT+ROLE?") == S.AtAnswer(["+ROLE:0"], False)
        assert hc.at_answer("AT+NAME=X") == S.AtAnswer(["+NAME:?"], False)
    assert fake.state["NAME"] == "HC-05"
