"""``wncs monitor``, ``wncs log`` and ``wncs capture``: read a node's log lines over USB serial.

* ``monitor`` prints each line in engineering units (s, rps, PWM counts);
* ``log`` records the lines to a CSV (raw integers, one column per field),
  appended as they come, flushed every ``--flush-every`` s and rotated at
  ``--rotate-mb`` MiB, in constant memory;
* ``capture`` records an ``ident`` stream to ``time_ms,pwm,rps`` for ``wncs identify``.

Garbage and partial lines are counted and skipped; the counts go to stderr.

``--project DIR`` (a folder written by ``gen-firmware``) takes the baud rate,
the role and, for ``capture``, the encoder slots, ``Ts`` and PWM full scale
from its manifest ``wncs-project.json`` (:mod:`wncs.firmware.manifest`); an
explicit flag that disagrees with the manifest is an error.
"""

from __future__ import annotations

import argparse
import sys

from wncs.commands import positive_int
from wncs.errors import WncsError
from wncs.firmware.manifest import PROJECT_FILE, load_manifest
from wncs.firmware.logformat import LOG_ROLES
from wncs.registry import MODEL_FULL_SCALE, Role, names

__all__ = ["register", "run_monitor", "run_log", "run_capture", "from_project"]

#: Defaults of the flags a manifest can supply.
_DEFAULTS = {"baud": 115200, "role": None, "slots": 20, "ts": 0.02, "duty_max": MODEL_FULL_SCALE}


def _number(lo_open: float, what: str, allow_zero: bool = False):
    def conv(v: str) -> float:
        try:
            x = float(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what} (got {v!r})") from None
        if x != x or x == float("inf") or x < lo_open or (x == lo_open and not allow_zero):
            raise argparse.ArgumentTypeError(f"must be {what} (got {v!r})")
        return x

    return conv


def _count0(v: str) -> int:
    try:
        x = int(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {v!r})") from None
    if x < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {v!r})")
    return x


def _common(p, role=True) -> None:
    p.add_argument("--port", required=True, help="serial port of the node (e.g. /dev/ttyACM0) or a pyserial URL")
    p.add_argument("--project", metavar="DIR",
                   help=f"the node's gen-firmware project: baud, role (and for capture slots, Ts, PWM full scale) "
                        f"from its {PROJECT_FILE}")
    p.add_argument("--baud", type=positive_int, help="USB serial baud rate (default: the project's log baud, else 115200)")
    p.add_argument("--duration", type=_number(0.0, "a number of seconds > 0"),
                   help="seconds to read (default: until Ctrl-C)")
    if role:
        p.add_argument("--role", choices=sorted(names(LOG_ROLES)),
                       help="expected node role (default: from the node's #wncs-log header line)")


def register(subparsers) -> None:
    """Add ``monitor``, ``log`` and ``capture``."""
    m = subparsers.add_parser("monitor", help="print a node's log lines in engineering units",
                              description="Decode the #wncs-log lines a node prints on USB serial and show them "
                                          "in s, rps and PWM counts.")
    _common(m)
    m.set_defaults(func=run_monitor)

    lg = subparsers.add_parser("log", help="record a node's log lines to CSV",
                               description="Record a node's log lines to a CSV (the line's integers, one column "
                                           "per field), appended as they come, flushed to disk every --flush-every "
                                           "s and rotated at --rotate-mb MiB (run.csv -> run.1.csv -> run.2.csv).")
    _common(lg)
    lg.add_argument("-o", "--output", required=True, metavar="run.csv", help="CSV to write")
    lg.add_argument("--flush-every", dest="flush_every", type=_number(0.0, "a number of seconds >= 0", True),
                    default=1.0, help="flush the CSV to disk every S seconds (0: only at the end; default 1)")
    lg.add_argument("--rotate-mb", dest="rotate_mb", type=_number(0.0, "a size in MiB >= 0", True),
                    default=64.0, help="start a new file when the CSV reaches this many MiB (0: never; default 64)")
    lg.add_argument("--keep", type=_count0, default=0,
                    help="rotated files to keep, the oldest deleted beyond it (default 0: keep them all)")
    lg.set_defaults(func=run_log)

    c = subparsers.add_parser("capture", help="record an ident run to time_ms,pwm,rps for `wncs identify`",
                              description="Record the stream of the ident sketch (t_ms,sample,duty,counts) to a "
                                          "CSV time_ms,pwm,rps with rps = counts / slots / ts.")
    _common(c, role=False)
    c.add_argument("-o", "--output", required=True, metavar="ident.csv", help="CSV to write")
    c.add_argument("--slots", type=positive_int, help="encoder slots per revolution (default: the project's, else 20)")
    c.add_argument("--ts", type=_number(0.0, "a sampling period in seconds > 0"),
                   help="sampling period in s (default: the project's, else 0.02)")
    c.add_argument("--duty-max", dest="duty_max", type=positive_int,
                   help=f"board PWM full scale; duty is rescaled to 0..{MODEL_FULL_SCALE} "
                        f"(default: the project's, else {MODEL_FULL_SCALE})")
    c.set_defaults(func=run_capture)


