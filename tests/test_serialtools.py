"""wncs.tools.serialtools over REAL pseudo-terminals (os.openpty), with fake devices in threads.

pyserial is not mocked: the code under test opens the pty's slave side by path
(or gets a pyserial port opened on it); a fake HC-05 or a fake node answers on
the master side.  Every read has a timeout and every thread is joined.
``test_cli_serial.py`` imports the fakes from here.
"""

from __future__ import annotations

import os
import re
import select
import threading
import time
import tty

import pytest
import serial

from wncs.firmware import protocol as P
from wncs.tools import serialtools as S
from wncs.errors import WncsError


class Pty:
    """A pty pair; ``path`` is the slave device a tool opens, ``master`` the fake device's end."""

    def __init__(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)          # no echo / line discipline before pyserial configures it
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self._closed = False

    def close_master(self):
        if not self._closed:
            os.close(self.master)
            self._closed = True

    def close(self):
        self.close_master()
        os.close(self.slave)


@pytest.fixture
def pty_pair():
    p = Pty()
    yield p
    p.close()


class _Device(threading.Thread):
    """Base of the fakes: a thread on the master fd, stopped and joined by ``stop()``."""

    def __init__(self, pty: Pty):
        super().__init__(daemon=True)
        self.pty = pty
        self.fd = pty.master
        self._stop_evt = threading.Event()
        self.error = None

    def write(self, data: bytes) -> bool:
        """Write all of ``data`` unless stopped; False if stopped first."""
        view = memoryview(data)
        while view and not self._stop_evt.is_set():
            try:
                n = os.write(self.fd, view)
                view = view[n:]
            except BlockingIOError:
                self._stop_evt.wait(0.002)
            except OSError:
                return False
        return not view

    def stop(self):
        self._stop_evt.set()
        self.join(timeout=5)
        assert not self.is_alive(), "fake device thread did not stop"
        if self.error:
            raise self.error

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


class FakeHc05(_Device):
    """Answers AT commands like an HC-05 v2.0 in AT mode (CRLF-terminated lines).

    errors: command -> hex error code to answer with; ignore_first: number of
    commands to swallow (board still booting); no_ok_queries: answer queries
    without the final OK (thesis table 3.3 form); stuck_name: ignore AT+NAME=; raw: verbatim answers.
    """

    def __init__(self, pty, errors=None, ignore_first=0, no_ok_queries=False, silent=False, stuck_name=False,
                 raw=None):
        super().__init__(pty)
        self.raw = raw or {}  # command -> lines answered verbatim (no OK): a module that garbles or stalls
        self.state = {"NAME": "HC-05", "ROLE": "0", "PSWD": "1234", "UART": "9600,0,0", "CMODE": "1",
                      "BIND": "0:0:0", "ADDR": "98d3:31:fb1234", "VERSION": "2.0-20100601"}
        self.errors = errors or {}
        self.ignore = ignore_first
        self.no_ok_queries = no_ok_queries
        self.silent = silent
        self.stuck_name = stuck_name
        self.commands: list[str] = []

    def reply(self, *lines):
        self.write(b"".join(l.encode() + b"\r\n" for l in lines))

    def handle(self, cmd: str):
        self.commands.append(cmd)
        if self.silent:
            return
        if self.ignore:
            self.ignore -= 1
            return
        if cmd in self.errors:
            return self.reply(f"ERROR:({self.errors[cmd]})")
        if cmd in self.raw:
            return self.reply(*self.raw[cmd])
        if cmd == "AT":
            return self.reply("OK")
        mt = re.fullmatch(r"AT\+([A-Z]+)(\?|=(.*))", cmd)
        if not mt or mt.group(1) not in self.state:
            return self.reply("ERROR:(0)")
        key, val = mt.group(1), mt.group(3)
        if mt.group(2) == "?":
            lines = [f"+{key}:{self.state[key]}"]
            return self.reply(*lines) if self.no_ok_queries else self.reply(*lines, "OK")
        checks = {
            "NAME": (lambda v: 0 < len(v) <= 32, "3"),
            "ROLE": (lambda v: v in ("0", "1", "2"), "11"),
            "PSWD": (lambda v: 0 < len(v) <= 16, "10"),
            "UART": (lambda v: re.fullmatch(r"(9600|38400|115200),[01],[012]", v), "12"),
            "CMODE": (lambda v: v in ("0", "1", "2"), "0"),
            "BIND": (lambda v: re.fullmatch(r"[0-9a-f]{1,4},[0-9a-f]{1,2},[0-9a-f]{1,6}", v), "7"),
        }
        if key not in checks:
            return self.reply("ERROR:(0)")
        ok, code = checks[key]
        if not ok(val):
            return self.reply(f"ERROR:({code})")
        if not (key == "NAME" and self.stuck_name):
            self.state[key] = val.replace(",", ":") if key == "BIND" else val
        self.reply("OK")

    def run(self):
        buf = b""
        try:
            while not self._stop_evt.is_set():
                r, _, _ = select.select([self.fd], [], [], 0.02)
                if not r:
                    continue
                try:
                    buf += os.read(self.fd, 256)
                except (BlockingIOError, OSError):
                    continue
                while b"\r\n" in buf:
                    line, buf = buf.split(b"\r\n", 1)
                    self.handle(line.decode("ascii", "replace"))
        except Exception as exc:  # surfaced by stop()
            self.error = exc


