"""Host emulator: the generated node firmware, compiled for the host, in closed loop.

The emulator runs the *generated* sources of a node (``src/main.cpp``,
``include/wncs_design.h``, ``lib/wncs/*``) unchanged; only the board layer is
replaced. Each node is compiled with ``g++``/``gcc`` into a shared library with
``-I firmware/host`` first, so ``firmware/host/wncs_board.h`` and the
``firmware/host/Arduino.h`` shim stand in for ``include/wncs_board.h`` and the
Arduino core (``firmware/host/wncs_host.cpp``: ``millis()`` set from Python,
byte-FIFO serial ports, the tick raised with an encoder count, the PWM
recorded with the board's Q12 -> counts conversion). Sources generated for
the Due build with ``-DWNCS_WORD_BITS=32``, for the Uno with 16, so the
Uno's 16-bit fixed-point arithmetic runs bit for bit on the host (the one
difference is C's ``int``: 16 bits on AVR, 32 here; the runtime casts every
intermediate explicitly, so this only matters for code that relies on
``int`` overflow, which the runtime never does).

Builds are cached by a content hash (sources, host layer, flags, compiler
version) under ``$WNCS_BUILD_DIR`` or ``~/.cache/wncs``. Every
:class:`Node` loads a private copy of its library (a new inode, so the
dynamic loader does not share it), so two nodes of the same role, or
successive runs, never share globals.

:func:`simulate` is an event-driven co-simulation of the plant node and the
controller node over a :mod:`wncs.sim.network` link (or of the wired node),
driving the motor model of the design (thesis G(s) = 4.159/(s + 3.888) by
default, 20-slot encoder):

* the plant tick every ``Ts`` at integer milliseconds: the motor is advanced
  to the tick, the encoder counts of the sample are read and the tick is
  raised on the plant node, whose ``loop()`` sends the sensor frame
  (uplink); the controller's ``loop()`` also runs at every tick (its link
  watchdog);
* each delivery of a :class:`wncs.sim.network.Channel` at its float arrival time
  (``next_arrival`` / ``pop_until``): the bytes go to the receiving node's RX
  FIFO, ``millis()`` is the arrival time in whole ms, and its ``loop()``
  runs; whatever it writes goes to the other direction at that instant;
* the motor holds the duty between events (exact zero-order hold) and takes
  the plant's new duty at the instant the plant node writes it: model input
  = board counts x 255 / pwm_max (the Due's 12-bit duty keeps its
  resolution; the Uno's is an 8-bit integer).

With ``reference=True`` the float :class:`wncs.sim.smith.ReferenceController`
runs in shadow on exactly the frames the C node accepted, at the same
``millis()``, with the same watchdog calls, and its duty is recorded next to
the C duty.
"""

from __future__ import annotations

import _ctypes
import cmath
import ctypes
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.signal

from wncs.assets import host_layer_dir
from wncs.errors import WncsError
from wncs.fileio import atomic_write_text
from wncs.firmware.boards import load_board
from wncs.firmware.codegen import GenOptions, render_project
from wncs.firmware.protocol import COUNTERS, PROTOCOL, log_fields, parse_log_header
from wncs.registry import EMULATED_CONTROLLERS, MODEL_FULL_SCALE, ControllerKind, NetworkPreset, Role
from wncs.sim.network import network_from_spec
from wncs.sim.plant import Motor
from wncs.sim.smith import ReferenceController

__all__ = [
    "HOST_DIR",
    "default_build_dir",
    "host_compiler_available",
    "generate_sources",
    "build_node",
    "Node",
    "FastMotor",
    "SimConfig",
    "SimResult",
    "simulate",
]

#: The host layer (Arduino shim, host board layer, hooks).
HOST_DIR = host_layer_dir()

_ABI = 2
_LOG_PORT, _LINK_PORT = 0, 1
_CFLAGS = ["-O2", "-fPIC", "-fvisibility=hidden", "-Wall"]
_TX_CAP = 1 << 14
_LENS_CAP = 256
_FRAME_DTYPE = np.dtype([("t_ms", "<u4"), ("loop", "<u4"), ("id", "u1"), ("len", "u1"), ("payload", "u1", (14,))])


