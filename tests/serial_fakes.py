"""Serial-device fakes for the tests: real pseudo-terminals (os.openpty) with an HC-05 or a node in a thread.

A test tool (like ``goldens.py``), used by ``tests/tools/test_serialtools.py`` and
``tests/cli/test_serial_commands.py``.
"""

from __future__ import annotations

import os
import re
import select
import threading
import time
import tty

import pytest

from wncs.firmware import protocol as P

__all__ = ["Pty", "pty_pair", "FakeHc05", "FakeNode", "ident_line", "GARBAGE"]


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
            "UART": (lambda v: re.fullmatch(r"(9600|19200|38400|57600|115200),[01],[012]", v), "12"),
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
    b"1,2,3,4,5,6,7,8,9,10,11\r\n",             # wrong field count (no role has 11)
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
                    line = f"{20 * k},{k},{k % 100},{(7 * k) % 256},0,0,0,850,0\r\n".encode()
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