def ident_line(k: int) -> bytes:
    """The fake ident node's pattern: t_ms = 20 k, duty = 7 k mod 256, counts = k mod 100."""
    return f"{20 * k},{k},{(7 * k) % 256},{k % 100}\r\n".encode()


GARBAGE = [
    b"\xff\xfe\x00garbage\r\n",                 # binary noise
    b"12,3\r\n",                                # a partial line
    b"x" * 400 + b"\r\n",                       # over-long line
    b"#wncs-log v9 role=ident fields=a\r\n",    # a header of another version
    b"1,2,3,4,5,6\r\n",                         # wrong field count (no role has 6)
    b"20,-3,1,1\r\n",                           # negative sample
]


class FakeNode(_Device):
    """Writes ``script`` (bytes) once, or, with ``stream=True``, a header then ident (or plant) lines
    until stopped, with one garbage line after every 9 records and the header again every 50 records
    (a tool that opens the port mid-stream has flushed the first one)."""

    def __init__(self, pty, script: bytes = b"", stream: bool = False, period: float = 0.001,
                 role: str = "ident", close_after: bool = False):
        super().__init__(pty)
        self.script = script
        self.stream = stream
        self.period = period
        self.role = role
        self.close_after = close_after
        self.written = 0

    def run(self):
        try:
            if not self.stream:
                self.write(self.script)
                if self.close_after:
                    time.sleep(0.2)
                    self.pty.close_master()
                return
            self.write((P.log_header(self.role) + "\r\n").encode())
            k = 0
            while not self._stop_evt.is_set():
                if self.role == "ident":
                    line = ident_line(k)
                else:
                    line = f"{20 * k},{k},{k % 100},{(7 * k) % 256},0\r\n".encode()
                if not self.write(line):
                    break
                if k % 9 == 8:
                    self.write(GARBAGE[(k // 9) % len(GARBAGE)])
                if k % 50 == 49:
                    self.write((P.log_header(self.role) + "\r\n").encode())
                k += 1
                self.written = k
                self._stop_evt.wait(self.period)
        except Exception as exc:
            self.error = exc


# ----------------------------------------------------------------------------- HC-05


def test_configure_master_issues_table_3_3_and_verifies(pty_pair):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path, timeout=1.0) as hc:
        got = hc.configure(role="master", name="WNCS-C", pin="4321", bind="98:D3:31:FB:12:34")
    assert fake.commands == [
        "AT", "AT+NAME=WNCS-C", "AT+ROLE=1", "AT+PSWD=4321", "AT+UART=115200,0,0", "AT+CMODE=0",
        "AT+BIND=98d3,31,fb1234", "AT+NAME?", "AT+ROLE?", "AT+PSWD?", "AT+UART?", "AT+CMODE?", "AT+BIND?",
        "AT+ADDR?"]
    assert got == {"role": "master", "name": "WNCS-C", "pin": "4321", "uart": "115200,0,0", "cmode": 0,
                   "bind": "98d3,31,fb1234", "address": "98d3:31:fb1234"}
    assert fake.state["ROLE"] == "1" and fake.state["BIND"] == "98d3:31:fb1234"


def test_configure_slave_and_master_any(pty_pair):
    with FakeHc05(pty_pair) as fake, S.Hc05(pty_pair.path) as hc:
        got = hc.configure(role="slave", name="WNCS-P", pin="1234")
        assert "AT+CMODE=1" not in fake.commands and got["address"] == "98d3:31:fb1234"
        assert fake.state["ROLE"] == "0" and fake.state["UART"] == "115200,0,0"
        fake.commands.clear()
        got = hc.configure(role="master", name="WNCS-C", pin="1234")
        assert "AT+CMODE=1" in fake.commands and not any(c.startswith("AT+BIND") for c in fake.commands)
        assert got["cmode"] == 1


@pytest.mark.parametrize("errors, needles", [
    ({"AT+ROLE=1": "1D"}, ["ERROR:(1D)", "AT+ROLE=1", "undocumented error code 1D"]),
    ({"AT+PSWD=1234": "10"}, ["ERROR:(10)", "pass key too long"]),
    ({"AT+UART=115200,0,0": "12"}, ["ERROR:(12)", "invalid baud rate"]),
])
def test_error_answers_are_one_line_with_meaning(pty_pair, errors, needles):
    with FakeHc05(pty_pair, errors=errors), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError) as ei:
            hc.configure(role="master", name="WNCS-C", pin="1234")
    msg = str(ei.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg


def test_verification_catches_a_setting_that_did_not_stick(pty_pair):
    with FakeHc05(pty_pair, stuck_name=True), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match="reports NAME 'HC-05' after setting 'WNCS-C'"):
            hc.configure(role="slave", name="WNCS-C", pin="1234")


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
    (dict(role="boss", name="A", pin="1"), "master or slave"),
    (dict(role="master", name="bad name!", pin="1"), "name"),
    (dict(role="master", name="A", pin="12345678901234567"), "pin"),
    (dict(role="master", name="A", pin="1", baud=12345), "baud 12345"),
    (dict(role="master", name="A", pin="1", cmode=0), "needs --bind"),
    (dict(role="master", name="A", pin="1", cmode=1, bind="1:2:3"), "needs --cmode 0"),
    (dict(role="slave", name="A", pin="1", bind="1:2:3"), "master only"),
    (dict(role="master", name="A", pin="1", bind="zz:2:3"), "Bluetooth address"),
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
    assert rows[0] == "time_ms,pwm,rps"
    assert rows[1:4] == ["0,0,0", "20,7,2.5", "40,14,5"]          # rps = counts * 2.5 (20 slots, 20 ms)
    assert len(rows) == 1 + len(good) and info == {"rows": 29, "missing_samples": 1}
    assert rows[-1] == "580,203,72.5"


def test_capture_rescales_duty_and_counts(pty_pair, tmp_path):
    out = tmp_path / "ident.csv"
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, (P.log_header("ident") + "\n").encode() + b"100,5,4095,63\n"):
            S.capture(ser, out, duration=0.4, slots=315, ts=0.02, duty_max=4095)
    assert out.read_text().splitlines()[1] == "100,255.0,10"      # 63 / 315 / 0.02 = 10 rps


