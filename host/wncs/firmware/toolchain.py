"""Build generated projects with the Debian toolchains (no PlatformIO needed).

PlatformIO downloads its platforms from the internet; machines without it (CI
here) build the very same sources with Debian's ``gcc-avr`` against Debian's
real Arduino AVR core (``arduino-core-avr``) and with ``arm-none-eabi-gcc``
for the Cortex-M3 runtime. This module is that build: it mirrors the Arduino
AVR ``platform.txt`` recipe (same flags, ``-DDECIMAL_DIG=9`` added because
avr-libc's ``float.h`` with that compiler lacks it) and reports flash and SRAM
from ``avr-size``.

Written by hand because no library drives avr-gcc against a system Arduino
core.
"""

from __future__ import annotations

import configparser
import fcntl
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from wncs.errors import WncsError

__all__ = [
    "ARDUINO_AVR",
    "AvrBuild",
    "build_avr_project",
    "project_defines",
    "compile_arm_sources",
    "arm_warnings",
    "WARN_FLAGS",
    "toolchain_available",
    "UNO_FLASH_BYTES",
    "UNO_SRAM_BYTES",
    "elf_image",
]

#: Debian's arduino-core-avr installs the core here.
ARDUINO_AVR = Path(os.environ.get("WNCS_ARDUINO_AVR", "/usr/share/arduino/hardware/arduino/avr"))
#: ATmega328P: 32 KiB flash less the 0.5 KiB optiboot bootloader (boards.txt upload.maximum_size).
UNO_FLASH_BYTES = 32256
UNO_SRAM_BYTES = 2048

_AVR_COMMON = [
    "-mmcu=atmega328p", "-DF_CPU=16000000L", "-DARDUINO=10813", "-DARDUINO_AVR_UNO", "-DARDUINO_ARCH_AVR",
    "-DDECIMAL_DIG=9", "-Os", "-g0", "-w", "-ffunction-sections", "-fdata-sections", "-MMD", "-flto",
]
_AVR_C = ["-std=gnu11", "-fno-fat-lto-objects"]
_AVR_CXX = ["-std=gnu++11", "-fpermissive", "-fno-exceptions", "-fno-threadsafe-statics", "-Wno-error=narrowing"]


#: The warnings the generated code is held to (0 warnings with -Wall -Wextra; -Wshadow catches a
#: parameter shadowing the Arduino cores' ``byte`` typedef).
WARN_FLAGS = ("-Wall", "-Wextra", "-Wshadow")

_DIAG = re.compile(r"^(?P<file>[^:\n]+):(?P<line>\d+):(?:(?P<col>\d+):)? warning: (?P<msg>.*)$", re.M)


def _own_warnings(stderr: str, roots) -> list[str]:
    """The ``file:line:col: warning: ...`` lines of gcc's output whose file lies under one of ``roots``.

    Warnings located in the Arduino core, its libraries or the toolchain's headers are not the
    project's and are dropped (the core is compiled as it ships).
    """
    roots = [Path(r).resolve() for r in roots]
    out = []
    for m in _DIAG.finditer(stderr):
        try:
            f = Path(m.group("file")).resolve()
        except (OSError, RuntimeError):
            continue
        if any(f == r or r in f.parents for r in roots):
            out.append(m.group(0).strip())
    return out


def toolchain_available(tool: str) -> bool:
    """True if ``tool`` (e.g. ``avr-gcc``) is on PATH."""
    return shutil.which(tool) is not None


@dataclass
class AvrBuild:
    """Result of :func:`build_avr_project`: sizes in bytes, as ``avr-size`` reports them."""

    elf: Path
    hex: Path
    text: int
    data: int
    bss: int
    #: warnings located in the project's own files (only collected with ``warn_flags``)
    warnings: tuple = ()

    @property
    def flash(self) -> int:
        """Program memory used: .text + .data (initialised data is stored in flash)."""
        return self.text + self.data

    @property
    def sram(self) -> int:
        """Static RAM used: .data + .bss (the stack comes on top of this)."""
        return self.data + self.bss


def _run(cmd, what):
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        msg = (proc.stderr or proc.stdout).strip().splitlines()
        # the cause, not the linker driver's summary ("collect2: error: ld returned 1 exit status")
        first = next((l for l in msg if re.search(r"error|multiple definition|undefined reference", l)
                      and "ld returned" not in l), None)
        first = first or next((l for l in msg if "error" in l), msg[0] if msg else "failed")
        raise WncsError(f"{what} failed: {first}")
    return proc


def project_defines(project: Path) -> list[str]:
    """The ``-D`` flags of a generated project's ``platformio.ini`` (what ``pio run`` would pass)."""
    ini = configparser.ConfigParser()
    try:
        ini.read(project / "platformio.ini", encoding="utf-8")
    except configparser.Error as exc:
        raise WncsError(f"{project / 'platformio.ini'}: {exc}") from None
    flags = []
    for section in ini.sections():
        if section.startswith("env:"):
            flags += [f for f in ini[section].get("build_flags", "").split() if f.startswith("-D")]
    return flags