# ============================================================================ build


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
    """Render a node's project with :func:`wncs.firmware.codegen.render_project` into the build folder.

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
                                                             delay_model=delay_model, delay=delay))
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
    libs = sorted((project / "lib" / "wncs").glob("wncs_*.c"))
    heads = sorted((project / "include").glob("*.h")) + sorted((project / "lib" / "wncs").glob("*.h"))
    return main, libs, heads


def _board_facts(project: Path) -> dict:
    """Word size and board facts from the generated headers (the source of truth of the board)."""
    design_h = project / "include" / "wncs_design.h"
    board_h = project / "include" / "wncs_board.h"
    if not design_h.is_file() or not board_h.is_file():
        raise WncsError(f"{project} lacks include/wncs_design.h or include/wncs_board.h; regenerate it with gen-firmware")
    dtext = design_h.read_text(encoding="utf-8")
    btext = board_h.read_text(encoding="utf-8")
    m = re.search(r"#if WNCS_WORD_BITS != (\d+)", dtext)
    if not m:
        raise WncsError(f"{design_h} does not state its word size (#if WNCS_WORD_BITS != N); regenerate it")
    pm = re.search(r"#define WNCS_PWM_MAX (\d+)", btext)
    if not pm:
        raise WncsError(f"{board_h} does not define WNCS_PWM_MAX; regenerate it with gen-firmware")
    name = re.search(r'#define WNCS_BOARD_NAME "([^"]*)"', btext)
    baud = re.search(r"#define WNCS_LOG_BAUD (\d+)", btext)
    return {"word_bits": int(m.group(1)), "pwm_max": int(pm.group(1)), "board": name.group(1) if name else "host",
            "log_baud": int(baud.group(1)) if baud else 115200}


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
    facts = _board_facts(project)
    host_files = sorted(p for p in HOST_DIR.iterdir() if p.is_file())
    defs = [f"-DWNCS_WORD_BITS={facts['word_bits']}", f"-DWNCS_HOST_PWM_MAX={facts['pwm_max']}",
            f'-DWNCS_HOST_BOARD_NAME="{facts["board"]}"', f"-DWNCS_HOST_LOG_BAUD={facts['log_baud']}"]
    h = hashlib.sha256()
    h.update(f"abi {_ABI}\n{_compiler_id()}\n{' '.join(_CFLAGS + defs)}\n".encode())
    for p in [main, *libs, *heads]:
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


# ============================================================================ node


class Node:
    """One node instance: a private copy of a host-built library, driven through ctypes.

    Parameters
    ----------
    library : path
        From :func:`build_node`. It is copied (new inode) and the copy is
        loaded and unlinked, so every :class:`Node` has its own globals.
    """

    def __init__(self, library: str | os.PathLike):
        library = Path(library)
        fd, tmp = tempfile.mkstemp(suffix=".so", prefix="wncs-node-", dir=library.parent)
        os.close(fd)
        try:
            shutil.copyfile(library, tmp)
            lib = ctypes.CDLL(tmp, mode=os.RTLD_LOCAL | os.RTLD_NOW)
        finally:
            os.unlink(tmp)
        self._lib = lib
        if lib.wncs_host_abi() != _ABI:
            raise WncsError(f"{library} was built for another host ABI; delete the build folder {library.parent}")
        u32, i32, p = ctypes.c_uint32, ctypes.c_int32, ctypes.c_void_p
        lib.wncs_host_step.argtypes = [u32, ctypes.c_char_p, u32, i32]
        lib.wncs_host_step.restype = u32
        lib.wncs_host_bind.argtypes = [p, u32, p, u32, p]
        lib.wncs_host_setup.argtypes = [u32]
        lib.wncs_host_set_time.argtypes = [u32]
        lib.wncs_host_tick.argtypes = [ctypes.c_uint16]
        lib.wncs_host_push.argtypes = [ctypes.c_int, ctypes.c_char_p, u32]
        lib.wncs_host_pop.argtypes = [ctypes.c_int, p, u32]
        lib.wncs_host_pop.restype = u32
        lib.wncs_host_pending.argtypes = [ctypes.c_int]
        lib.wncs_host_pending.restype = u32
        lib.wncs_host_capture.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.wncs_host_frames.argtypes = [p, u32]
        lib.wncs_host_frames.restype = u32
        lib.wncs_host_frame_record_size.restype = u32
        lib.wncs_host_set_analog.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.wncs_host_sat_events.restype = u32
        lib.wncs_host_loops.restype = u32
        lib.wncs_host_ticks_missed.restype = u32
        if lib.wncs_host_frame_record_size() != _FRAME_DTYPE.itemsize:
            raise WncsError(f"{library}: frame record layout mismatch; delete the build folder {library.parent}")
        self.pwm_max = int(lib.wncs_host_pwm_max())
        self.word_bits = int(lib.wncs_host_word_bits())
        self._tx = ctypes.create_string_buffer(_TX_CAP)
        self._lens = (ctypes.c_uint16 * _LENS_CAP)()
        self._pwm = (ctypes.c_uint32 * 3)()
        lib.wncs_host_bind(self._tx, _TX_CAP, self._lens, _LENS_CAP, self._pwm)
        # the hot path: a second function object without argtypes (ctypes converts plain ints
        # and bytes itself, three times faster); every argument is an int < 2^31 or bytes/None
        self._step = lib["wncs_host_step"]
        self._step.restype = ctypes.c_uint32
        self._txmv = memoryview(self._tx).cast("B")

    # -- driving
    def setup(self, now_ms: int = 0) -> None:
        """Set ``millis()`` and call the sketch's ``setup()``."""
        self._lib.wncs_host_setup(int(now_ms))

    def step(self, now_ms: int, rx: bytes | None = None, tick: int | None = None) -> list[bytes]:
        """Set ``millis()``, push link RX bytes, raise a tick (encoder counts), run ``loop()`` once.

        Returns
        -------
        list of bytes
            What the node wrote to its link, one item per ``write`` call.
        """
        n = self._lib.wncs_host_step(int(now_ms), rx or None, len(rx) if rx else 0, -1 if tick is None else int(tick))
        return self._chunks(n & 0xFFFF)

    def _chunks(self, n: int) -> list[bytes]:
        if not n:
            return []
        lens = self._lens
        if n == 1:
            return [bytes(self._txmv[:lens[0]])]
        sizes = lens[:n]
        data = bytes(self._txmv[:sum(sizes)])
        out, o = [], 0
        for s in sizes:
            out.append(data[o:o + s])
            o += s
        return out

    def pwm(self) -> tuple[int, int, int]:
        """(last duty Q12, its board PWM counts, number of PWM writes)."""
        return int(self._pwm[0]), int(self._pwm[1]), int(self._pwm[2])

    def push(self, port: int, data: bytes) -> None:
        """Bytes into the RX FIFO of a port (0 log/USB, 1 link, 2 AT)."""
        self._lib.wncs_host_push(port, data, len(data))

    def pop(self, port: int) -> bytes:
        """Everything a port transmitted since the last pop."""
        n = self._lib.wncs_host_pending(port)
        if not n:
            return b""
        buf = ctypes.create_string_buffer(n)
        got = self._lib.wncs_host_pop(port, buf, n)
        return buf.raw[:got]

    def capture(self, port: int, on: bool) -> None:
        """Keep (True) or discard (False) what a port transmits."""
        self._lib.wncs_host_capture(port, 1 if on else 0)

    def set_analog(self, pin: int, value: int) -> None:
        """What ``analogRead(pin)`` returns (0..1023)."""
        self._lib.wncs_host_set_analog(pin, value)

    def frames(self) -> np.ndarray:
        """CRC-valid frames the node read from its link since the last call (structured array)."""
        out = []
        while True:
            buf = np.zeros(4096, dtype=_FRAME_DTYPE)
            n = self._lib.wncs_host_frames(buf.ctypes.data, buf.size)
            out.append(buf[:n])
            if n < buf.size:
                break
        return np.concatenate(out)

    def counters(self) -> dict:
        """The link decoder's counters (``wncs.firmware.protocol.COUNTERS``; duplicate/stale are not judged: 0)."""
        arr = (ctypes.c_uint32 * 7)()
        self._lib.wncs_host_counters(arr)
        return dict(zip(COUNTERS, map(int, arr)))

    @property
    def loops(self) -> int:
        """``loop()`` calls so far."""
        return int(self._lib.wncs_host_loops())

    @property
    def sat_events(self) -> int:
        """``wncs_sat_events`` of the node's fixed-point runtime."""
        return int(self._lib.wncs_host_sat_events())

    @property
    def ticks_missed(self) -> int:
        """Ticks raised before the node took the previous one."""
        return int(self._lib.wncs_host_ticks_missed())

    def close(self) -> None:
        """Unload the library (the node must not be used afterwards)."""
        lib, self._lib = getattr(self, "_lib", None), None
        if lib is not None:
            try:
                _ctypes.dlclose(lib._handle)
            except Exception:  # pragma: no cover - best effort
                pass