def test_capture_of_another_role_is_an_error(pty_pair, tmp_path):
    out = tmp_path / "ident.csv"
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, (P.log_header("plant") + "\n0,1,2,3,4\n").encode()):
            with pytest.raises(WncsError, match=r"no ident lines .*\(saw role=plant"):
                S.capture(ser, out, duration=0.3)
    assert not out.exists()


def test_log_csv_rewrites_periodically_and_keeps_data_when_port_dies(pty_pair, tmp_path):
    out = tmp_path / "run.csv"
    script = (P.log_header("plant") + "\r\n").encode() + b"".join(
        f"{20 * k},{k},{k % 50},{k % 256},0\r\n".encode() for k in range(40))
    seen_during_run = {}

    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        node = FakeNode(pty_pair, script, close_after=True)

        def watch():
            deadline = time.monotonic() + 3
            while time.monotonic() < deadline and not out.exists():
                time.sleep(0.01)
            seen_during_run["text"] = out.read_text() if out.exists() else None

        w = threading.Thread(target=watch)
        with node:
            w.start()
            with pytest.raises(WncsError, match="failed while reading"):
                S.log_csv(ser, out, duration=5.0, flush_every=0.1)
        w.join(timeout=5)
        assert not w.is_alive()
    # the periodic rewrite produced a complete file before the port died
    first = seen_during_run["text"]
    assert first is not None and first.startswith("t_ms,sample,counts,duty,missed\n") and first.endswith("\n")
    rows = out.read_text().splitlines()
    assert rows[0] == "t_ms,sample,counts,duty,missed" and len(rows) == 41
    assert rows[13] == "240,12,12,12,0"
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]      # no temp file left behind


