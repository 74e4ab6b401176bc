"""``wncs-project.json``: what a generated project is, for the tools that use it.

``gen-firmware`` writes this manifest into every project beside the sources
(docs/formats.md, "wncs-project.json"). It states the facts the C headers
encode for the compiler -- board, word size, PWM full scale, sampling period,
baud rates -- and the ones no header holds: the role and controller variant,
the log columns with their units and scales, the design's hash, the wncs
version and the command that regenerates the project. The emulator
(:mod:`wncs.sim.nodebuild`) and the serial tools (``wncs monitor --project``)
read it instead of parsing headers or asking the user again.

The manifest is rendered from the same values the headers are rendered from
(:func:`wncs.firmware.project.render_project`), so the two cannot disagree;
``tests/firmware/test_manifest.py`` checks it on every golden project. Its ``design_abi`` is the
emulator's view of the design ABI (:mod:`wncs.abi`): the version the project was generated for,
its groups, every scalar value and each array's length. :func:`load_manifest` refuses a project
of another ABI version with one line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from wncs import __version__
from wncs.abi import ABI_VERSION
from wncs.errors import WncsError
from wncs.firmware import logformat
from wncs.registry import LinkAuth

__all__ = ["PROJECT_FILE", "FORMAT", "FORMAT_VERSION", "build_manifest", "render_manifest", "load_manifest",
           "log_spec_of"]

#: File name of the manifest in a generated project.
PROJECT_FILE = "wncs-project.json"
#: ``format`` of the manifest.
FORMAT = "wncs-project"
#: ``format_version``: bumped when a key changes meaning or disappears.
FORMAT_VERSION = 2

#: Keys every manifest has (``load_manifest`` checks them).
_REQUIRED = ("format", "format_version", "wncs_version", "design_sha256", "regenerate", "board", "role",
             "controller", "delay_model", "ts_ms", "ts_s", "sensor", "link", "log", "design_abi")
_BOARD_KEYS = ("name", "mcu", "f_cpu", "word_bits", "pwm_bits", "pwm_max")


def build_manifest(*, prov, board, res, fx, link_port: str | None, link_baud: int | None, log_port: str | None,
                   log_baud: int | None, monitor_baud: int, proto=None, key: bytes | None = None) -> dict:
    """The manifest of one project as a dict (see docs/formats.md).

    Parameters
    ----------
    prov : wncs.firmware.provenance.Provenance
        The banner line (the manifest's first key, ``generated``: JSON has no comments), the design's
        digest and source, the regenerate command.
    board : wncs.firmware.boards.Board
    res : wncs.firmware.request.Resolved
        Role and controller variant.
    fx : wncs.firmware.fixeddesign.FixedDesign
        The design ABI's values: ``design_abi`` (the emulator's view) and the sampling period.
    link_port, link_baud : str or None
        The HC-05 link's UART and baud rate; None for roles without a link.
    log_port, log_baud : str or None
        The log stream's port (``soft``: SoftwareSerial TX) and baud rate; None
        for roles that write no log lines.
    monitor_baud : int
        The USB serial rate of ``platformio.ini``'s monitor.
    proto : wncs.firmware.protocol.Protocol, optional
        The link's protocol (its version and tag: ``link.protocol``, ``link.auth``).
    key : bytes, optional
        The pair's key the project was built with: only its public id goes in (``link.key_id``).
    """
    from wncs.firmware.linkauth import key_id
    from wncs.firmware.protocol import PROTOCOL

    proto = proto or PROTOCOL
    b = board["board"]
    role = res.role
    v = fx.values
    log = None
    if log_port is not None and role in logformat.LOG_ROLES:
        log = {
            "port": log_port,
            "baud": int(log_baud),
            "role": role,
            "version": logformat.LOG_VERSION,
            "header": logformat.log_header(role),
            "fields": [f.to_dict() for f in logformat.log_spec(role)],
        }
    return {
        "generated": prov.banner_line,
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "wncs_version": __version__,
        "design_sha256": prov.digest,
        "design_source": prov.design_source,
        "regenerate": prov.command,
        "board": {
            "name": board.name,
            "title": b["title"],
            "mcu": b["mcu"],
            "f_cpu": int(b["f_cpu"]),
            "word_bits": board.word_bits,
            "pwm_bits": int(board["pwm"]["bits"]),
            "pwm_max": board.pwm_max,
        },
        "role": role,
        "controller": res.controller,
        "delay_model": res.delay_model,
        "delay_s": None if res.delay is None else float(res.delay),
        "setpoint": res.setpoint,
        "ts_ms": int(v["ts_ms"]),
        "ts_s": v["ts_ms"] / 1000.0,
        "sensor": {"slots": int(v["slots"]), "rps_per_count": float(fx.floats["rps_per_count"])},
        "link": None if link_port is None else {
            "port": link_port, "baud": int(link_baud), "protocol": proto.version, "auth": proto.tag or LinkAuth.NONE.value,
            "key_id": key_id(key) if key is not None else None},
        "log": log,
        "monitor_baud": int(monitor_baud),
        "design_abi": fx.view(),
    }


def render_manifest(manifest: dict) -> str:
    """The file text: indented JSON, keys in the documented order, one final newline."""
    return json.dumps(manifest, indent=2) + "\n"


def load_manifest(project: str | os.PathLike) -> dict:
    """Read and check a project's ``wncs-project.json``.

    Parameters
    ----------
    project : path
        A folder written by ``gen-firmware`` (or the manifest file itself).

    Raises
    ------
    WncsError
        No manifest, not JSON, another format or version, or a key missing:
        one line naming the file and saying to regenerate the project.
    """
    path = Path(project)
    if path.suffix != ".json":
        path = path / PROJECT_FILE
    fix = "regenerate the project with gen-firmware"
    if not path.is_file():
        raise WncsError(f"{path} not found: not a project written by gen-firmware of this wncs version; {fix}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise WncsError(f"{path}: not valid JSON ({exc}); {fix}") from None
    except OSError as exc:
        raise WncsError(f"{path}: cannot read: {exc.strerror}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise WncsError(f"{path}: not a {FORMAT} manifest; {fix}")
    if data.get("format_version") != FORMAT_VERSION:
        raise WncsError(f"{path}: manifest format version {data.get('format_version')!r}, this wncs reads "
                        f"{FORMAT_VERSION}; {fix}")
    missing = [k for k in _REQUIRED if k not in data]
    board = data.get("board")
    if isinstance(board, dict):
        missing += [f"board.{k}" for k in _BOARD_KEYS if k not in board]
    else:
        missing.append("board")
    if missing:
        raise WncsError(f"{path}: manifest lacks {', '.join(missing)}; {fix}")
    view = data["design_abi"]
    if not isinstance(view, dict) or view.get("version") != ABI_VERSION or not isinstance(view.get("values"), dict):
        got = view.get("version") if isinstance(view, dict) else None
        raise WncsError(f"{path}: the project was generated for design ABI v{got}, this wncs reads v{ABI_VERSION}; "
                        f"regenerate it: {data.get('regenerate', 'gen-firmware')}")
    if board["word_bits"] not in (16, 32) or not isinstance(board["pwm_max"], int) or board["pwm_max"] < 1:
        raise WncsError(f"{path}: board.word_bits must be 16 or 32 and board.pwm_max an integer >= 1; {fix}")
    log = data["log"]
    if log is not None:
        try:
            names = tuple(f["name"] for f in log["fields"])
            int(log["baud"])
            role = log["role"]
        except (KeyError, TypeError, ValueError):
            raise WncsError(f"{path}: log must have role, baud and fields with names; {fix}") from None
        if logformat.LOG_ROLES.get(role) != names:
            raise WncsError(f"{path}: the log columns of role {role!r} ({', '.join(names)}) are not this wncs "
                            f"version's; {fix}")
    return data


def log_spec_of(manifest: dict) -> tuple:
    """The :class:`wncs.firmware.logformat.LogField` columns a project logs (empty if it logs nothing)."""
    log = manifest.get("log")
    if not log:
        return ()
    return logformat.log_spec(log["role"])