# ============================================================================ motor


class FastMotor:
    """Exact zero-order-hold motor and encoder for event-driven simulation, any step ``dt``.

    The same plant as :class:`wncs.sim.plant.Motor` (its ``tf2ss`` realisation of
    ``num/den``, validated by constructing one) and the same encoder rule
    (``floor(angle * slots + e)`` counted, the fraction kept), but without
    per-``dt`` matrix exponentials: in the modal coordinates of ``A`` every
    step is closed form, ``w_i <- phi_i w_i + psi_i beta_i u`` and
    ``theta <- theta + sum gamma_i (psi_i w_i + chi_i beta_i u) + D u dt``
    with ``phi = e^{lambda dt}``, ``psi = (phi - 1)/lambda``,
    ``chi = (phi - 1 - lambda dt)/lambda^2``. Event times of a network
    simulation are arbitrary floats, so a ``dt`` cache (``Motor``) would
    compute one ``expm`` per event; this costs about a microsecond.

    The duty is a float in model PWM counts, clamped to ``[0, pwm_max]``,
    *not* rounded (the board layer has already quantised it to the board's
    PWM counts; a Due's 12-bit duty is a fractional number of 8-bit counts).
    A duty below ``deadzone`` acts as 0 (static friction).

    Parameters
    ----------
    num, den : sequence of float
        Continuous plant, PWM counts -> rps (descending powers of s).
    slots : int
        Encoder slots per revolution.
    noise_std : float
        Encoder edge-position noise, slot pitches (as :class:`wncs.sim.plant.Motor`).
    deadzone : float
        PWM counts.
    pwm_max : float
        Largest model duty.
    seed : int, optional
    """

    def __init__(self, num, den, slots=20, noise_std=0.0, deadzone=0.0, pwm_max=MODEL_FULL_SCALE, seed=None):
        ref = Motor(num, den, slots=slots, pwm_max=int(pwm_max), noise_std=noise_std, deadzone=deadzone)
        self.slots = ref.slots
        self.noise_std = ref.noise_std
        self.deadzone = ref.deadzone
        self.pwm_max = float(pwm_max)
        A, B, C, D = scipy.signal.tf2ss(ref.num, ref.den)
        self.D = float(D[0, 0]) if D.size else 0.0
        n = A.shape[0]
        self.order = n
        if n:
            lam, V = np.linalg.eig(A)
            if np.linalg.cond(V) > 1e8:
                raise WncsError("the motor model has (nearly) repeated poles; FastMotor needs distinct poles")
            Vi = np.linalg.inv(V)
            beta = Vi @ B[:, 0]
            gamma = C[0] @ V
        else:
            lam = beta = gamma = np.zeros(0)
        self._real = bool(np.all(np.abs(np.imag(lam)) == 0) and np.all(np.abs(np.imag(beta * gamma)) < 1e-300 + 0))
        conv = float if self._real else complex
        self._lam = [conv(np.real(x) if self._real else x) for x in lam]
        self._beta = [conv(np.real(x) if self._real else x) for x in beta]
        self._gamma = [conv(np.real(x) if self._real else x) for x in gamma]
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros(0)
        self._ni = 0
        self.reset()

    def reset(self) -> None:
        """At rest, angle and encoder at 0, duty 0."""
        zero = 0.0 if self._real else 0j
        self._w = [zero] * self.order
        self.theta = 0.0
        self.u = 0.0
        self.time = 0.0

    def duty_in(self, duty: float) -> float:
        """The input acting for a commanded duty (clamp, dead zone)."""
        if duty <= 0.0:
            return 0.0
        if duty > self.pwm_max:
            duty = self.pwm_max
        return 0.0 if duty < self.deadzone else float(duty)

    def set_duty(self, duty: float) -> None:
        """Hold ``duty`` (model PWM counts) from now on."""
        self.u = self.duty_in(duty)

    def advance(self, dt: float) -> None:
        """Propagate ``dt`` seconds with the duty held (exact)."""
        if dt <= 0.0:
            if dt == 0.0:
                return
            raise WncsError(f"motor step dt must be >= 0 s (got {dt!r})")
        u = self.u
        w = self._w
        th = self.theta + self.D * u * dt
        ex = math.exp if self._real else cmath.exp
        acc = 0.0
        for i, lam in enumerate(self._lam):
            x = lam * dt
            phi = ex(x)
            if abs(x) > 1e-5:
                psi = (phi - 1.0) / lam
                chi = (phi - 1.0 - x) / (lam * lam)
            else:  # series: no cancellation for tiny steps
                psi = dt * (1.0 + x / 2.0 + x * x / 6.0)
                chi = dt * dt * (0.5 + x / 6.0 + x * x / 24.0)
            bu = self._beta[i] * u
            wi = w[i]
            acc += self._gamma[i] * (psi * wi + chi * bu)
            w[i] = phi * wi + psi * bu
        th += acc if self._real else acc.real
        self.theta = th
        self.time += dt

    @property
    def speed(self) -> float:
        """True shaft speed, rps."""
        s = self.D * self.u
        for g, wi in zip(self._gamma, self._w):
            s += g * wi
        return float(s.real) if not self._real else s

    def read_encoder(self) -> int:
        """Slot edges since the previous read (as :meth:`wncs.sim.plant.Motor.read_encoder`)."""
        pos = self.theta * self.slots
        if self.noise_std:
            if self._ni >= self._noise.size:
                self._noise = self._rng.standard_normal(4096)
                self._ni = 0
            pos += self.noise_std * float(self._noise[self._ni])
            self._ni += 1
        n = math.floor(pos)
        if n:
            self.theta -= n / self.slots
        return int(n)


