"""The firmware's log lines: one definition of their columns, for the C that prints them and the host that reads them.

A node writes a header line ``#wncs-log v2 role=<role> fields=<f1>,<f2>,...``
and then one line of comma-separated integers per sample (docs/formats.md,
"Log lines"). :data:`LOG_FIELD_DEFS` says what every column is (unit, scale,
sign) and :data:`LOG_ROLES` which columns each role prints, in order. From
them

* :func:`log_print_c` renders the sketches' print statements (the role
  templates give one C expression per column name), and :func:`log_header`
  their header line;
* :func:`parse_log_line` and :class:`LogStream` read lines in engineering
  units for the serial tools, and the emulator looks columns up by name
  (:func:`wncs.sim.simresult.parse_log`);
* each project's manifest (:mod:`wncs.firmware.manifest`) repeats its role's
  columns.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Mapping

from wncs.errors import WncsError
from wncs.registry import Role

__all__ = [
    "LOG_VERSION",
    "LogField",
    "LOG_FIELD_DEFS",
    "LOG_ROLES",
    "log_fields",
    "log_spec",
    "log_print_c",
    "log_store_c",
    "log_header",
    "LOG_ERROR_PREFIX",
    "log_error_line",
    "parse_log_error",
    "CONTROLLER_INIT_FAILED",
    "parse_log_header",
    "parse_log_line",
    "LogStream",
]

#: Version of the log-line format (the ``v1`` of the header line).
LOG_VERSION = 2

@dataclass(frozen=True)
class LogField:
    """One column of a log line: the integer the firmware prints and what it means.

    Attributes
    ----------
    name : str
        Column name (ends in its raw unit: ``_ms``, ``_crps`` = centi-rps).
    unit : str
        Engineering unit of ``value = integer * scale``.
    scale : float
        Engineering value per printed integer.
    quantity : str
        Name of the engineering value (``t_ms`` -> ``t_s``, ``speed_crps`` -> ``speed_rps``).
    signed : bool
        Whether a negative integer is valid (otherwise the line is garbage).
    description : str
    """

    name: str
    unit: str
    scale: float
    quantity: str
    signed: bool
    description: str

    def in_unit(self, v):
        """The engineering value of a printed integer (or an integer array): ``v * scale``.

        Divides by the integer reciprocal where there is one (``v / 100``, ``v / 1000``), which is
        correctly rounded where ``v * 0.01`` is not.
        """
        if self.scale == 1.0:
            return v
        inv = round(1.0 / self.scale)
        return v / inv if abs(inv * self.scale - 1.0) < 1e-12 else v * self.scale

    def to_dict(self) -> dict:
        """JSON-able (the ``log.fields`` entries of ``wncs-project.json``)."""
        return {"name": self.name, "unit": self.unit, "scale": self.scale, "quantity": self.quantity,
                "signed": self.signed, "description": self.description}


def _f(name, unit, scale, quantity, signed, description):
    return LogField(name, unit, float(scale), quantity, signed, description)


#: Every log column, by name (docs/formats.md, "Log lines").
LOG_FIELD_DEFS = {f.name: f for f in (
    _f("t_ms", "s", 1e-3, "t_s", False, "millis() of the node when it wrote the line"),
    _f("sample", "sample", 1, "sample", False, "sample counter (the sensor frame's 8-bit sample number on the link roles)"),
    _f("setpoint_crps", "rps", 1e-2, "setpoint_rps", True, "setpoint"),
    _f("speed_crps", "rps", 1e-2, "speed_rps", True, "measured speed (encoder counts of the sample x rps per count)"),
    _f("duty", "PWM counts", 1, "duty", False, "duty in the board's PWM counts (0..pwm_max)"),
    _f("rtt_ms", "s", 1e-3, "rtt_s", False, "round-trip time (the RTT estimate on the controller)"),
    _f("fb_crps", "rps", 1e-2, "fb_rps", True, "the PI's feedback (Smith predictor y_fb; = speed without predictor)"),
    _f("counts", "encoder counts", 1, "counts", False, "encoder counts of the sample"),
    _f("missed", "ticks", 1, "missed", False, "ticks the plant node missed so far"),
    _f("sent", "byte", 1, "sent", False, "last echo byte sent (1..150)"),
    _f("received", "byte", 1, "received", False, "echo byte received"),
    _f("fault", "code", 1, "fault", False, "the motor fault the plant's interlock latched (0 none, 1 stall, "
       "2 overspeed, 3 init: wncs.registry.MotorFault)"),
    _f("step_max_us", "s", 1e-6, "step_max_s", False, "the longest loop() of the node since reset, us (saturates at "
       "65535): its own step time, measured with micros() / time.ticks_us()"),
    _f("overruns", "loops", 1, "overruns", False, "loops longer than the design's overrun limit (sampling.overrun of "
       "Ts) since reset (saturates at 65535)"),
    _f("glitches", "edges", 1, "glitches", False, "encoder edges the glitch filter rejected since reset (saturates at "
       "65535): bounce or noise closer than guard_edge_us to the last edge counted"),
)}

#: role -> its log columns, in column order (docs/formats.md, "Log lines"): the one definition the
#: C print statements (:func:`log_print_c`) and every reader (:func:`parse_log_line`, the emulator) use.
LOG_ROLES = {
    Role.CONTROLLER: ("t_ms", "sample", "setpoint_crps", "speed_crps", "duty", "rtt_ms", "fb_crps", "fault",
                      "step_max_us", "overruns"),
    Role.PLANT: ("t_ms", "sample", "counts", "duty", "missed", "fault", "glitches", "step_max_us", "overruns"),
    Role.WIRED: ("t_ms", "sample", "setpoint_crps", "speed_crps", "duty", "fault", "glitches", "step_max_us",
                 "overruns"),
    Role.IDENT: ("t_ms", "sample", "duty", "counts"),
    Role.ECHO_MASTER: ("t_ms", "sent", "received", "rtt_ms"),
}


def log_spec(role: str) -> tuple:
    """The :class:`LogField` columns of ``role``; :class:`WncsError` for an unknown role."""
    return tuple(LOG_FIELD_DEFS[n] for n in log_fields(role))


def log_print_c(role: str, values: Mapping[str, str], port: str = "WNCS_LOG", indent: str = "  ") -> str:
    """The C statements that print one log line of ``role``, rendered from :data:`LOG_ROLES`.

    Parameters
    ----------
    role : str
    values : mapping
        Column name -> the C expression the sketch prints for it; exactly the role's columns.
    port : str
        The Arduino stream (``print``/``println``).
    indent : str
        Prefix of every line.

    Raises
    ------
    WncsError
        A column without an expression, or an expression for a column the role does not log.
    """
    names = log_fields(role)
    missing = [n for n in names if n not in values]
    extra = [n for n in values if n not in names]
    if missing or extra:
        raise WncsError(f"log line of role {role}: template gives {', '.join(extra) or 'no extra'} columns and misses "
                        f"{', '.join(missing) or 'nothing'}; the columns are {', '.join(names)}")
    out = []
    for i, n in enumerate(names):
        if i + 1 < len(names):
            out.append(f"{indent}{port}.print({values[n]}); {port}.print(',');")
        else:
            out.append(f"{indent}{port}.println({values[n]});")
    return "\n".join(out)


def log_store_c(role: str, values: Mapping[str, str], array: str = "v", indent: str = "  ") -> str:
    """C statements that store one log line of ``role`` as int32 values ``array[i]``, column order.

    For the deferred log of ``firmware/wncs_log.h`` (the sketch then calls
    ``wncs_log_line(&log, header, array, n)``); the columns and their check are those of
    :func:`log_print_c`.
    """
    names = log_fields(role)
    missing = [n for n in names if n not in values]
    extra = [n for n in values if n not in names]
    if missing or extra:
        raise WncsError(f"log line of role {role}: template gives {', '.join(extra) or 'no extra'} columns and misses "
                        f"{', '.join(missing) or 'nothing'}; the columns are {', '.join(names)}")
    out = [f"{indent}int32_t {array}[{len(names)}];"]
    out += [f"{indent}{array}[{i}] = (int32_t)({values[n]}); /* {n} */" for i, n in enumerate(names)]
    return "\n".join(out)


_HEADER_RE = re.compile(r"^#wncs-log v(\d+) role=([a-z][a-z0-9-]*) fields=([a-z0-9_,]+)$")
_INT_RE = re.compile(r"^-?[0-9]{1,10}$")


def log_fields(role: str) -> tuple:
    """Field names of ``role``; :class:`WncsError` for an unknown role."""
    try:
        return LOG_ROLES[role]
    except KeyError:
        raise WncsError(f"unknown log role {role!r}; choose one of {', '.join(LOG_ROLES)}") from None


def log_header(role: str) -> str:
    """The header line of ``role`` (no line end), e.g. ``#wncs-log v2 role=ident fields=t_ms,sample,duty,counts``."""
    return f"#wncs-log v{LOG_VERSION} role={role} fields={','.join(log_fields(role))}"


