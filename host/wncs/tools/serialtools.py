"""Host serial tools: HC-05 configuration, and reading the nodes' log lines.

Everything goes through pyserial (:func:`serial.serial_for_url`, so a device
path, a pty path or a pyserial URL such as ``loop://`` all work).

* :class:`Hc05` talks to an HC-05 in AT mode through the ``hc05-at``
  passthrough sketch at 38400 baud (thesis 3.9.2) and issues the commands of
  thesis table 3.3 (:meth:`Hc05.configure`), verifying each setting with its
  query form.
* :func:`read_log` reads a node's USB serial output (the log lines of
  ``docs/formats.md``, parsed by :mod:`wncs.firmware.protocol`); :func:`monitor`,
  :func:`log_csv` and :func:`capture` are the ``wncs monitor|log|capture``
  commands on top of it.  Garbage, partial and over-long lines are counted
  and skipped; the first line after opening the port is dropped (counted as
  ``partial``) unless it is a header line, because the port may be opened in
  the middle of a line.

``log_csv`` streams: it appends each record, flushes to disk every
``flush_every`` seconds (default 1 s) and at the end, so an interrupted run
(Ctrl-C, cable pulled, crash) keeps everything but the last second, and
rotates the file by size (:class:`CsvLog`); its memory does not grow with the
run.  ``capture`` writes once, atomically (:mod:`wncs.fileio`), at the end
(identification runs are short).
"""

from __future__ import annotations

import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, TextIO

import serial

from wncs.design.iddata import ident_header
from wncs.errors import WncsError
from wncs.fileio import atomic_write_text, check_output_file
from wncs.firmware.logformat import LogStream, log_fields
from wncs.registry import MODEL_FULL_SCALE, MotorFault, Role

__all__ = [
    "open_port",
    "LineReader",
    "HC05_ERRORS",
    "HC05_BAUDS",
    "FACTORY_PINS",
    "MIN_PIN_LENGTH",
    "Hc05",
    "Hc05NoAnswer",
    "AtAnswer",
    "normalise_bt_address",
    "ReadResult",
    "read_log",
    "format_record",
    "monitor",
    "CsvLog",
    "log_csv",
    "capture",
]

#: Error codes of ``ERROR:(x)`` answers (HC-03/05 AT command set, 2011).
HC05_ERRORS = {
    0x0: "invalid AT command",
    0x1: "default result",
    0x2: "PSKEY write error",
    0x3: "device name too long (more than 32 bytes)",
    0x4: "no device name",
    0x5: "Bluetooth address NAP too long",
    0x6: "Bluetooth address UAP too long",
    0x7: "Bluetooth address LAP too long",
    0x8: "no PIO number mask",
    0x9: "no PIO number",
    0xA: "no Bluetooth device",
    0xB: "device list too long",
    0xC: "no inquire access code",
    0xD: "inquire access code too long",
    0xE: "invalid inquire access code",
    0xF: "pass key has length 0",
    0x10: "pass key too long (more than 16 bytes)",
    0x11: "invalid module role",
    0x12: "invalid baud rate",
    0x13: "invalid stop bit",
    0x14: "invalid parity bit",
    0x15: "authentication device is not in the pair list",
    0x16: "SPP library not initialised",
    0x17: "SPP library initialised twice",
    0x18: "invalid inquire mode",
    0x19: "inquire time too long",
    0x1A: "no Bluetooth address",
    0x1B: "invalid safe mode",
    0x1C: "invalid encryption mode",
}

#: PINs HC-05 modules ship with; refused unless ``insecure_pin``.
FACTORY_PINS = ("1234", "0000")

#: Shortest PIN accepted without ``insecure_pin``.
MIN_PIN_LENGTH = 4

#: Baud rates an HC-05 accepts in ``AT+UART=``.
HC05_BAUDS = (4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600, 1382400)

_POLL_S = 0.05


def _port_name(port) -> str:
    return port if isinstance(port, str) else str(getattr(port, "port", None) or getattr(port, "name", port))