def test_monitor_prints_engineering_units(pty_pair):
    import io

    buf = io.StringIO()
    script = (P.log_header("controller") + "\n1240,62,10000,9750,180,80,-125\n").encode()
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with FakeNode(pty_pair, script):
            S.monitor(ser, duration=0.3, out=buf)
    assert buf.getvalue() == ("t=1.240s sample=62 setpoint=100.00rps speed=97.50rps duty=180 rtt=0.080s "
                              "fb=-1.25rps\n")


def test_monitor_with_nothing_is_an_error(pty_pair):
    with serial.Serial(pty_pair.path, 115200, timeout=0.05) as ser:
        with pytest.raises(WncsError, match="no log lines from .* in 0.[23] s at 115200 baud"):
            S.monitor(ser, duration=0.2)


# ----------------------------------------------------------------------------- issue 8 defects


def test_configure_failing_at_the_pin_says_what_was_already_applied(pty_pair):
    """A PIN refused after NAME and ROLE were set: the line names both (read back) and what was not applied."""
    with FakeHc05(pty_pair, errors={"AT+PSWD=1234": "10"}) as fake, S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError) as ei:
            hc.configure(role="master", name="WNCS-C", pin="1234")
    msg = str(ei.value)
    assert "\n" not in msg
    assert "ERROR:(10)" in msg and "AT+PSWD=1234" in msg
    assert "already applied: NAME=WNCS-C (reads back WNCS-C), ROLE=1 (reads back 1)" in msg
    assert "not applied: UART, CMODE" in msg
    assert fake.state["NAME"] == "WNCS-C" and fake.state["ROLE"] == "1"   # really changed on the module
    assert "AT+UART=115200,0,0" not in fake.commands                      # and nothing after the failure


def test_configure_failing_at_the_first_setting_changed_nothing(pty_pair):
    with FakeHc05(pty_pair, errors={"AT+NAME=WNCS-P": "3"}), S.Hc05(pty_pair.path) as hc:
        with pytest.raises(WncsError, match=r"nothing was changed; not applied: ROLE, PSWD, UART"):
            hc.configure(role="slave", name="WNCS-P", pin="1234")


def test_at_answer_reports_whether_ok_came(pty_pair):
    with FakeHc05(pty_pair, no_ok_queries=True, raw={"AT+NAME=X": ["+NAME:?"]}) as fake, \
            S.Hc05(pty_pair.path, timeout=0.3) as hc:
        assert hc.at_answer("AT") == S.AtAnswer([], True)
        assert hc.at_answer("AT+ROLE?") == S.AtAnswer(["+ROLE:0"], False)
        assert hc.at_answer("AT+NAME=X") == S.AtAnswer(["+NAME:?"], False)
    assert fake.state["NAME"] == "HC-05"