#: A node that cannot run says why in one line, ``#wncs-error <code>: <text>``, and sends no data lines.
LOG_ERROR_PREFIX = "#wncs-error "


def log_error_line(code: str, text: str) -> str:
    """A node's error line (no line end), e.g. ``#wncs-error init: ...``."""
    return f"{LOG_ERROR_PREFIX}{code}: {text}"


#: What a controller whose init refused its configuration logs (templates/roles/controller.cpp.j2): the
#: configuration and the build's compile-time constants disagree, a project partly regenerated.
CONTROLLER_INIT_FAILED = log_error_line(
    "init", "the controller's configuration (wncs_design.h) does not match the constants it was built with "
            "(wncs_consts.h); regenerate the project and build it again. It does not answer: the plant keeps "
            "the motor stopped")


def parse_log_error(line) -> str | None:
    """The ``<code>: <text>`` of a node's error line, else None."""
    if isinstance(line, (bytes, bytearray)):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError:
            return None
    line = line.strip()
    return line[len(LOG_ERROR_PREFIX):] if line.startswith(LOG_ERROR_PREFIX) else None


def parse_log_header(line) -> tuple[str, tuple] | None:
    """``(role, fields)`` if ``line`` is a header line of this version and a known role, else None."""
    if isinstance(line, (bytes, bytearray)):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError:
            return None
    mt = _HEADER_RE.match(line.strip())
    if not mt or int(mt.group(1)) != LOG_VERSION:
        return None
    role, fields = mt.group(2), tuple(mt.group(3).split(","))
    if LOG_ROLES.get(role) != fields:
        return None
    return role, fields