def from_project(args, keys) -> None:
    """Fill ``keys`` of ``args`` from ``--project``'s manifest, else the defaults (in place).

    Raises
    ------
    WncsError
        The project logs nothing, or an explicit flag disagrees with its manifest.
    """
    if getattr(args, "project", None) is None:
        for k in keys:
            if getattr(args, k, None) is None:
                setattr(args, k, _DEFAULTS[k])
        return
    man = load_manifest(args.project)
    log = man["log"]
    if log is None:
        raise WncsError(f"the project {args.project} (role {man['role']} on {man['board']['name']}) writes no log "
                        f"lines; give the project of a node that logs ({', '.join(LOG_ROLES)})")
    have = {"baud": int(log["baud"]), "role": log["role"], "slots": int(man["sensor"]["slots"]),
            "ts": float(man["ts_s"]), "duty_max": int(man["board"]["pwm_max"])}
    for k in keys:
        v = getattr(args, k, None)
        if v is not None and v != have[k]:
            flag = "--" + k.replace("_", "-")
            raise WncsError(f"{flag} {v} disagrees with {args.project}/{PROJECT_FILE} ({k} = {have[k]}); "
                            f"drop {flag} or regenerate the project")
        setattr(args, k, have[k])


def run_monitor(args) -> int:
    """``wncs monitor``."""
    from wncs.tools.serialtools import monitor  # deferred: pyserial and the tools, 15-65 ms on `wncs --help` (measured)

    from_project(args, ("baud", "role"))
    res = monitor(args.port, args.baud, args.duration, args.role)
    print(f"monitor: {res.summary()}", file=sys.stderr)
    return 0


def run_log(args) -> int:
    """``wncs log``."""
    from wncs.tools.serialtools import log_csv  # deferred: see run_monitor

    from_project(args, ("baud", "role"))
    res = log_csv(args.port, args.output, args.baud, args.duration, args.role, args.flush_every,
                  args.rotate_mb, args.keep)
    print(f"log: wrote {res.stream.records} rows to {args.output}; {res.summary()}", file=sys.stderr)
    return 0


def run_capture(args) -> int:
    """``wncs capture``."""
    from wncs.tools.serialtools import capture  # deferred: see run_monitor

    from_project(args, ("baud", "slots", "ts", "duty_max"))
    if getattr(args, "project", None) is not None and load_manifest(args.project)["role"] != Role.IDENT:
        raise WncsError(f"capture records the ident sketch's stream; {args.project} is not an ident project "
                        f"(generate one with gen-firmware --role {Role.IDENT})")
    res, info = capture(args.port, args.output, args.baud, args.duration, args.slots, args.ts, args.duty_max)
    print(f"capture: wrote {info['rows']} rows to {args.output} (missing samples {info['missing_samples']}); "
          f"{res.summary()}", file=sys.stderr)
    return 0