def _core_archive(build_root: Path, variant: str, defines) -> Path:
    """Compile the Arduino AVR core once per flag set into ``core.a`` (cached)."""
    core = ARDUINO_AVR / "cores" / "arduino"
    if not core.is_dir():
        raise WncsError(f"Arduino AVR core not found at {core}; install Debian's arduino-core-avr (scripts/setup.sh)")
    key = hashlib.sha1(" ".join(_AVR_COMMON + list(defines) + [variant]).encode()).hexdigest()[:10]
    out = build_root / f"core-{key}"
    archive = out / "core.a"
    if archive.is_file():
        return archive
    out.mkdir(parents=True, exist_ok=True)
    inc = list(defines) + ["-I", str(core), "-I", str(ARDUINO_AVR / "variants" / variant)]
    objs = []
    for src in sorted(core.iterdir()):
        if src.suffix not in (".c", ".cpp", ".S"):
            continue
        obj = out / (src.name + ".o")
        if src.suffix == ".c":
            cmd = ["avr-gcc", *_AVR_COMMON, *_AVR_C, *inc, "-c", str(src), "-o", str(obj)]
        elif src.suffix == ".cpp":
            cmd = ["avr-g++", *_AVR_COMMON, *_AVR_CXX, *inc, "-c", str(src), "-o", str(obj)]
        else:
            cmd = ["avr-gcc", *_AVR_COMMON, "-x", "assembler-with-cpp", *inc, "-c", str(src), "-o", str(obj)]
        _run(cmd, f"avr core {src.name}")
        objs.append(str(obj))
    tmp = out / "core.a.tmp"
    _run(["avr-gcc-ar", "rcs", str(tmp), *objs], "avr-gcc-ar")
    os.replace(tmp, archive)
    return archive