def _convert(name: str, v: int) -> tuple[str, float | int] | None:
    f = LOG_FIELD_DEFS[name]
    if v < 0 and not f.signed:
        return None
    return f.quantity, f.in_unit(v)


def parse_log_line(line, role: str | None = None, raw: bool = False) -> dict | None:
    """One data line in engineering units, or None for garbage.

    Parameters
    ----------
    line : str or bytes
        One line (line end optional).
    role : str, optional
        The stream's role (from its header line). Without it the role is
        inferred from the number of fields when that is unambiguous
        (only ``controller`` has 7); otherwise the line is not parsed (None).
    raw : bool
        Keep the integers of the line under their own names (``t_ms``, ...).

    Returns
    -------
    dict or None
        ``{"role": role, <name>: value}``: ``x_ms`` becomes ``x_s`` (s, float),
        ``x_crps`` becomes ``x_rps`` (float), the rest stay integers
        (``duty`` in board PWM counts, ``counts`` per sample).  None for a header
        line, a wrong number of fields, a non-integer, a negative value in a
        field other than ``_crps``, or a non-ASCII line.
    """
    if isinstance(line, (bytes, bytearray)):
        try:
            line = line.decode("ascii")
        except UnicodeDecodeError:
            return None
    parts = line.strip().split(",")
    if role is None:
        cands = [r for r, f in LOG_ROLES.items() if len(f) == len(parts)]
        if len(cands) != 1:
            return None
        role = cands[0]
    names = log_fields(role)
    if len(parts) != len(names) or not all(_INT_RE.match(p) for p in parts):
        return None
    out: dict = {"role": role}
    for n, p in zip(names, parts):
        v = int(p)
        kv = _convert(n, v)
        if kv is None:
            return None
        if raw:
            out[n] = v
        else:
            out[kv[0]] = kv[1]
    return out


class LogStream:
    """Line-by-line reader of a node's log output: follows header lines, counts garbage.

    Parameters
    ----------
    role : str, optional
        Expected role. If given, lines are parsed as this role from the start and
        a header of another role is counted in ``other_role`` (its lines too).
        If None, the first header line fixes the role; data lines before it
        are parsed only when their role is unambiguous.
    raw : bool
        Records keep the line's integers (see :func:`parse_log_line`).

    Attributes
    ----------
    role : str or None
    header_role : str or None
        Role named by the last header line seen.
    records, garbage, headers, other_role, errors : int
        Counts of parsed data lines, unparsable lines, header lines, lines of another role, and the
        node's error lines (:func:`log_error_line`).
    last_error : str or None
        The ``<code>: <text>`` of the last error line.
    """

    def __init__(self, role: str | None = None, raw: bool = False):
        if role is not None:
            log_fields(role)
        self.raw = raw
        self.role = role
        self._current = role
        self.header_role = None
        self.records = self.garbage = self.headers = self.other_role = self.errors = 0
        self.last_error = None

    def feed(self, line) -> dict | None:
        """Feed one line; the record (see :func:`parse_log_line`) or None."""
        err = parse_log_error(line)
        if err is not None:
            self.errors += 1
            self.last_error = err
            return None
        hdr = parse_log_header(line)
        if hdr is not None:
            self.headers += 1
            self._current = self.header_role = hdr[0]
            if self.role is None:
                self.role = hdr[0]
            return None
        if self._current is not None and self.role is not None and self._current != self.role:
            if parse_log_line(line, self._current) is not None:
                self.other_role += 1
            else:
                self.garbage += 1
            return None
        rec = parse_log_line(line, self.role, self.raw)
        if rec is None:
            self.garbage += 1
            return None
        if self.role is None:
            self.role = rec["role"]
        self.records += 1
        return rec

    def summary(self) -> str:
        """One line: role and counters."""
        return (f"role={self.role or '?'} records={self.records} garbage={self.garbage} "
                f"headers={self.headers} other_role={self.other_role}")