# ============================================================================ simulation


@dataclass
class SimConfig:
    """What to simulate.

    Attributes
    ----------
    design : dict
        ``design.json`` content.
    board : str
        Board the node sources are generated for (``due``, ``uno``); both nodes.
    controller : {'pi', 'smith', 'adaptive-smith', 'wired'}
    delay_model : {'exact', 'pade', 'dfr'} or None
        Predictor delay model (default the design's).
    delay : float or None
        Classical predictor's fixed delay (s; default ``smith.tau_fixed``).
    network : str
        :func:`wncs.sim.network.network_from_spec` spec (ignored for ``wired``).
    duration : float
        Simulated time (s).
    setpoint : list of [t_s, rps] or None
        Setpoint profile compiled into the controller (default the design's).
    seed : int
        Seeds the network and the motor noise.
    motor_noise : float
        Encoder edge-position noise std, slot pitches.
    deadzone : float
        Static friction dead zone, model PWM counts.
    reference : bool
        Run :class:`wncs.sim.smith.ReferenceController` in shadow.
    build_dir : str or None
        Build cache (default :func:`default_build_dir`).
    """

    design: dict
    board: str = "due"
    controller: str = ControllerKind.ADAPTIVE_SMITH
    delay_model: str | None = None
    delay: float | None = None
    network: str = NetworkPreset.P2P
    duration: float = 20.0
    setpoint: list | None = None
    seed: int = 0
    motor_noise: float = 0.0
    deadzone: float = 0.0
    reference: bool = False
    build_dir: str | None = None


