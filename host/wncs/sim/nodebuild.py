"""Node build: a generated project compiled for the host into a shared library.

The emulator runs the *generated* sources of a node (``src/main.cpp``,
``include/wncs_design.h``, ``lib/wncs/*``) unchanged; only the board layer is
replaced. Each node is compiled with ``g++``/``gcc`` into a shared library with
``-I firmware/host`` first, so ``firmware/host/wncs_board.h`` and the
``firmware/host/Arduino.h`` shim stand in for ``include/wncs_board.h`` and the
Arduino core (``firmware/host/wncs_host.cpp``: ``millis()`` set from Python,
byte-FIFO serial ports, the tick raised with an encoder count, the PWM
recorded with the board's Q12 -> counts conversion).

The board facts the host layer needs -- word size, PWM full scale, board
name, log baud -- come from the project's manifest ``wncs-project.json``
(:func:`wncs.firmware.manifest.load_manifest`), not from its headers. Sources
generated for the Due build with ``-DWNCS_WORD_BITS=32``, for the Uno with 16,
so the Uno's 16-bit fixed-point arithmetic runs bit for bit on the host (the
one difference is C's ``int``: 16 bits on AVR, 32 here; the runtime casts
every intermediate explicitly, so this only matters for code that relies on
``int`` overflow, which the runtime never does).

Builds are cached by a content hash (sources, manifest, host layer, flags,
compiler version) under ``$WNCS_BUILD_DIR`` or ``~/.cache/wncs``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from wncs.assets import host_layer_dir
from wncs.errors import WncsError
from wncs.fileio import atomic_write_text
from wncs.firmware.project import render_project
from wncs.firmware.linkauth import TEST_KEY
from wncs.firmware.protocol import protocol_for
from wncs.firmware.request import GenOptions
from wncs.firmware.manifest import PROJECT_FILE, load_manifest

__all__ = [
    "HOST_DIR",
    "HOST_ABI",
    "EMULATION_KEY",
    "default_build_dir",
    "host_compiler_available",
    "generate_sources",
    "build_node",
]

#: The host layer (Arduino shim, host board layer, hooks).
HOST_DIR = host_layer_dir()
#: The key of an emulated pair on an authenticated link: the published test-vector key (an emulation needs a
#: key, not a secret one; the same one every run, so runs are reproducible).
EMULATION_KEY = TEST_KEY
#: Version of the interface between the host layer and :class:`wncs.sim.node.Node`.
HOST_ABI = 3

_CFLAGS = ["-O2", "-fPIC", "-fvisibility=hidden", "-Wall"]


def default_build_dir() -> Path:
    """``$WNCS_BUILD_DIR`` if set, else ``~/.cache/wncs``."""
    env = os.environ.get("WNCS_BUILD_DIR")
    return Path(env) if env else Path.home() / ".cache" / "wncs"


def host_compiler_available() -> bool:
    """True if ``gcc`` and ``g++`` are on PATH."""
    return shutil.which("gcc") is not None and shutil.which("g++") is not None


_COMPILER_ID: str | None = None


def _compiler_id() -> str:
    global _COMPILER_ID
    if _COMPILER_ID is None:
        if not host_compiler_available():
            raise WncsError("the emulator needs the host C/C++ compilers gcc and g++; install them (apt-get install g++)")
        out = []
        for cc in ("gcc", "g++"):
            r = subprocess.run([cc, "-dumpfullversion", "-dumpmachine"], capture_output=True, text=True)
            out.append(f"{cc} {r.stdout.strip()}")
        _COMPILER_ID = "; ".join(out)
    return _COMPILER_ID


def generate_sources(design: dict, board: str, role: str, controller: str | None = None,
                     delay_model: str | None = None, delay: float | None = None,
                     build_dir: str | os.PathLike | None = None) -> Path:
    """Render a node's project with :func:`wncs.firmware.project.render_project` into the build folder.

    The folder is named by the hash of the rendered files, so the same
    request reuses it.

    Returns
    -------
    Path
        The project folder (``src/``, ``include/``, ``lib/wncs/``, ...).
    """
    key = (hashlib.sha256(json.dumps(design, sort_keys=True).encode()).hexdigest(), board, role, controller,
           delay_model, delay, str(build_dir or default_build_dir()))
    hit = _RENDERED.get(key)
    if hit is not None and (hit / ".complete").is_file():
        return hit  # rendering both nodes costs ~0.2 s each: once per process and request
    files, _report, _res = render_project(design, GenOptions(board=board, role=role, controller=controller,
                                                             delay_model=delay_model, delay=delay),
                                          key=EMULATION_KEY if protocol_for(design).tag else None)
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(rel.encode() + b"\0" + files[rel].encode() + b"\0")
    out = Path(build_dir or default_build_dir()) / "emu" / "src" / h.hexdigest()[:20]
    if not (out / ".complete").is_file():
        for rel, text in files.items():
            atomic_write_text(out / rel, text)
        atomic_write_text(out / ".complete", "\n")
    _RENDERED[key] = out
    return out


#: (design digest, board, role, variant, build dir) -> rendered project folder, per process
_RENDERED: dict = {}


def _node_sources(project: Path) -> tuple[Path, list[Path], list[Path]]:
    main = project / "src" / "main.cpp"
    if not main.is_file():
        raise WncsError(f"{project} has no src/main.cpp; give a folder written by gen-firmware")
    libs = sorted((project / "lib" / "wncs").rglob("wncs_*.c"))  # arch/<name>/ too: empty where not selected
    heads = sorted((project / "include").glob("*.h")) + sorted((project / "lib" / "wncs").rglob("*.h"))
    return main, libs, heads


def build_node(project: str | os.PathLike, build_dir: str | os.PathLike | None = None) -> Path:
    """Compile a generated project for the host (cached); the path of its shared library.

    Parameters
    ----------
    project : path
        A folder written by ``gen-firmware`` (or :func:`generate_sources`).
    build_dir : path, optional
        Cache folder; default :func:`default_build_dir`.

    Raises
    ------
    WncsError
        Not a generated project, no host compiler, or a compile error (the
        first error line is quoted).
    """
    project = Path(project)
    main, libs, heads = _node_sources(project)
    man = load_manifest(project)
    board = man["board"]
    log_baud = man["log"]["baud"] if man["log"] else 115200  # no log stream: the host port's rate is moot
    host_files = sorted(p for p in HOST_DIR.iterdir() if p.is_file())
    defs = [f"-DWNCS_WORD_BITS={int(board['word_bits'])}", f"-DWNCS_HOST_PWM_MAX={int(board['pwm_max'])}",
            f'-DWNCS_HOST_BOARD_NAME="{board["name"]}"', f"-DWNCS_HOST_LOG_BAUD={int(log_baud)}"]
    h = hashlib.sha256()
    h.update(f"abi {HOST_ABI}\n{_compiler_id()}\n{' '.join(_CFLAGS + defs)}\n".encode())
    for p in [main, *libs, *heads, project / PROJECT_FILE]:
        h.update(str(p.relative_to(project)).encode() + b"\0" + p.read_bytes() + b"\0")
    for p in host_files:
        h.update(b"host/" + p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    key = h.hexdigest()[:24]
    root = Path(build_dir or default_build_dir()) / "emu" / "lib"
    so = root / key / "node.so"
    if so.is_file():
        return so
    root.mkdir(parents=True, exist_ok=True)
    inc = ["-I", str(HOST_DIR), "-I", str(project / "include"), "-I", str(project / "lib" / "wncs")]
    with tempfile.TemporaryDirectory(dir=root, prefix="build-") as tmp:
        objs = []
        steps = []
        if libs:
            steps.append(["gcc", "-std=c99", *_CFLAGS, *defs, *inc, "-c", *map(str, libs)])
        steps.append(["g++", "-std=gnu++11", *_CFLAGS, *defs, *inc, "-c", str(main), str(HOST_DIR / "wncs_host.cpp")])
        for cmd in steps:
            r = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
            if r.returncode != 0:
                first = next((l for l in r.stderr.splitlines() if "error" in l), r.stderr.strip().splitlines()[-1:] or ["?"])
                raise WncsError(f"host build of {project} failed: {first if isinstance(first, str) else first[0]}")
        objs = sorted(str(p) for p in Path(tmp).glob("*.o"))
        out = Path(tmp) / "node.so"
        r = subprocess.run(["g++", "-shared", "-Wl,-Bsymbolic", "-o", str(out), *objs], capture_output=True, text=True)
        if r.returncode != 0:
            raise WncsError(f"host link of {project} failed: {r.stderr.strip().splitlines()[-1:]}")
        (root / key).mkdir(parents=True, exist_ok=True)
        os.replace(out, so)
    return so