def open_port(port: str, baud: int, timeout: float = _POLL_S) -> serial.SerialBase:
    """Open ``port`` (device path, pty path or pyserial URL) at ``baud`` 8N1.

    Raises
    ------
    WncsError
        One line naming the port and the reason, if it cannot be opened.
    """
    try:
        return serial.serial_for_url(port, baudrate=baud, timeout=timeout, write_timeout=2.0)
    except (serial.SerialException, OSError, ValueError) as exc:
        errno_ = getattr(exc, "errno", None)
        reason = os.strerror(errno_) if isinstance(errno_, int) else (str(exc) or type(exc).__name__)
        raise WncsError(f"cannot open serial port {port}: {reason}; check --port (ls /dev/ttyACM* /dev/ttyUSB*) "
                        "and that no other program holds it") from None


class LineReader:
    """Bounded line splitter over a serial port.

    Parameters
    ----------
    ser : serial.SerialBase
        An open port; its ``timeout`` bounds each read.
    max_line : int
        Longer lines are discarded (counted in :attr:`overlong`) up to the next ``\\n``.
    """

    def __init__(self, ser, max_line: int = 256):
        self.ser = ser
        self.max_line = max_line
        self.overlong = 0
        self._buf = bytearray()
        self._discarding = False

    def readline(self, timeout: float) -> bytes | None:
        """The next line without its line end, or None if none completed within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            i = self._buf.find(b"\n")
            if i >= 0:
                line = bytes(self._buf[:i])
                del self._buf[:i + 1]
                if self._discarding:
                    self._discarding = False
                    continue
                if len(line) > self.max_line:
                    self.overlong += 1
                    continue
                return line.rstrip(b"\r")
            if len(self._buf) > self.max_line:
                if not self._discarding:
                    self.overlong += 1
                self._discarding = True
                self._buf.clear()
            if time.monotonic() >= deadline:
                return None
            try:
                data = self.ser.read(max(1, self.ser.in_waiting))
            except (serial.SerialException, OSError) as exc:
                raise WncsError(f"serial port {_port_name(self.ser)} failed while reading ({exc}); "
                                "check the cable and that no other program uses the port") from None
            self._buf += data


# ----------------------------------------------------------------------------- HC-05


class Hc05NoAnswer(WncsError):
    """The HC-05 (or the passthrough sketch) did not answer in time."""


@dataclass
class AtAnswer:
    """The answer to one AT command.

    Attributes
    ----------
    lines : list of str
        The lines before ``OK`` (or all lines received before the timeout).
    ok : bool
        True if the module ended its answer with ``OK``; False if the
        timeout ended it (lines came, but no ``OK``).
    """

    lines: list
    ok: bool


def normalise_bt_address(addr: str) -> tuple[int, str]:
    """Parse a Bluetooth address; return ``(value, hc05_form)``.

    Accepts the HC-05's own ``NAP:UAP:LAP`` form as ``AT+ADDR?`` prints it
    (``98d3:31:fb1234``, leading zeros dropped), the same with commas, and the
    usual six octets (``98:D3:31:FB:12:34``).  ``hc05_form`` is what
    ``AT+BIND=`` wants: ``NAP,UAP,LAP`` in lower-case hex (``98d3,31,fb1234``).
    """
    s = addr.strip().lower()
    parts = re.split(r"[:,]", s)
    if len(parts) == 3 and all(re.fullmatch(r"[0-9a-f]{1,%d}" % n, p) for p, n in zip(parts, (4, 2, 6))):
        nap, uap, lap = (int(p, 16) for p in parts)
    elif len(octets := re.split(r"[:-]", s)) == 6 and all(re.fullmatch(r"[0-9a-f]{2}", p) for p in octets):
        o = [int(p, 16) for p in octets]
        nap, uap, lap = o[0] << 8 | o[1], o[2], o[3] << 16 | o[4] << 8 | o[5]
    else:
        raise WncsError(f"Bluetooth address {addr!r} is not NAP:UAP:LAP (as AT+ADDR? prints it, e.g. 98d3:31:fb1234) "
                        "or six hex octets (98:D3:31:FB:12:34)")
    return (nap << 32) | (uap << 24) | lap, f"{nap:x},{uap:x},{lap:x}"


class Hc05:
    """An HC-05 in AT mode behind the ``hc05-at`` passthrough sketch.

    Parameters
    ----------
    port : str or serial.SerialBase
        Port path/URL (opened here) or an open port (used as is, not closed).
    baud : int
        The sketch's USB baud rate (38400, as the HC-05's AT mode, thesis 3.9.2).
    timeout : float
        Seconds to wait for the answer to each command.
    """

    def __init__(self, port, baud: int = 38400, timeout: float = 1.0):
        self.name = _port_name(port)
        self._own = isinstance(port, str)
        self.ser = open_port(port, baud) if self._own else port
        self.ser.timeout = _POLL_S
        self.timeout = timeout
        self._reader = LineReader(self.ser)

    def close(self) -> None:
        """Close the port if this object opened it."""
        if self._own:
            self.ser.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def at(self, cmd: str, timeout: float | None = None) -> list[str]:
        """Send one AT command; return the answer lines before ``OK`` (see :meth:`at_answer`)."""
        return self.at_answer(cmd, timeout).lines

    def at_answer(self, cmd: str, timeout: float | None = None) -> "AtAnswer":
        """Send one AT command; return the answer lines and whether ``OK`` ended them.

        A module that answers a query without the final ``OK`` (thesis table
        3.3 shows ``+NAME:<Param>`` alone) is tolerated: the lines received
        before the timeout are returned with ``ok`` False.

        Raises
        ------
        WncsError
            ``ERROR:(x)`` or ``FAIL`` answers (with the meaning of ``x``), or a
            malformed command.
        Hc05NoAnswer
            Nothing at all within the timeout.
        """
        if not isinstance(cmd, str) or not re.fullmatch(r"AT[\x20-\x7e]*", cmd.strip(), flags=re.IGNORECASE):
            raise WncsError(f"AT command {cmd!r} must start with AT and be printable ASCII (e.g. \"AT+VERSION?\")")
        cmd = cmd.strip()
        timeout = self.timeout if timeout is None else timeout
        self.ser.reset_input_buffer()
        self._reader._buf.clear()
        try:
            self.ser.write(cmd.encode("ascii") + b"\r\n")
            self.ser.flush()
        except (serial.SerialException, OSError) as exc:
            raise WncsError(f"cannot write to {self.name} ({exc}); check the cable") from None
        lines: list[str] = []
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            raw = self._reader.readline(remaining)
            if raw is None:
                break
            line = raw.decode("ascii", "replace").strip()
            if not line:
                continue
            if line == "OK":
                return AtAnswer(lines, True)
            mt = re.fullmatch(r"ERROR[:\s]*\(?\s*([0-9A-Fa-f]{1,2})?\s*\)?", line)
            if mt or line.startswith("ERROR"):
                code = int(mt.group(1), 16) if mt and mt.group(1) else None
                meaning = HC05_ERRORS.get(code, f"undocumented error code {code:X}" if code is not None else "no code")
                raise WncsError(f"HC-05 on {self.name} answered {line} to {cmd}: {meaning}; "
                                "check the command and its parameter against thesis table 3.3")
            if line == "FAIL":
                raise WncsError(f"HC-05 on {self.name} answered FAIL to {cmd}; the module refused the command")
            lines.append(line)
        if lines:
            return AtAnswer(lines, False)
        raise Hc05NoAnswer(f"no answer to {cmd} from {self.name} within {timeout:g} s; hold the HC-05 button while "
                           "powering it (AT mode, thesis 3.9.2), upload the hc05-at sketch and check --baud 38400")

    def ping(self, tries: int = 3) -> None:
        """Send ``AT`` until it answers ``OK`` (the board may still be booting after the port opened)."""
        for i in range(tries):
            try:
                self.at("AT")
                return
            except Hc05NoAnswer:
                if i == tries - 1:
                    raise

    def query(self, key: str) -> str:
        """Value of ``AT+<key>?`` (``+KEY:value`` or ``+KEY=value``; quotes and spaces removed)."""
        cmd = f"AT+{key}?"
        for line in self.at(cmd):
            mt = re.fullmatch(r"\+\s*%s\s*[:=]\s*(.*)" % re.escape(key), line, flags=re.IGNORECASE)
            if mt:
                return mt.group(1).strip().strip('"')
        raise WncsError(f"HC-05 on {self.name} gave no +{key}: line to {cmd}; is this an HC-05 in AT mode?")

    def _partial_state(self, applied, skipped) -> str:
        """What a configure that stopped half-way changed: each applied setting, read back if the module answers."""
        if not applied:
            parts = ["nothing was changed"]
        else:
            done = []
            for key, value in applied:
                try:
                    back = self.at_answer(f"AT+{key}?", timeout=min(self.timeout, 0.5)).lines
                    mt = next((re.fullmatch(r"\+\s*%s\s*[:=]\s*(.*)" % key, ln, flags=re.IGNORECASE) for ln in back
                               if re.fullmatch(r"\+\s*%s\s*[:=]\s*(.*)" % key, ln, flags=re.IGNORECASE)), None)
                    now = f"reads back {mt.group(1).strip()}" if mt else "no read-back"
                except WncsError:
                    now = "no read-back"
                done.append(f"{key}={value} ({now})")
            parts = ["already applied: " + ", ".join(done)]
        parts.append("not applied: " + ", ".join(k for k, _ in skipped) if skipped else "nothing else was pending")
        return "; ".join(parts) + "; fix the cause and run configure again (it sets every value anew)"

    def configure(self, role: str, name: str, pin: str, baud: int | None = None, cmode: int | None = None,
                  bind: str | None = None, insecure_pin: bool = False) -> dict:
        """Configure the module with the commands of thesis table 3.3 and verify them.

        Issues ``AT``, ``AT+NAME=``, ``AT+ROLE=``, ``AT+PSWD=``,
        ``AT+UART=<baud>,0,0`` (1 stop bit, no parity: the 8N1 of the Arduino
        link; the thesis's note "Param2 = 1, Param3 = 2" would mean 2 stop bits
        and even parity), ``AT+CMODE=`` and ``AT+BIND=`` (master only, in the
        ``NAP,UAP,LAP`` form), then reads each back with its query form.

        Parameters
        ----------
        role : {"master", "slave"}
        name : str
            1..32 characters of ``A-Z a-z 0-9 _ - .``.
        pin : str
            4..16 letters or digits, not a factory PIN (:data:`FACTORY_PINS`);
            1..16 with ``insecure_pin``.
        baud : int, optional
            Link baud rate, one of :data:`HC05_BAUDS`: the rate the nodes' UARTs were generated for
            (``link.baud`` of the design; by default the default design's, 57600: the thesis's 115200
            is 2.12 % off on the Uno, :mod:`wncs.firmware.linkrate`).
        cmode : {0}, optional
            Master only: 0 = connect to the bound address only (the default).
            1 (any slave in range) is refused: a master that takes any slave
            can be captured by any HC-05 with the same PIN.
        bind : str
            Master only, and required for it: the slave's address (see
            :func:`normalise_bt_address`).
        insecure_pin : bool
            Accept a factory or short PIN (a bench set-up; anyone in range can
            pair with it).

        Returns
        -------
        dict
            The verified settings, plus ``address`` (``AT+ADDR?``, None if the
            module does not answer it).

        Raises
        ------
        WncsError
            A refused or unanswered setting: the one line names it, the
            settings already applied before it (each read back from the
            module where it answers) and the ones not applied.
        """
        if role not in ("master", "slave"):
            raise WncsError(f"HC-05 role {role!r} must be master or slave")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,32}", name):
            raise WncsError(f"HC-05 name {name!r} must be 1..32 characters of A-Z a-z 0-9 _ - .")
        if not isinstance(pin, str) or not re.fullmatch(r"[A-Za-z0-9]{1,16}", pin):
            raise WncsError(f"HC-05 pin {pin!r} must be 4..16 letters or digits (e.g. 7391)")
        if not insecure_pin and (pin in FACTORY_PINS or len(pin) < MIN_PIN_LENGTH):
            why = "is a factory PIN" if pin in FACTORY_PINS else f"is shorter than {MIN_PIN_LENGTH} characters"
            raise WncsError(f"HC-05 pin {pin!r} {why}, which anyone in range can guess; choose 4..16 letters or "
                            "digits of your own, or pass --insecure-pin for a bench set-up")
        if baud is None:
            from wncs.design.config import default_config

            baud = int(default_config()["link"]["baud"])
        if baud not in HC05_BAUDS:
            raise WncsError(f"HC-05 baud {baud} is not one of {', '.join(map(str, HC05_BAUDS))}")
        if cmode not in (None, 0, 1):
            raise WncsError(f"HC-05 cmode {cmode!r} must be 0 (bound address) or 1 (any address)")
        if role == "slave" and (bind is not None or cmode is not None):
            raise WncsError("--bind and --cmode apply to the master only; the slave accepts any master")
        bind_value = bind_form = None
        if bind is not None:
            bind_value, bind_form = normalise_bt_address(bind)
        if role == "master":
            if cmode == 1:
                raise WncsError("cmode 1 lets the master connect to any slave in range; bind it to its slave with "
                                "--bind ADDR (cmode 0)")
            if bind is None:
                raise WncsError("the master needs --bind ADDR, the slave's address (its AT+ADDR? answer, printed "
                                "by configuring the slave), so that it connects to that slave only")
            cmode = 0
        self.ping()
        steps = [("NAME", name), ("ROLE", "1" if role == "master" else "0"), ("PSWD", pin), ("UART", f"{baud},0,0")]
        if role == "master":
            steps.append(("CMODE", str(cmode)))
            if bind_form is not None:
                steps.append(("BIND", bind_form))
        for i, (key, value) in enumerate(steps):
            try:
                self.at(f"AT+{key}={value}")
            except WncsError as exc:
                raise WncsError(f"{exc} -- {self._partial_state(steps[:i], steps[i + 1:])}") from None
        got = {"name": self.query("NAME"), "role": self.query("ROLE"), "pin": self.query("PSWD"),
               "uart": self.query("UART")}
        want = {"name": name, "role": "1" if role == "master" else "0", "pin": pin, "uart": f"{baud},0,0"}
        if role == "master":
            got["cmode"] = self.query("CMODE")
            want["cmode"] = str(cmode)
        for k in want:
            a, b = got[k].replace(" ", ""), want[k]
            if (k == "uart" and [x.strip() for x in a.split(",")] != b.split(",")) or (k != "uart" and a != b):
                raise WncsError(f"HC-05 on {self.name} reports {k.upper()} {got[k]!r} after setting {b!r}; "
                                "power-cycle it in AT mode and configure again")
        out = {"role": role, "name": name, "pin": pin, "uart": f"{baud},0,0"}
        if role == "master":
            out["cmode"] = cmode
        if bind_form is not None:
            back = self.query("BIND")
            try:
                ok = normalise_bt_address(back)[0] == bind_value
            except WncsError:
                ok = False
            if not ok:
                raise WncsError(f"HC-05 on {self.name} reports BIND {back!r} after setting {bind_form}; configure again")
            out["bind"] = bind_form
        try:
            out["address"] = self.query("ADDR")
        except WncsError:
            out["address"] = None
        return out


# ----------------------------------------------------------------------------- log streams


@dataclass
class ReadResult:
    """What :func:`read_log` saw.

    Attributes
    ----------
    stream : LogStream
        Role and counters (records, garbage, headers, other_role).
    partial : int
        First line dropped because the port may have opened mid-line (0 or 1).
    overlong : int
        Lines longer than the line limit (also counted in :attr:`garbage`).
    seconds : float
        Time spent reading.
    interrupted : bool
        Stopped by Ctrl-C.
    """

    stream: LogStream
    partial: int = 0
    overlong: int = 0
    seconds: float = 0.0
    interrupted: bool = False

    @property
    def garbage(self) -> int:
        """Unusable lines: unparsable plus over-long."""
        return self.stream.garbage + self.overlong

    def summary(self) -> str:
        """One line for stderr."""
        s = self.stream
        return (f"role={s.role or '?'} records={s.records} garbage={self.garbage} partial={self.partial} "
                f"headers={s.headers} other_role={s.other_role} in {self.seconds:.1f} s")


def read_log(port, baud: int = 115200, duration: float | None = None, role: str | None = None,
             raw: bool = False, on_record: Callable[[dict], None] | None = None,
             on_tick: Callable[[], None] | None = None, tick_s: float = 1.0,
             max_line: int = 256) -> ReadResult:
    """Read log lines from a node until ``duration`` s have passed (or Ctrl-C).

    Parameters
    ----------
    port : str or serial.SerialBase
        Opened here (input buffer flushed) and closed at the end, or an open port used as is.
    baud : int
    duration : float, optional
        Seconds to read; None = until Ctrl-C.
    role : str, optional
        Expected role (else taken from the first header line).
    raw : bool
        Records as the integers of the line (names with units) instead of engineering units.
    on_record : callable, optional
        Called with each record.
    on_tick : callable, optional
        Called every ``tick_s`` seconds (periodic flushing).
    """
    stream = LogStream(role, raw=raw)
    own = isinstance(port, str)
    ser = open_port(port, baud) if own else port
    ser.timeout = _POLL_S
    if own:
        ser.reset_input_buffer()
    reader = LineReader(ser, max_line=max_line)
    res = ReadResult(stream)
    t0 = time.monotonic()
    next_tick = t0 + tick_s
    first = True
    try:
        while True:
            now = time.monotonic()
            if duration is not None and now - t0 >= duration:
                break
            if on_tick is not None and now >= next_tick:
                on_tick()
                next_tick = now + tick_s
            wait = 0.1 if duration is None else max(0.0, min(0.1, t0 + duration - now))
            line = reader.readline(wait)
            if line is None:
                continue
            if first:
                first = False
                if not line.startswith(b"#wncs-"):   # a header or an error line: whole
                    res.partial = 1
                    continue
            rec = stream.feed(line)
            if rec is not None and on_record is not None:
                on_record(rec)
    except KeyboardInterrupt:
        res.interrupted = True
    finally:
        res.overlong = reader.overlong
        res.seconds = time.monotonic() - t0
        if own:
            ser.close()
    return res


def format_record(rec: dict) -> str:
    """One record in engineering units: ``t=1.240s sample=62 setpoint=100.00rps ... rtt=0.080s ... fault=none``.

    The motor fault column shows the fault's name (:class:`wncs.registry.MotorFault`), a latched one in
    capitals (``fault=STALL``)."""
    out = []
    for k, v in rec.items():
        if k == "role":
            continue
        if k == "step_max_s":   # us: a step of a few hundred us reads 0.000s in ms
            out.append(f"step_max={round(v * 1e6)}us")
        elif k.endswith("_s"):
            out.append(f"{k[:-2]}={v:.3f}s")
        elif k.endswith("_rps"):
            out.append(f"{k[:-4]}={v:.2f}rps")
        elif k == "fault":
            name = MotorFault.name_of(v)   # a latched fault in capitals: it stands out in a scrolling monitor
            out.append(f"fault={name if v == 0 else name.upper()}")
        else:
            out.append(f"{k}={v}")
    return " ".join(out)


def _no_records(port, baud, res: ReadResult, need: str = "log") -> WncsError:
    s = res.stream
    if s.last_error:
        return WncsError(f"the node on {_port_name(port)} reports {s.last_error}")
    seen = f"saw role={s.header_role}, " if s.header_role else ""
    return WncsError(f"no {need} lines from {_port_name(port)} in {res.seconds:.1f} s at {baud} baud "
                     f"({seen}{res.garbage} garbage lines); check --baud and that the node runs a wncs sketch")


def monitor(port, baud: int = 115200, duration: float | None = None, role: str | None = None,
            out: TextIO | None = None) -> ReadResult:
    """Print each record in engineering units to ``out`` (stdout); WncsError if none came."""
    out = out or sys.stdout

    def show(rec):
        out.write(format_record(rec) + "\n")
        out.flush()

    res = read_log(port, baud, duration, role, on_record=show)
    if res.stream.records == 0 and not res.interrupted:
        raise _no_records(port, baud, res)
    return res


def _csv(header, rows) -> str:
    return ",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows)


class CsvLog:
    """A CSV that grows line by line, flushed on request and rotated by size, in constant memory.

    The first :meth:`write` creates ``path`` (replacing an older file) with
    the header; a file that reached ``rotate_bytes`` is closed and renamed
    ``run.1.csv`` (the older ones shifted to ``run.2.csv``...; beyond
    ``keep`` they are deleted, ``keep = 0`` keeps them all) and a new
    ``path`` begins, again with the header, so each file reads on its own.

    Parameters
    ----------
    path : Path
    header : list of str
    rotate_bytes : int
        Size at which the file is rotated; 0 = never.
    keep : int
        Rotated files kept; 0 = all.
    """

    def __init__(self, path, header, rotate_bytes: int = 0, keep: int = 0):
        self.path = Path(path)
        self.header = ",".join(header) + "\n"
        self.rotate_bytes = rotate_bytes
        self.keep = keep
        self.rows = 0
        self.files = 0
        self._f = None
        self._size = 0

    def rotated(self, n: int) -> Path:
        """The name of the ``n``-th newest rotated file (``run.csv`` -> ``run.1.csv``)."""
        return self.path.with_name(f"{self.path.stem}.{n}{self.path.suffix}")

    def _open(self) -> None:
        try:
            self._f = open(self.path, "w", encoding="ascii", newline="")
        except OSError as exc:
            raise WncsError(f"cannot write {self.path} ({exc.strerror}); give a writable -o") from None
        self._f.write(self.header)
        self._size = len(self.header)
        self.files += 1

    def _rotate(self) -> None:
        self._f.close()
        self._f = None
        try:
            n = 1
            while self.rotated(n).exists() and (self.keep == 0 or n < self.keep):
                n += 1
            if self.keep and n >= self.keep and self.rotated(n).exists():
                self.rotated(n).unlink()
            for k in range(n, 1, -1):
                os.replace(self.rotated(k - 1), self.rotated(k))
            os.replace(self.path, self.rotated(1))
        except OSError as exc:
            raise WncsError(f"cannot rotate {self.path} ({exc.strerror}); check the folder, or give --rotate-mb 0")
        self._open()

    def write(self, row) -> None:
        """Append one row (a sequence of integers)."""
        if self._f is None:
            self._open()
        elif self.rotate_bytes and self._size >= self.rotate_bytes:
            self._rotate()
        line = ",".join(map(str, row)) + "\n"
        self._f.write(line)
        self._size += len(line)
        self.rows += 1

    def flush(self) -> None:
        """Hand what was written to the operating system and the disk."""
        if self._f is not None:
            self._f.flush()
            os.fsync(self._f.fileno())

    def close(self) -> None:
        if self._f is not None:
            self.flush()
            self._f.close()
            self._f = None


def log_csv(port, path, baud: int = 115200, duration: float | None = None, role: str | None = None,
            flush_every: float = 1.0, rotate_mb: float = 0.0, keep: int = 0) -> ReadResult:
    """Record a node's log lines to the CSV ``path``: one column per field, the raw integers.

    The columns are the log fields (``t_ms,sample,...``: names carry the units,
    values are lossless).  Each record is appended as it comes (memory stays
    constant however long the run), the file is flushed to disk every
    ``flush_every`` s (0 = only at the end) and at the end, so an interrupted
    run keeps everything but the last ``flush_every`` s, and it is rotated at
    ``rotate_mb`` MiB (see :class:`CsvLog`).

    Raises
    ------
    WncsError
        ``path`` cannot be written (checked before the port is opened), no
        record received (nothing is written, an older file stays), or the port
        failed (what was received is flushed first).
    """
    check_output_file(path, "-o", "run.csv")  # before recording: a bad path must not cost the run
    if not rotate_mb >= 0 or not keep >= 0:
        raise WncsError("--rotate-mb and --keep must be >= 0 (0: never rotate, keep every rotated file)")
    state = {"log": None}

    def add(rec):
        if state["log"] is None:
            fields = log_fields(rec["role"])
            state["fields"] = fields
            state["log"] = CsvLog(path, fields, int(rotate_mb * 2 ** 20), keep)
        state["log"].write([rec[f] for f in state["fields"]])

    def flush():
        if state["log"] is not None:
            state["log"].flush()

    try:
        res = read_log(port, baud, duration, role, raw=True, on_record=add,
                       on_tick=flush if flush_every > 0 else None, tick_s=flush_every or 1.0)
    finally:
        if state["log"] is not None:
            state["log"].close()
    if state["log"] is None:
        raise _no_records(port, baud, res)
    return res


def capture(port, path, baud: int = 115200, duration: float | None = None, slots: int = 20, ts: float = 0.02,
            duty_max: int = MODEL_FULL_SCALE) -> tuple[ReadResult, dict]:
    """Record an ``ident`` stream to ``path`` as ``time_ms,pwm,rps`` for ``wncs identify``, after the line
    ``#wncs-ident v1 pairing=same-tick slots=N`` (the sketch pairs the duty of a tick with its counts).

    ``rps = counts / slots / ts`` (2.5 rps per count at 20 slots, 20 ms,
    docs/formats.md); ``pwm = duty * 255 / duty_max`` (the 8-bit duty of the
    thesis model; identity for an 8-bit board); ``time_ms`` is the node's
    ``t_ms``.

    Returns
    -------
    (ReadResult, dict)
        The read statistics and ``{"rows", "missing_samples"}`` (gaps in the
        sample counter: lines lost on the USB link).
    """
    if slots <= 0 or ts <= 0 or duty_max <= 0:
        raise WncsError("capture needs slots > 0, ts > 0 and duty_max > 0")
    check_output_file(path, "-o", "ident.csv")  # before recording: a bad path must not cost the run
    rows, info = [], {"rows": 0, "missing_samples": 0}
    last = {"sample": None}

    def add(rec):
        if last["sample"] is not None and rec["sample"] > last["sample"] + 1:
            info["missing_samples"] += rec["sample"] - last["sample"] - 1
        last["sample"] = rec["sample"]
        pwm = rec["duty"] if duty_max == MODEL_FULL_SCALE else round(rec["duty"] * MODEL_FULL_SCALE / duty_max, 3)
        rows.append([rec["t_ms"], pwm, f"{rec['counts'] / slots / ts:.6g}"])

    res = read_log(port, baud, duration, Role.IDENT, raw=True, on_record=add)
    if not rows:
        raise _no_records(port, baud, res, need=Role.IDENT)
    # the sketch's pairing (a row: the duty of a tick and its counts) and its slot count, said in the file
    atomic_write_text(path, ident_header("same-tick", slots) + "\n" + _csv(["time_ms", "pwm", "rps"], rows))
    info["rows"] = len(rows)
    return res, info