@dataclass
class SimResult:
    """Per-controller-sample arrays, a dense motor trace, counters and metadata.

    Attributes
    ----------
    t : ndarray
        Controller ``millis()`` of each sample (s).
    sample : ndarray of int
        Plant sample (tick) index, unwrapped; the tick was at ``t_sample``.
    t_sample : ndarray
        Plant tick time of the sample (s).
    r, y, fb : ndarray
        Setpoint, measured speed, controller feedback (Smith ``y_fb``), rps (C log).
    speed_true : ndarray
        True motor speed at the plant tick of the sample, rps.
    duty, duty_ref : ndarray
        C duty and shadow reference duty, model PWM counts (0..255); ``duty_ref`` NaN without reference.
    duty_board, duty_ref_board : ndarray of int
        The same in board PWM counts (-1 without reference).
    u_ref : ndarray
        The reference PI output before rounding, board counts (NaN without):
        where ``duty_board`` and ``duty_ref_board`` differ, its distance to the
        rounding boundary shows the quantisation event.
    fb_ref : ndarray
        The reference's feedback ``y_fb`` (rps; NaN without).
    rtt_est, rtt_ref : ndarray
        RTT estimate of the C controller (s, log) and of the reference (NaN without).
    rtt_true : ndarray
        True round trip of the frame (s): realised uplink delay of the sensor
        frame + realised downlink delay of the control frame answering it
        (``wncs.sim.network.Network.round_trip_at`` of the tick for exchanged frames).
    status : ndarray of int
        Status byte of the sensor frame.
    trace_t, trace_speed, trace_duty : ndarray
        Motor speed (rps) and applied duty (model counts) at every event that
        changed or read the motor (ticks, duty changes).
    counters : dict
    meta : dict
    """

    t: np.ndarray
    sample: np.ndarray
    t_sample: np.ndarray
    r: np.ndarray
    y: np.ndarray
    fb: np.ndarray
    speed_true: np.ndarray
    duty: np.ndarray
    duty_ref: np.ndarray
    duty_board: np.ndarray
    duty_ref_board: np.ndarray
    u_ref: np.ndarray
    fb_ref: np.ndarray
    rtt_est: np.ndarray
    rtt_ref: np.ndarray
    rtt_true: np.ndarray
    status: np.ndarray
    trace_t: np.ndarray
    trace_speed: np.ndarray
    trace_duty: np.ndarray
    counters: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)


def _check_config(cfg: SimConfig) -> None:
    if not isinstance(cfg.design, dict) or "ts" not in cfg.design:
        raise WncsError("SimConfig.design must be a design dict (design.json, from `wncs design`)")
    load_board(cfg.board)  # one line naming the known boards, or the bad board file
    ControllerKind.parse(cfg.controller, "controller", EMULATED_CONTROLLERS)
    d = cfg.duration
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d <= 0 or d > 1e6:
        raise WncsError(f"duration must be a number of seconds in (0, 1e6] (got {d!r})")
    for name in ("motor_noise", "deadzone"):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise WncsError(f"{name} must be a finite number >= 0 (got {v!r})")
    if cfg.setpoint is not None:
        sp = cfg.setpoint
        ok = isinstance(sp, (list, tuple)) and sp and all(
            isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, (int, float)) and math.isfinite(x) for x in p)
            for p in sp)
        if not ok or any(b[0] <= a[0] for a, b in zip(sp, sp[1:])) or sp[0][0] < 0:
            raise WncsError("setpoint must be a list of [t_s, rps] pairs with increasing t_s >= 0, e.g. [[0, 100], [4, 150]]")


def _decode(frames: np.ndarray, name: str) -> dict:
    m = PROTOCOL.message(name)
    sel = frames[frames["id"] == m.id]
    out = {"t_ms": sel["t_ms"].astype(np.int64), "loop": sel["loop"].astype(np.int64)}
    pl = sel["payload"].astype(np.int64)
    for f, off in m.offsets():
        v = np.zeros(len(sel), dtype=np.int64)
        for b in range(f.size):
            v |= pl[:, off + b] << (8 * b)
        out[f.name] = v
    return out


def _parse_log(text: str, role: str) -> np.ndarray:
    fields = log_fields(role)
    rows = []
    for line in text.splitlines():
        if not line:
            continue
        if line.startswith("#"):
            hdr = parse_log_header(line)
            if hdr is None or hdr[0] != role:
                raise WncsError(f"the {role} node logged an unexpected header {line!r}; regenerate its sources")
            continue
        rows.append(line)
    if not rows:
        return np.zeros((0, len(fields)), dtype=np.int64)
    arr = np.array(",".join(rows).split(","), dtype=np.int64)
    if arr.size != len(rows) * len(fields):
        raise WncsError(f"the {role} node's log has lines with other than {len(fields)} fields")
    return arr.reshape(len(rows), len(fields))