def build_avr_project(project: str | os.PathLike, build_dir: str | os.PathLike, libraries=("SoftwareSerial",),
                      warn_flags=None, debug: bool = False) -> AvrBuild:
    """Compile and link a generated Uno project (``src/``, ``lib/*/``, ``include/``).

    Parameters
    ----------
    project : path
        A project written by ``gen-firmware --board uno``.
    build_dir : path
        Where objects go; the compiled core is cached there across projects.
    libraries : sequence of str
        Arduino libraries of the core to add (their ``src`` folders).
    warn_flags : sequence of str, optional
        Compile the project's own sources (``src/``, ``lib/*/``) with these warning flags instead of
        the Arduino recipe's ``-w``, and collect the warnings located in the project's files
        (:attr:`AvrBuild.warnings`). The core and its libraries are compiled as they ship (``-w``):
        their warnings are not the project's.
    debug : bool
        Add DWARF line and inlining information (``-g`` for the project's sources and the LTO link):
        the same machine code (gcc's ``-g`` does not change code generation; bench/bench_cycles.py checks
        the ``.text`` bytes), for attributing profiled cycles to source functions.

    Returns
    -------
    AvrBuild
        The ELF/HEX and the section sizes.
    """
    project = Path(project)
    build_root = Path(build_dir)
    variant = "standard"
    core = ARDUINO_AVR / "cores" / "arduino"
    defines = project_defines(project) if (project / "platformio.ini").is_file() else []
    inc = defines + ["-I", str(core), "-I", str(ARDUINO_AVR / "variants" / variant), "-I", str(project / "include"), "-I", str(project / "src")]
    lib_dirs = sorted(p for p in (project / "lib").iterdir() if p.is_dir()) if (project / "lib").is_dir() else []
    for d in lib_dirs:
        inc += ["-I", str(d)]
    core_libs = []
    for name in libraries:
        d = ARDUINO_AVR / "libraries" / name / "src"
        if d.is_dir():
            inc += ["-I", str(d)]
            core_libs.append(d)
    archive = _core_archive(build_root, variant, defines)
    out = build_root / ("proj-" + hashlib.sha1(str(project.resolve()).encode()).hexdigest()[:10])
    out.mkdir(parents=True, exist_ok=True)
    # one build of a folder at a time: two processes (parallel tests) building the same cached project would
    # write the same objects and ELF under each other
    with open(out / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _build_avr_locked(project, out, inc, lib_dirs, core_libs, archive, warn_flags, debug)


def _build_avr_locked(project, out, inc, lib_dirs, core_libs, archive, warn_flags, debug) -> AvrBuild:
    own = sorted((project / "src").glob("*.c*"))
    for d in lib_dirs:
        own += sorted(d.rglob("*.c*"))  # recursively, as PlatformIO builds a library (lib/wncs/arch/<name>/)
    sources = own + [src for d in core_libs for src in sorted(d.glob("*.c*"))]
    own_set = set(own)
    objs = []
    warnings = []
    for src in sources:
        obj = out / (src.parent.name + "_" + src.name + ".o")
        flags = list(_AVR_COMMON)
        if debug and src in own_set:
            flags = [f for f in flags if f != "-g0"] + ["-g"]
        if warn_flags is not None and src in own_set:
            flags = [f for f in flags if f != "-w"] + list(warn_flags)
        if src.suffix == ".c":
            cmd = ["avr-gcc", *flags, *_AVR_C, *inc, "-c", str(src), "-o", str(obj)]
        else:
            cmd = ["avr-g++", *flags, *_AVR_CXX, *inc, "-c", str(src), "-o", str(obj)]
        proc = _run(cmd, f"avr-gcc {src.name}")
        if warn_flags is not None:
            warnings += _own_warnings(proc.stderr, [project])
        objs.append(str(obj))
    elf = out / "firmware.elf"
    tmp_elf = out / "firmware.elf.tmp"   # then renamed: a process that loads the ELF never reads half of one
    proc = _run(["avr-gcc", "-mmcu=atmega328p", "-Os", "-flto", "-fuse-linker-plugin", "-Wl,--gc-sections",
                 *(["-g"] if debug else []),
                 *(list(warn_flags) if warn_flags is not None else ["-w"]),
                 "-o", str(tmp_elf), *objs, str(archive), "-lm"], "avr-gcc link")
    if warn_flags is not None:
        warnings += _own_warnings(proc.stderr, [project])  # link-time (LTO) diagnostics
    hexf = out / "firmware.hex"
    _run(["avr-objcopy", "-O", "ihex", "-R", ".eeprom", str(tmp_elf), str(hexf) + ".tmp"], "avr-objcopy")
    os.replace(str(hexf) + ".tmp", hexf)
    os.replace(tmp_elf, elf)
    size = _run(["avr-size", "-A", str(elf)], "avr-size").stdout
    sec = {m.group(1): int(m.group(2)) for m in re.finditer(r"^\.(\w+)\s+(\d+)", size, re.M)}
    return AvrBuild(elf, hexf, sec.get("text", 0), sec.get("data", 0), sec.get("bss", 0), tuple(dict.fromkeys(warnings)))


def compile_arm_sources(sources, include_dirs, out_dir, defines=("WNCS_WORD_BITS=32",)) -> list[Path]:
    """Compile C sources for the Due's Cortex-M3 with ``arm-none-eabi-gcc`` (objects only).

    The Arduino SAM core is not packaged in Debian, so the sketch itself is
    built by PlatformIO on users' machines; this proves the runtime and the
    generated code compile for the target with warnings as errors.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    inc = [f"-I{d}" for d in include_dirs]
    objs = []
    for src in sources:
        src = Path(src)
        obj = out / (src.stem + ".o")
        _run(["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror",
              *[f"-D{d}" for d in defines], *inc, "-c", str(src), "-o", str(obj)], f"arm-none-eabi-gcc {src.name}")
        objs.append(obj)
    return objs


_ARM = ["-mcpu=cortex-m3", "-mthumb", "-Os"]


def arm_warnings(sources, include_dirs, out_dir, defines=("WNCS_WORD_BITS=32",), warn_flags=WARN_FLAGS,
                 roots=None) -> list[str]:
    """Compile C and C++ sources for the Due's Cortex-M3 and return the warnings in the project's files.

    ``.c`` files are compiled as C99 with ``arm-none-eabi-gcc``, ``.cpp`` files as GNU C++11 (the
    Arduino SAM recipe's dialect) with ``arm-none-eabi-g++``; a compile error raises
    :class:`WncsError`. Only warnings located under ``roots`` (default: the folders of the sources
    and ``include_dirs``) are returned, so that a stand-in for the Arduino core does not count.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    inc = [f"-I{d}" for d in include_dirs]
    roots = list(roots) if roots is not None else sorted({Path(s).parent for s in sources} | {Path(d) for d in include_dirs})
    found = []
    for src in sources:
        src = Path(src)
        obj = out / (src.stem + src.suffix.replace(".", "_") + ".o")
        if src.suffix == ".cpp":
            cmd = ["arm-none-eabi-g++", *_ARM, "-std=gnu++11", "-fno-exceptions", "-fno-rtti"]
        else:
            cmd = ["arm-none-eabi-gcc", *_ARM, "-std=c99"]
        proc = _run([*cmd, *warn_flags, *[f"-D{d}" for d in defines], *inc, "-c", str(src), "-o", str(obj)],
                    f"arm-none-eabi-gcc {src.name}")
        found += _own_warnings(proc.stderr, roots)
    return list(dict.fromkeys(found))


def elf_image(elf, sections=(".text",)) -> bytes:
    """The bytes of ``sections`` of an AVR ELF (``avr-objcopy -O binary``), for comparing two builds' code.

    Through a temporary file: objcopy writes a binary by renaming a file it made, so ``/dev/stdout`` gives
    nothing. An empty image is an error (a comparison of two empty images would prove nothing).
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "image.bin"
        cmd = ["avr-objcopy", "-O", "binary", *(a for s in sections for a in ("-j", s)), str(elf), str(out)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0 or not out.is_file() or out.stat().st_size == 0:
            raise WncsError(f"avr-objcopy gave no {', '.join(sections)} bytes for {elf}: {r.stderr.strip()}")
        return out.read_bytes()
