"""``wncs hc05``: configure an HC-05 Bluetooth module through the ``hc05-at`` passthrough sketch.

``wncs hc05 --port P configure --role master --name WNCS-C --pin 7391 --bind ADDR``
issues the commands of thesis table 3.3 and verifies them;
``wncs hc05 --port P at "AT+VERSION?"`` sends one command and prints the answer, and ``OK`` only
if the module sent it (without it: a warning on stderr, and exit 1 unless the command is a query).
"""

from __future__ import annotations

import argparse
import sys

from wncs.errors import WncsError

__all__ = ["register", "run", "DESCRIPTION"]

DESCRIPTION = (
    "Talk to an HC-05 in AT mode (hold its button while powering it, thesis 3.9.2) through an Arduino "
    "running the hc05-at passthrough sketch at 38400 baud."
)


def _positive(v: str) -> float:
    try:
        x = float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0 (got {v!r})") from None
    if not x > 0 or x != x or x == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0 (got {v!r})")
    return x


def _int(v: str) -> int:
    try:
        return int(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer (got {v!r})") from None


def register(subparsers) -> None:
    """Add ``hc05`` with its actions ``configure`` and ``at``."""
    p = subparsers.add_parser("hc05", help="configure an HC-05 module (AT commands, thesis table 3.3)",
                              description=DESCRIPTION)
    p.add_argument("--port", required=True, help="serial port of the Arduino running hc05-at (e.g. /dev/ttyACM0)")
    p.add_argument("--baud", type=_int, default=38400, help="baud rate of the passthrough sketch (default 38400)")
    p.add_argument("--timeout", type=_positive, default=1.0, help="seconds to wait for each answer (default 1)")
    sub = p.add_subparsers(dest="hc05_action", metavar="ACTION", required=True)
    c = sub.add_parser("configure", help="set name, role, pin, UART, connection mode and bound address, then verify",
                       description="Issue AT, AT+NAME=, AT+ROLE=, AT+PSWD=, AT+UART=<baud>,0,0, AT+CMODE=, AT+BIND= "
                                   "(thesis table 3.3) and read each setting back.")
    c.add_argument("--role", required=True, choices=["master", "slave"],
                   help="master = controller node, slave = plant node (one of each, thesis 3.9.3)")
    c.add_argument("--name", required=True, help="Bluetooth name, e.g. WNCS-C")
    c.add_argument("--pin", required=True,
                   help="pairing PIN, the same on both modules: 4..16 letters or digits of your own (e.g. 7391); "
                        "the factory 1234 and 0000 are refused")
    c.add_argument("--insecure-pin", dest="insecure_pin", action="store_true",
                   help="accept a factory or shorter PIN (a bench set-up: anyone in range can pair)")
    rate = c.add_mutually_exclusive_group()
    rate.add_argument("--uart-baud", dest="uart_baud", type=_int,
                      help="baud rate of the link in data mode (default: the default design's, 57600)")
    rate.add_argument("--project", metavar="DIR",
                      help="take the link's baud rate from this generated project (its wncs-project.json): "
                           "the module then runs at the rate the node's UART was generated for")
    c.add_argument("--cmode", type=_int, choices=[0, 1],
                   help="master: 0 = connect to --bind only (the default); 1 (any slave) is refused")
    c.add_argument("--bind", metavar="ADDR",
                   help="master, required: the slave's address as its AT+ADDR? prints it (98d3:31:fb1234) "
                        "or 98:D3:31:FB:12:34")
    c.set_defaults(func=run)
    a = sub.add_parser("at", help="send one AT command and print the answer")
    a.add_argument("command", help='e.g. "AT+VERSION?"')
    a.set_defaults(func=run)
    p.set_defaults(func=run)


def _link_baud(args) -> int | None:
    """--uart-baud, or the link rate of --project's manifest, or None (the default design's)."""
    if args.project is None:
        return args.uart_baud
    from wncs.firmware.manifest import load_manifest

    man = load_manifest(args.project)
    if not man.get("link"):
        raise WncsError(f"{args.project}: this project has no HC-05 link (its role is {man.get('role')}); "
                        "pass the plant's or the controller's project")
    return int(man["link"]["baud"])


def run(args) -> int:
    """Run ``wncs hc05``; 0 on success (errors raise :class:`~wncs.errors.WncsError`)."""
    from wncs.tools.serialtools import Hc05  # deferred: pyserial and the tools, 15-65 ms on `wncs --help` (measured)

    baud = _link_baud(args) if args.hc05_action == "configure" else None  # a bad project before the port
    with Hc05(args.port, baud=args.baud, timeout=args.timeout) as hc:
        if args.hc05_action == "at":
            hc.ping()
            ans = hc.at_answer(args.command)
            for line in ans.lines:
                print(line)
            if ans.ok:
                print("OK")  # only when the module sent it
                return 0
            query = args.command.strip().endswith("?")
            print(f"wncs: warning: no OK from the module within {args.timeout:g} s after its answer"
                  + (" (some modules answer queries without one, thesis table 3.3)" if query
                     else "; the command is not confirmed"), file=sys.stderr)
            return 0 if query else 1  # a query's answer is its value; an unconfirmed setting is a failure
        got = hc.configure(role=args.role, name=args.name, pin=args.pin, baud=baud,
                           cmode=args.cmode, bind=args.bind, insecure_pin=args.insecure_pin)
    for k in ("role", "name", "pin", "uart", "cmode", "bind"):
        if k in got:
            print(f"{k}: {got[k]} (verified)")
    if got.get("address"):
        print(f"address: {got['address']}" + ("  (use it as --bind when configuring the master)"
                                              if args.role == "slave" else ""))
    return 0