def _match(accepted_samples: np.ndarray, frame_samples: np.ndarray) -> np.ndarray:
    """Index into the frames of each accepted sample (greedy, in order)."""
    idx = np.empty(len(accepted_samples), dtype=np.int64)
    fs = frame_samples.tolist()
    j, nf = 0, len(fs)
    for i, s in enumerate(accepted_samples.tolist()):
        while j < nf and fs[j] != s:
            j += 1
        if j >= nf:
            raise WncsError("internal: a logged controller sample has no matching frame (host layer out of step)")
        idx[i] = j
        j += 1
    return idx


def simulate(cfg: SimConfig) -> SimResult:
    """Run one closed loop of the generated firmware on the host (see the module docstring).

    Raises
    ------
    WncsError
        Bad configuration, a design the generator rejects, or no host compiler.
    """
    _check_config(cfg)
    design = dict(cfg.design)
    if cfg.setpoint is not None:
        design["setpoint"] = dict(design.get("setpoint", {}), profile=[[float(t), float(r)] for t, r in cfg.setpoint])
    wall0 = time.perf_counter()
    bdir = cfg.build_dir
    kind = ControllerKind(cfg.controller)
    wired = kind is ControllerKind.WIRED
    ts = float(design["ts"])
    ts_ms = int(round(ts * 1000))
    if wired:
        src = generate_sources(design, cfg.board, Role.WIRED, ControllerKind.PI, build_dir=bdir)
        libs = [build_node(src, bdir)]
    else:
        psrc = generate_sources(design, cfg.board, Role.PLANT, build_dir=bdir)
        csrc = generate_sources(design, cfg.board, Role.CONTROLLER, kind,
                                cfg.delay_model if kind.predictor else None,
                                cfg.delay if kind.fixed_delay else None, build_dir=bdir)
        libs = [build_node(psrc, bdir), build_node(csrc, bdir)]
    wall_build = time.perf_counter() - wall0
    motor = FastMotor(design["plant"]["num"], design["plant"]["den"], slots=int(design["sensor"]["slots"]),
                      noise_std=float(cfg.motor_noise), deadzone=float(cfg.deadzone), seed=cfg.seed)
    nodes = [Node(p) for p in libs]
    try:
        t1 = time.perf_counter()
        if wired:
            raw = _run_wired(nodes[0], motor, cfg, ts_ms)
        else:
            raw = _run_network(nodes[0], nodes[1], motor, cfg, design, ts_ms)
        wall_run = time.perf_counter() - t1
        res = _assemble(raw, cfg, design, nodes, ts_ms)
    finally:
        for n in nodes:
            n.close()
    res.meta.update({
        "board": cfg.board, "controller": cfg.controller, "duration_s": float(cfg.duration),
        "wall_build_s": wall_build, "wall_run_s": wall_run,
        "realtime_factor": float(cfg.duration) / wall_run if wall_run > 0 else math.inf,
        "wall_total_s": time.perf_counter() - wall0,
    })
    return res


def _run_wired(node: Node, motor: FastMotor, cfg: SimConfig, ts_ms: int) -> dict:
    pwm_max = node.pwm_max
    scale = MODEL_FULL_SCALE / pwm_max
    node.setup(0)
    t_end = int(round(cfg.duration * 1000))
    tick_speed, tick_counts = [], []
    tr_t, tr_v, tr_u = [], [], []
    step = node._step
    pwm_state = node._pwm
    t_motor = 0.0
    k = ts_ms
    while k <= t_end:
        tt = k * 0.001
        motor.advance(tt - t_motor)
        t_motor = tt
        c = motor.read_encoder()
        tick_speed.append(motor.speed)
        tick_counts.append(c)
        if step(k, None, 0, c) & 0x10000:
            motor.set_duty(pwm_state[1] * scale)
        tr_t.append(tt)
        tr_v.append(motor.speed)
        tr_u.append(motor.u)
        k += ts_ms
    return {"single_board": True, "tick_speed": tick_speed, "tick_counts": tick_counts, "trace": (tr_t, tr_v, tr_u),
            "log": node.pop(_LOG_PORT).decode("ascii", "replace"), "pwm_max": pwm_max}


