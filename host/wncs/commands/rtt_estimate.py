"""``wncs rtt-estimate``: replay a send/recv trace through the RTT estimator (thesis 4.3, Table 4.1)."""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

from wncs.design.config import load_config
from wncs.errors import WncsError
from wncs.fileio import atomic_write_text, read_text
from wncs.design.rtt import EVENTS, estimate_trace
from wncs.registry import RTT_RING

__all__ = ["register", "run", "read_events"]

DESCRIPTION = (
    "Replay EVENTS.csv (columns t_ms,event,id[,hold_ms]; event = send|recv) through the delay "
    "estimator of thesis 4.2-4.3 and print CSV sample_ms,estimate_ms. Receives of ids never sent "
    "(or already received) are ignored with one warning line on stderr."
)

REQUIRED = ("t_ms", "event", "id")
OPTIONAL = ("hold_ms",)


def register(subparsers) -> None:
    p = subparsers.add_parser("rtt-estimate", help="delay estimate t_m from a send/recv trace", description=DESCRIPTION)
    p.add_argument("events", metavar="EVENTS.csv", help="trace with columns t_ms,event,id[,hold_ms]")
    p.add_argument("--ts", type=float, default=None, metavar="S", help="sampling period in s (default: the project's sampling.ts, 0.02)")
    p.add_argument("--max-estimate", type=float, default=None, metavar="S", help=f"bound of the estimate in s (default {RTT_RING} samples)")
    p.add_argument("-o", "--output", default=None, help="write the CSV here (atomically) instead of stdout")
    p.set_defaults(func=run)


def _number(text: str, what: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise WncsError(f"{where}: {what} {text!r} is not a number; fix the value") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise WncsError(f"{where}: {what} {text!r} is not finite; fix the value")
    return v


def read_events(path) -> list[tuple]:
    """Read and validate a trace CSV; every problem is one :class:`WncsError` line naming the row."""
    path = Path(path)
    text = read_text(path, "events file")
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        raise WncsError(f"{path} is empty; expected a header line t_ms,event,id")
    header = [h.strip() for h in header]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise WncsError(f"{path}: missing column(s) {', '.join(missing)}; the header must name t_ms,event,id[,hold_ms]")
    unknown = [c for c in header if c not in REQUIRED + OPTIONAL]
    if unknown:
        raise WncsError(f"{path}: unknown column(s) {', '.join(unknown)}; allowed: t_ms,event,id,hold_ms")
    col = {c: header.index(c) for c in header}
    events = []
    last = None
    for line, row in enumerate(reader, 2):
        if not row or all(not c.strip() for c in row):
            continue
        where = f"{path} line {line}"
        if len(row) != len(header):
            raise WncsError(f"{where}: {len(row)} fields, expected {len(header)} ({','.join(header)})")
        t = _number(row[col["t_ms"]].strip(), "t_ms", where)
        if t < 0:
            raise WncsError(f"{where}: t_ms {t:g} is negative; times start at 0")
        if last is not None and t < last:
            raise WncsError(f"{where}: time goes backwards ({t:g} ms after {last:g} ms); sort the events by time")
        last = t
        ev = row[col["event"]].strip().lower()
        if ev not in EVENTS:
            raise WncsError(f"{where}: unknown event {row[col['event']].strip()!r}; use send or recv")
        id_text = row[col["id"]].strip()
        try:
            mid = int(id_text)
        except ValueError:
            raise WncsError(f"{where}: id {id_text!r} is not an integer; fix the value") from None
        hold = 0.0
        if "hold_ms" in col and row[col["hold_ms"]].strip():
            hold = _number(row[col["hold_ms"]].strip(), "hold_ms", where)
            if hold < 0:
                raise WncsError(f"{where}: hold_ms {hold:g} is negative; give the time the peer held the message")
        events.append((t, ev, mid, hold))
    return events


def run(args) -> int:
    ts = args.ts
    if ts is None:
        ts = load_config()["sampling"]["ts"]
    if not ts > 0 or ts == float("inf"):
        raise WncsError(f"--ts must be a finite number > 0 s (got {args.ts!r})")
    if args.max_estimate is not None and not 0 <= args.max_estimate < float("inf"):
        raise WncsError(f"--max-estimate must be a finite number >= 0 s (got {args.max_estimate!r})")
    events = read_events(args.events)
    warnings = []
    rows = estimate_trace(events, ts, args.max_estimate, warn=warnings.append)
    for w in warnings:
        print(f"wncs: warning: {w}", file=sys.stderr)
    text = "sample_ms,estimate_ms\n" + "".join(f"{s:.10g},{e:.10g}\n" for s, e in rows)
    if args.output:
        atomic_write_text(args.output, text)
    else:
        sys.stdout.write(text)
    return 0
