"""Identification data: a logged experiment read into :class:`Data` (thesis 2.4.5).

:func:`load_csv` reads a CSV of time, PWM duty and encoder speed (``wncs capture`` writes one; any CSV
with recognisable column names does): it detects the separator (comma, semicolon, tab) and decimal
commas, the time unit (ms or s) and the output unit (from ``output_units`` or, as a stated fallback,
the column name), checks that the sampling is even, and records every unit, so that the model comes
out in engineering units. :func:`make_data` wraps arrays. The fitting is :mod:`wncs.design.ident`.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wncs.design.units import per_rps
from wncs.errors import WncsError
from wncs.fileio import read_text

__all__ = ["Data", "load_csv", "make_data", "ident_header", "MIN_SAMPLES", "UNEVEN_TOLERANCE", "PAIRINGS",
           "DEFAULT_PAIRING", "IDENT_HEADER"]

#: Fewest samples accepted by :func:`load_csv`.
MIN_SAMPLES = 20
#: A time step differing from the median step by more than this fraction is "uneven".
UNEVEN_TOLERANCE = 0.10

# ---------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------

_TIME_NAMES = ("time_ms", "t_ms", "time_s", "t_s", "timestamp_ms", "millis", "ms", "time", "t", "timestamp")
_INPUT_NAMES = ("pwm", "duty", "u", "input", "pwm_duty", "duty_pwm", "volts", "voltage", "v")
_OUTPUT_NAMES = ("rps", "rpm", "rad_s", "counts", "speed", "speed_rps", "speed_rpm", "speed_crps", "speed_rad_s",
                 "omega", "omega_rad_s", "y", "output")
#: What a speed column's name says of its unit, tried in this order (the whole name or its ``_``
#: suffix): (unit, scale to that unit). ``counts`` is encoder counts per sample (``--slots`` converts).
_OUTPUT_SCALE = (("crps", ("rps", 0.01)), ("rad_s", ("rad/s", 1.0)), ("rad/s", ("rad/s", 1.0)), ("rpm", ("rpm", 1.0)),
                 ("rps", ("rps", 1.0)), ("counts", ("counts", 1.0)))

#: How a row pairs its duty with its speed (the ``pairing=`` of a ``#wncs-ident`` header line):
#: ``same-tick``: the duty applied during a tick and the encoder counts of that tick (the identification
#: sketch, ``wncs capture``); ``next-tick``: the speed over the period that ended at the row's time stamp,
#: then the row's duty applied from it on (the thesis logger, 2.4.5; ``wncs identify --simulate-thesis``).
PAIRINGS = ("same-tick", "next-tick")
#: A file that does not say its pairing is read as this (and warned about)
DEFAULT_PAIRING = "next-tick"
#: The identification CSV's own header line (docs/formats.md)
IDENT_HEADER = "#wncs-ident"


@dataclass
class Data:
    """One logged experiment, uniformly sampled.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times in s (as logged, converted from ms if needed).
    u : numpy.ndarray
        Plant input (PWM counts, or volts if the column says so).
    y : numpy.ndarray
        Measured speed (rps or rpm, see ``units``).
    ts : float
        Sampling period, the median time step (s).
    names : dict
        Column used for ``"time"``, ``"input"``, ``"output"``.
    units : dict
        ``{"input": "pwm"|"volts", "output": "rps"|"rpm", "time": "s"}``.
    time_unit_detected : str
        ``"ms"`` or ``"s"``: the unit of the time column in the file.
    source : str
        File name (or a description for in-memory data).
    time_unit_reason : str
        How the time unit was decided (column-name suffix or median step).
    output_unit_reason : str
        How the speed unit was decided (``--output-units``, the column name, or assumed).
    pairing : str
        How the file paired each duty with a speed (:data:`PAIRINGS`). The arrays are aligned to
        ``next-tick`` (each speed the mean over the period before its sample, driven by the previous
        row's duty), what :func:`wncs.design.ident.tfest` models: a ``same-tick`` file loses its first row.
    pairing_reason : str
        How the pairing was decided (the file's header line, ``--pairing``, or assumed).
    warnings : list of str
        What the caller should print: a file that does not say its pairing.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    ts: float
    names: dict = field(default_factory=dict)
    units: dict = field(default_factory=lambda: {"input": "pwm", "output": "rps", "time": "s"})
    time_unit_detected: str = "s"
    source: str = "<array>"
    time_unit_reason: str = "given in s"
    output_unit_reason: str = "given"
    pairing: str = DEFAULT_PAIRING
    pairing_reason: str = "given"
    warnings: list = field(default_factory=list)

    def __len__(self):
        return int(self.y.size)


def make_data(t, u, y, output_unit="rps", input_unit="pwm", source="<array>"):
    """Build :class:`Data` from arrays (time in s), with the checks of :func:`load_csv`."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (t.ndim == u.ndim == y.ndim == 1 and t.size == u.size == y.size):
        raise WncsError(f"{source}: t, u and y must be 1-D arrays of the same length")
    for name, a in (("time", t), ("input", u), ("output", y)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise WncsError(f"{source}: {name} sample {bad[0]} is not a finite number")
    ts = _check_time(t, source, lambda i: f"sample {i}", "s")
    return Data(t, u, y, ts, {"time": "t", "input": "u", "output": "y"},
                {"input": input_unit, "output": output_unit, "time": "s"}, "s", source, "given in s")


def _check_time(t, where, row_name, unit):
    if t.size < MIN_SAMPLES:
        raise WncsError(f"{where}: only {t.size} samples; identification needs at least {MIN_SAMPLES} "
                        "(record a longer experiment)")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        i = bad[0] + 1
        raise WncsError(f"{where}: time stamps are not increasing at {row_name(i)} "
                        f"({t[i]:g} {unit} after {t[i - 1]:g} {unit}); sort the rows or remove duplicates")
    med = float(np.median(d))
    bad = np.flatnonzero(np.abs(d - med) > UNEVEN_TOLERANCE * med)
    if bad.size:
        i = bad[0] + 1
        raise WncsError(f"{where}: uneven sampling at {row_name(i)}: step {d[i - 1]:g} {unit} vs median "
                        f"{med:g} {unit} (more than {UNEVEN_TOLERANCE:.0%} off); cut out the gap or resample")
    return med


def _pick(header, lower, explicit, candidates, contains, what, flag, where):
    avail = ", ".join(header)
    if explicit is not None:
        if explicit in header:
            return header.index(explicit)
        if explicit.strip().lower() in lower:
            return lower.index(explicit.strip().lower())
        raise WncsError(f"{where}: no {what} column {explicit!r}; available columns: {avail}")
    for c in candidates:
        if c in lower:
            return lower.index(c)
    for i, name in enumerate(lower):
        if any(s in name for s in contains):
            return i
    raise WncsError(f"{where}: cannot find the {what} column; available columns: {avail} "
                    f"(name it with {flag})")


#: A number written with a decimal comma (in a semicolon- or tab-separated file).
_DECIMAL_COMMA = re.compile(r"^([-+]?\d*),(\d+(?:[eE][-+]?\d+)?)$")


def _delimiter(text: str) -> str:
    """The column separator of a CSV text: ``,``, ``;`` or tab (:class:`csv.Sniffer` on its first rows).

    Comment (``#``) and blank lines are skipped; a file the sniffer cannot
    decide (e.g. a single column) is read as comma-separated.
    """
    sample = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")][:20]
    if not sample:
        return ","
    try:
        return csv.Sniffer().sniff("\n".join(sample), delimiters=",;\t").delimiter
    except csv.Error:
        return ","


def load_csv(path, time_col=None, input_col=None, output_col=None, output_units=None, slots=None, pairing=None) -> Data:
    """Read an experiment from a CSV file (header row; ``#`` lines are comments).

    Columns are found by name (case-insensitive): time ``time_ms, t_ms,
    time_s, t_s, time, t, ...``; input ``pwm, duty, u, input, ...``; output
    ``rps, rpm, speed, y, output, ...`` (or names containing pwm/duty,
    rps/rpm/speed). ``time_col``, ``input_col``, ``output_col`` override.
    A ``#wncs-log vN ... fields=...`` header (docs/formats.md) is accepted
    as the header row; a ``_crps`` (centi-rps) output is converted to rps.
    The separator (comma, semicolon or tab) is detected with
    :class:`csv.Sniffer`; in a semicolon or tab file a decimal comma
    (``38,095``) is read as a decimal point, as a spreadsheet writes it.

    The time unit comes from the time column's suffix (``_ms`` / ``_s``);
    without one it is detected: a median step > 1 means milliseconds. The
    decision is recorded in ``time_unit_detected`` and ``time_unit_reason``.
    The output unit comes from the column's name (``..._rps``, ``..._rpm``, ``..._rad_s``, ``..._crps``
    or ``counts``) or from ``output_units`` (``rps``, ``rpm`` or ``rad/s``); a name and a flag that
    disagree are an error, and a name that says nothing is rps (``output_unit_reason`` says which).
    A ``counts`` column is encoder counts per sample, converted to rps with ``slots`` (slots per
    revolution: the argument or the header line's ``slots=``): ``counts / slots / ts``.

    A ``#wncs-ident v1 pairing=same-tick|next-tick [slots=N]`` line (:func:`ident_header`) says how the
    rows pair duty and speed (:data:`PAIRINGS`); so does ``pairing`` (they must agree), and the
    identification sketch's own log (``#wncs-log ... role=ident``) is same-tick. A file that says
    nothing is read as next-tick, with a warning in ``warnings``. The arrays are aligned to next-tick.

    Raises
    ------
    WncsError
        Missing file; missing or unknown column (lists the available ones);
        a non-numeric or NaN value (with its line number); time stamps that
        do not increase or are uneven (a step more than 10 % off the median,
        with its line number); fewer than 20 samples; a unit, a slot count or a pairing that two
        sources give differently; a counts column without a slot count.
    """
    path = Path(path)
    where = str(path)
    text = read_text(path, "data file")  # missing, a folder, binary, oversized: one line each

    delim = _delimiter(text)
    header = None
    said = {}   # what the file's header lines say: key -> (value, where it says so)
    rows = []  # (line number, fields)
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if header is None and s.startswith("#wncs-log") and "fields=" in s:
                header = [f.strip() for f in s.split("fields=", 1)[1].split()[0].split(",")]
                if "role=ident" in s.split():
                    said.setdefault("pairing", ("same-tick", f"line {lineno}: the identification sketch's log"))
            elif s.split()[0] == IDENT_HEADER:
                _ident_line(s, lineno, where, said)
            continue
        fields = next(csv.reader(io.StringIO(s), delimiter=delim))
        if delim != ",":
            # a semicolon/tab CSV is what a spreadsheet with decimal commas writes: 38,095 is 38.095
            fields = [_DECIMAL_COMMA.sub(r"\1.\2", f.strip()) for f in fields]
        if header is None:
            header = [f.strip() for f in fields]
        else:
            rows.append((lineno, fields))
    if header is None:
        raise WncsError(f"{where}: the file is empty; expected a header row such as time_ms,pwm,rps")
    if len(header) < 3 and time_col is None and input_col is None and output_col is None:
        raise WncsError(f"{where}: the header {','.join(header)!r} has {len(header)} column(s), but time, input and "
                        "output are needed; separate the columns with commas, semicolons or tabs "
                        "(e.g. time_ms,pwm,rps)")
    lower = [h.lower() for h in header]
    ti = _pick(header, lower, time_col, _TIME_NAMES, ("time",), "time", "--time-col", where)
    ui = _pick(header, lower, input_col, _INPUT_NAMES, ("pwm", "duty"), "input", "--input-col", where)
    yi = _pick(header, lower, output_col, _OUTPUT_NAMES, ("rps", "rpm", "speed"), "output", "--output-col", where)
    if len({ti, ui, yi}) < 3:
        raise WncsError(f"{where}: the time, input and output columns must differ "
                        f"(got {header[ti]!r}, {header[ui]!r}, {header[yi]!r}); name them with "
                        "--time-col/--input-col/--output-col")
    cols = (ti, ui, yi)
    vals = np.empty((len(rows), 3))
    for r, (lineno, fields) in enumerate(rows):
        if len(fields) != len(header):
            raise WncsError(f"{where}: line {lineno} has {len(fields)} fields but the header has "
                            f"{len(header)}; fix or delete that row")
        for j, c in enumerate(cols):
            cell = fields[c].strip()
            try:
                v = float(cell)
            except ValueError:
                raise WncsError(f"{where}: line {lineno}, column {header[c]!r}: {cell!r} is not a number; "
                                "fix or delete that row") from None
            if not math.isfinite(v):
                raise WncsError(f"{where}: line {lineno}, column {header[c]!r} is {cell!r} (not a finite "
                                "number); fix or delete that row")
            vals[r, j] = v
    linenos = [ln for ln, _ in rows]
    tname = lower[ti]
    t_raw = vals[:, 0]
    if tname.endswith("_ms") or tname in ("ms", "millis"):
        unit, reason = "ms", f"from the column name {header[ti]!r}"
    elif tname.endswith("_s"):
        unit, reason = "s", f"from the column name {header[ti]!r}"
    else:
        med = float(np.median(np.diff(t_raw))) if t_raw.size > 1 else 0.0
        unit = "ms" if med > 1 else "s"
        reason = f"detected: median step {med:g} {'> 1, so ms' if unit == 'ms' else '<= 1, so s'}"
    _check_time(t_raw, where, lambda i: f"line {linenos[i]}", unit)
    k = 1000.0 if unit == "ms" else 1.0
    t = t_raw / k
    ts = float(np.median(np.diff(t_raw))) / k
    yname = lower[yi]
    name_unit, scale = None, 1.0
    for key, (un, sc) in _OUTPUT_SCALE:  # crps before rps
        if key in yname:
            name_unit, scale = un, sc
            break
    if output_units is not None:
        per_rps(output_units, "--output-units")
        if name_unit is not None and name_unit != output_units:
            raise WncsError(f"{where}: --output-units {output_units} contradicts the output column {header[yi]!r}, "
                            f"which is in {name_unit}; drop --output-units or rename the column")
        out_unit, out_reason = output_units, "given (--output-units)"
    elif name_unit is not None:
        out_unit = name_unit
        out_reason = f"from the column name {header[yi]!r}"
    else:
        out_unit = "rps"
        out_reason = f"assumed: the column name {header[yi]!r} names no unit; give --output-units if it is not rps"
    y = vals[:, 2] * scale
    n_slots = _agree("slots", slots, "--slots", said, where)
    if out_unit == "counts":
        if n_slots is None:
            raise WncsError(f"{where}: the output column {header[yi]!r} is encoder counts per sample: give --slots N "
                            "(the encoder disc's slots per revolution) to convert them to speed")
        y = y / (n_slots * ts)
        out_unit = "rps"
        out_reason = f"encoder counts of the column {header[yi]!r} / {n_slots} slots / {ts * 1000:g} ms"
    elif n_slots is not None and slots is not None:
        raise WncsError(f"{where}: --slots {slots}: the output column {header[yi]!r} is a speed ({out_unit}), not "
                        "encoder counts; drop --slots")
    pair = _agree("pairing", pairing, "--pairing", said, where)
    warnings = []
    if pair is None:
        pair, pair_reason = DEFAULT_PAIRING, "assumed"
        warnings.append(f"{where}: no {IDENT_HEADER} line says how its rows pair duty and speed: read as "
                        f"{DEFAULT_PAIRING} (each speed measured before its row's duty was applied, the thesis "
                        f"logger); a `wncs capture` file is same-tick: add '{ident_header('same-tick')}' or give "
                        "--pairing")
    else:
        pair_reason = "given (--pairing)" if pairing is not None else said["pairing"][1]
    u = vals[:, 1].copy()
    if pair == "same-tick":   # row k: duty and counts of tick k; the counts of tick k-1 go with duty k
        if t.size < MIN_SAMPLES + 1:
            raise WncsError(f"{where}: only {t.size} samples; identification needs at least {MIN_SAMPLES + 1} of a "
                            "same-tick file (record a longer experiment)")
        t, u, y = t[:-1], u[1:], y[:-1]
    uname = lower[ui]
    in_unit = "volts" if ("volt" in uname or uname == "v") else "pwm"
    return Data(t, u, y, ts,
                {"time": header[ti], "input": header[ui], "output": header[yi]},
                {"input": in_unit, "output": out_unit, "time": "s"}, unit, path.name, reason, out_reason,
                pair, pair_reason, warnings)


def ident_header(pairing, slots=None):
    """The identification CSV's header line (before its column row): ``#wncs-ident v1 pairing=... [slots=N]``."""
    if pairing not in PAIRINGS:
        raise WncsError(f"pairing must be one of {', '.join(PAIRINGS)} (got {pairing!r})")
    return f"{IDENT_HEADER} v1 pairing={pairing}" + (f" slots={int(slots)}" if slots is not None else "")


def _ident_line(s, lineno, where, said):
    """Read a ``#wncs-ident`` line's keys into ``said`` (version v1; pairing, slots; other keys are left to
    later versions)."""
    words = s.split()
    if len(words) < 2 or words[1] != "v1":
        raise WncsError(f"{where}: line {lineno}: {IDENT_HEADER} of version {words[1] if len(words) > 1 else '(missing)'}; "
                        "this wncs reads v1 (update wncs, or write the line as in docs/formats.md)")
    for w in words[2:]:
        key, eq, val = w.partition("=")
        if not eq:
            continue
        if key == "pairing":
            if val not in PAIRINGS:
                raise WncsError(f"{where}: line {lineno}: pairing={val} is not one of {', '.join(PAIRINGS)}")
            said["pairing"] = (val, f"line {lineno} ({IDENT_HEADER})")
        elif key == "slots":
            if not val.isdigit() or int(val) < 1:
                raise WncsError(f"{where}: line {lineno}: slots={val} is not a whole number of slots >= 1")
            said["slots"] = (int(val), f"line {lineno} ({IDENT_HEADER})")


def _agree(key, given, flag, said, where):
    """The value of ``key`` from the flag or the file's header (None if neither says); the two must agree."""
    if key in said and given is not None and said[key][0] != given:
        raise WncsError(f"{where}: {flag} {given} contradicts {said[key][1]}, which says {key}={said[key][0]}; "
                        f"drop {flag} or fix the file")
    if given is not None:
        return given
    return said[key][0] if key in said else None