def _run_network(plant: Node, ctrl: Node, motor: FastMotor, cfg: SimConfig, design: dict, ts_ms: int) -> dict:
    net = network_from_spec(cfg.network, seed=cfg.seed, baud=float(design["link"]["baud"]))
    up, down = net.uplink, net.downlink
    pwm_max = plant.pwm_max
    scale = MODEL_FULL_SCALE / pwm_max
    plant.capture(_LOG_PORT, False)
    plant.setup(0)
    ctrl.setup(0)
    t_end = int(round(cfg.duration * 1000))
    tick_speed = []
    ctrl_loop_ms = []
    tr_t, tr_v, tr_u = [], [], []
    pstep, cstep = plant._step, ctrl._step
    pchunks, cchunks = plant._chunks, ctrl._chunks
    pwm_state = plant._pwm
    clens = ctrl._lens
    cmv = memoryview(ctrl._tx).cast("B")
    up_next, down_next = up.next_arrival, down.next_arrival
    up_pop, down_pop = up.pop_until, down.pop_until
    up_send, down_send = up.send, down.send
    tick_append, loop_append = tick_speed.append, ctrl_loop_ms.append
    t_motor = 0.0
    k = ts_ms
    inf = math.inf
    ua = up_next()
    da = down_next()
    while True:
        tt = k * 0.001
        ua_ = inf if ua is None else ua
        da_ = inf if da is None else da
        if ua_ <= tt and ua_ <= da_:
            # controller node: sensor frame(s) arrive
            got = up_pop(ua_)
            data = got[0][1] if len(got) == 1 else b"".join(d for _, d in got)
            now = int(ua_ * 1000.0)
            n = cstep(now, data, len(data), -1) & 0xFFFF
            loop_append(now)
            if n:
                if n == 1:
                    down_send(ua_, bytes(cmv[:clens[0]]))
                else:
                    for chunk in cchunks(n):
                        down_send(ua_, chunk)
                da = down_next()
            ua = up_next()
        elif da_ <= tt:
            # plant node: control frame(s) arrive
            motor.advance(da_ - t_motor)
            t_motor = da_
            got = down_pop(da_)
            data = got[0][1] if len(got) == 1 else b"".join(d for _, d in got)
            n = pstep(int(da_ * 1000.0), data, len(data), -1)
            if n & 0xFFFF:
                for chunk in pchunks(n & 0xFFFF):
                    up_send(da_, chunk)
                ua = up_next()
            if n & 0x10000:
                motor.set_duty(pwm_state[1] * scale)
                tr_t.append(da_)
                tr_v.append(motor.speed)
                tr_u.append(motor.u)
            da = down_next()
        else:
            if k > t_end:
                break
            motor.advance(tt - t_motor)
            t_motor = tt
            c = motor.read_encoder()
            v = motor.speed
            tick_append(v)
            n = pstep(k, None, 0, c)
            if n & 0xFFFF:
                for chunk in pchunks(n & 0xFFFF):
                    up_send(tt, chunk)
                ua = up_next()
            if n & 0x10000:
                motor.set_duty(pwm_state[1] * scale)
            tr_t.append(tt)
            tr_v.append(v)
            tr_u.append(motor.u)
            n = cstep(k, None, 0, -1) & 0xFFFF
            loop_append(k)
            if n:
                for chunk in cchunks(n):
                    down_send(tt, chunk)
                da = down_next()
            k += ts_ms
    return {"single_board": False, "net": net, "tick_speed": tick_speed, "ctrl_loop_ms": ctrl_loop_ms,
            "trace": (tr_t, tr_v, tr_u), "log": ctrl.pop(_LOG_PORT).decode("ascii", "replace"),
            "pwm_max": pwm_max}


def _assemble(raw: dict, cfg: SimConfig, design: dict, nodes: list, ts_ms: int) -> SimResult:
    pwm_max = raw["pwm_max"]
    scale = MODEL_FULL_SCALE / pwm_max
    tick_speed = np.asarray(raw["tick_speed"], dtype=float)
    tr = raw["trace"]
    trace = (np.asarray(tr[0], float), np.asarray(tr[1], float), np.asarray(tr[2], float))
    nan = np.nan
    if raw["single_board"]:
        log = _parse_log(raw["log"], Role.WIRED)   # t_ms, sample, setpoint_crps, speed_crps, duty
        n = len(log)
        t_ms = log[:, 0]
        k = (t_ms // ts_ms) - 1
        duty_b = log[:, 4]
        duty_ref_b = np.full(n, -1, dtype=np.int64)
        duty_ref = np.full(n, nan)
        u_ref = np.full(n, nan)
        if cfg.reference:
            ref = ReferenceController(design, ControllerKind.WIRED, board=cfg.board)
            counts = raw["tick_counts"]
            out = []
            for kk, tm in zip(k.tolist(), t_ms.tolist()):
                out.append((ref.on_tick(counts[kk], tm), ref.last["u"]))
            duty_ref_b = np.array([o[0] for o in out], dtype=np.int64)
            u_ref = np.array([o[1] for o in out], dtype=float)
            duty_ref = duty_ref_b * scale
        y = log[:, 3] / 100.0
        return SimResult(
            t=t_ms / 1000.0, sample=k, t_sample=(k + 1) * ts_ms / 1000.0, r=log[:, 2] / 100.0, y=y, fb=y,
            speed_true=tick_speed[k], duty=duty_b * scale, duty_ref=duty_ref, duty_board=duty_b,
            duty_ref_board=duty_ref_b, u_ref=u_ref, fb_ref=y if cfg.reference else np.full(n, nan), rtt_est=np.zeros(n), rtt_ref=np.full(n, nan), rtt_true=np.zeros(n),
            status=np.zeros(n, dtype=np.int64), trace_t=trace[0], trace_speed=trace[1], trace_duty=trace[2],
            counters={"samples": n, "sat_events": nodes[0].sat_events, "ticks_missed": nodes[0].ticks_missed},
            meta={"network": "wired (single board)", "pwm_max": pwm_max, "ts": ts_ms / 1000.0},
        )

    plant, ctrl = nodes
    net = raw["net"]
    log = _parse_log(raw["log"], Role.CONTROLLER)  # t_ms, sample, setpoint_crps, speed_crps, duty, rtt_ms, fb_crps
    n = len(log)
    frames = _decode(ctrl.frames(), "sensor")
    idx = _match(log[:, 1], frames["sample"])
    fr = {key: v[idx] for key, v in frames.items()}
    t_ms = log[:, 0]
    if not np.array_equal(fr["t_ms"], t_ms):
        raise WncsError("internal: controller log and link frames disagree on the sample times")
    # plant tick of each sample: k = s + 256 m, the latest with tick time (k + 1) Ts <= t
    s = log[:, 1]
    m = np.floor_divide(t_ms // ts_ms - 1 - s, 256)
    k = s + 256 * m
    up_log, down_log = net.uplink.log, net.downlink.log
    up_delay = np.array([rec.t_arrival - rec.t_send for rec in up_log])
    down_delay = np.array([rec.t_arrival - rec.t_send for rec in down_log])
    if len(down_delay) != n or len(up_delay) != len(tick_speed):
        raise WncsError("internal: frames sent do not match the samples (host layer out of step)")
    rtt_true = up_delay[k] + down_delay
    duty_b = log[:, 4]
    duty_ref_b = np.full(n, -1, dtype=np.int64)
    duty_ref = np.full(n, nan)
    rtt_ref = np.full(n, nan)
    u_ref = np.full(n, nan)
    fb_ref = np.full(n, nan)
    if cfg.reference:
        kind = ControllerKind(cfg.controller)
        ref = ReferenceController(design, kind, cfg.delay_model if kind.predictor else None,
                                  cfg.delay if kind.fixed_delay else None, board=cfg.board)
        loop_ms = raw["ctrl_loop_ms"]
        loops = fr["loop"].tolist()
        prev = 0
        out_d, out_r, out_u, out_f = [], [], [], []
        for i, (L, smp, cnt, echo, hold, st, tm) in enumerate(zip(
                loops, fr["sample"].tolist(), fr["counts"].tolist(), fr["echo"].tolist(), fr["hold_ms"].tolist(),
                fr["status"].tolist(), t_ms.tolist())):
            if L > prev and L >= 2:
                ref.on_loop(loop_ms[L - 2])   # the watchdog of the last loop() before this frame's
            prev = L
            out_d.append(ref.on_sensor(smp, cnt, echo, hold, st, tm))
            out_r.append(ref.last["tau_ms"])
            out_u.append(ref.last["u"])
            out_f.append(ref.last["y_fb"])
        u_ref = np.array(out_u, dtype=float)
        fb_ref = np.array(out_f, dtype=float)
        duty_ref_b = np.array(out_d, dtype=np.int64)
        duty_ref = duty_ref_b * scale
        rtt_ref = np.array(out_r, dtype=float) / 1000.0
    sensor = PROTOCOL.message("sensor")
    st_off = 2 + dict((f.name, o) for f, o in sensor.offsets())["status"]
    stopped_bit = PROTOCOL.bit("sensor", "status", "stopped")
    sent = np.frombuffer(b"".join(rec.sent for rec in up_log), dtype=np.uint8).reshape(-1, sensor.frame_len)
    stopped = int(np.count_nonzero(sent[:, st_off] & stopped_bit))
    cc, pc = ctrl.counters(), plant.counters()
    us, ds = net.uplink.stats, net.downlink.stats
    counters = {
        "samples": n,
        "ticks": int(len(tick_speed)),
        "frames_lost_up": us.frames_lost + us.frames_outage,
        "frames_lost_down": ds.frames_lost + ds.frames_outage,
        "frames_lost": us.frames_lost + us.frames_outage + ds.frames_lost + ds.frames_outage,
        "bits_flipped": us.bits_flipped + ds.bits_flipped,
        "bytes_dropped": us.bytes_dropped + ds.bytes_dropped,
        "controller_link": cc,
        "plant_link": pc,
        "controller_rejected": int(len(frames["sample"]) - n),
        "parser_errors": sum(c["bad_header"] + c["bad_crc"] for c in (cc, pc)) + int(len(frames["sample"]) - n),
        "stopped_samples": stopped,
        "sat_events_controller": ctrl.sat_events,
        "sat_events_plant": plant.sat_events,
    }
    return SimResult(
        t=t_ms / 1000.0, sample=k, t_sample=(k + 1) * ts_ms / 1000.0, r=log[:, 2] / 100.0, y=log[:, 3] / 100.0,
        fb=log[:, 6] / 100.0, speed_true=tick_speed[k], duty=duty_b * scale, duty_ref=duty_ref, duty_board=duty_b,
        duty_ref_board=duty_ref_b, u_ref=u_ref, fb_ref=fb_ref, rtt_est=log[:, 5] / 1000.0, rtt_ref=rtt_ref, rtt_true=rtt_true,
        status=fr["status"], trace_t=trace[0], trace_speed=trace[1], trace_duty=trace[2], counters=counters,
        meta={"network": net.describe(), "pwm_max": pwm_max, "ts": ts_ms / 1000.0,
              "outages": ([list(iv) for iv in net.uplink.outage.intervals_until(float(cfg.duration))]
                          if getattr(net.uplink, "outage", None) is not None else [])},
    )
