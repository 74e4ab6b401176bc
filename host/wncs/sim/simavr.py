"""The real Uno firmware on a model of the real chip: both generated ELFs in simavr, in closed loop.

The host emulator (:mod:`wncs.sim.emulator`) compiles the generated C for the host and replaces the
board layer. Here nothing is replaced: the plant and controller projects are generated for the Uno
and built exactly as for the board (:func:`wncs.firmware.toolchain.build_avr_project`: avr-gcc, the
Arduino AVR core, LTO), and each ELF runs on simavr's ATmega328P at 16 MHz. A small C harness
(``firmware/simavr/wncs_simavr.c``, compiled against Debian's ``libsimavr-dev`` on first use and
cached) wires the chip to the outside; this module drives two of them from Python through ctypes
in lock-step with the motor model (:class:`wncs.sim.motor.Motor`) and the link model
(:mod:`wncs.sim.network`):

* **encoder**: the motor's angle over each step of the lock-step (1 ms) is interpolated linearly
  between the exact zero-order-hold states at the step's ends (the speed changes by at most
  ~1 rps within 1 ms, so an edge moves by < 0.01 slot) and every slot crossing becomes a 20 us
  pulse on INT0 (PD2) at its cycle; the firmware's INT0 ISR counts them, its Timer2 ISR takes the
  sample;
* **PWM**: simavr does not model OC1A in the phase-correct PWM mode analogWrite uses, so the
  harness reads the duty from TCCR1A/OCR1A/PORTB1 after every instruction and stops the plant chip
  at each change, when the motor takes the new duty (the chip's double-buffered OCR1A takes it at
  the next PWM TOP, <= 2 ms later: well inside the motor's 257 ms time constant);
* **link**: every UART byte the firmware writes is recorded at its cycle; a burst (bytes written
  back to back) is one frame, handed to :meth:`wncs.sim.network.Channel.send` at its first byte's
  time; the frame's delivered bytes enter the other chip's USART0 at the cycles their stop bits end
  (``t_arrival`` is the last byte's; the bytes before it are one byte time apart), so the
  firmware's RX ISR, its 32-byte ring buffer and its parser see the link's real timing. A byte that
  ends while two received bytes are unread is a hardware overrun (counted);
* **log**: the controller's SoftwareSerial log (TX only, pin 11) is decoded from the port register
  as a 115200-baud UART; it is the same CSV the host emulator parses, so the result is assembled
  the same way and gives the same metrics (:func:`wncs.sim.scenarios.evaluate`).

simavr's limits met on the way, and what the harness does about them, are in
``docs/simavr.md``.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wncs.assets import runtime_dir
from wncs.errors import WncsError
from wncs.firmware.boards import load_board
from wncs.firmware.manifest import load_manifest, log_spec_of
from wncs.firmware.protocol import PROTOCOL, protocol_for
from wncs.firmware.toolchain import build_avr_project, toolchain_available
from wncs.registry import FIRMWARE_CONTROLLERS, ControllerKind, Role
from wncs.sim.cosim import check_config
from wncs.sim.motor import Motor
from wncs.sim.network import network_from_spec
from wncs.sim.sensorfault import parse_fault, stop_time
from wncs.sim.simresult import status_fault_counters
from wncs.sim.nodebuild import default_build_dir, generate_sources
from wncs.sim.simresult import SimResult, parse_log, step_time_counters

__all__ = [
    "HARNESS_SOURCE",
    "F_CPU",
    "COUNTERS",
    "simavr_available",
    "build_harness",
    "elf_symbols",
    "elf_labels",
    "AvrChip",
    "build_uno_node",
    "simulate_simavr",
    "mark_controller_step",
    "mark_control_law",
]

#: The harness's C source (shipped with the runtime).
HARNESS_SOURCE = runtime_dir() / "simavr" / "wncs_simavr.c"
#: The Uno's clock, Hz.
F_CPU = 16_000_000
#: Names of :meth:`AvrChip.counters` (the order of ``ws_counters`` in the harness).
COUNTERS = ("rx_pushed", "rx_raised", "rx_overruns", "rx_fifo_max", "enc_edges", "resets", "last_reset_cycle",
            "last_mcusr", "main_cycles", "log_framing_errors", "isr_depth", "traps")

_ABI = 1
_VECTORS = 26
_STOP_PWM = 1
_RUN_RESET = 2
_CAP = 8192
#: data-space addresses of the Uno's port output registers: Arduino pins 0-7 on PORTD, 8-13 on PORTB
_PORTD, _PORTB = 0x2B, 0x25


def _pkg_flags() -> list[str] | None:
    if shutil.which("pkg-config") is None:
        return None
    r = subprocess.run(["pkg-config", "--cflags", "--libs", "simavr"], capture_output=True, text=True)
    return r.stdout.split() if r.returncode == 0 else None


def simavr_available() -> bool:
    """True if the harness can be built: gcc, pkg-config and libsimavr-dev (headers and library)."""
    flags = _pkg_flags()
    if shutil.which("gcc") is None or flags is None:
        return False
    inc = [f[2:] for f in flags if f.startswith("-I")]
    return any((Path(d) / "sim_avr.h").is_file() for d in inc)


def _default_build_dir() -> Path:
    return default_build_dir()


def build_harness(build_dir: str | os.PathLike | None = None) -> Path:
    """Compile the simavr harness into a shared library (cached by the hash of its source and flags).

    Raises
    ------
    WncsError
        No gcc / pkg-config / libsimavr-dev (``scripts/setup.sh`` installs them), or a compile error.
    """
    flags = _pkg_flags()
    if shutil.which("gcc") is None or flags is None or not simavr_available():
        raise WncsError("the simavr co-simulation needs gcc, pkg-config and Debian's libsimavr-dev and libelf-dev; "
                        "run scripts/setup.sh (apt-get install libsimavr-dev libelf-dev pkg-config)")
    src = HARNESS_SOURCE.read_bytes()
    cmd_flags = ["-O2", "-fPIC", "-shared", "-Wall", "-Werror"]
    libs = flags + ["-lelf"]
    cc = subprocess.run(["gcc", "-dumpfullversion", "-dumpmachine"], capture_output=True, text=True).stdout
    key = hashlib.sha256(src + " ".join(cmd_flags + libs).encode() + cc.encode()).hexdigest()[:20]
    root = Path(build_dir or _default_build_dir()) / "simavr"
    so = root / key / "wncs_simavr.so"
    if so.is_file():
        return so
    so.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=so.parent)
    os.close(fd)
    r = subprocess.run(["gcc", *cmd_flags, "-o", tmp, str(HARNESS_SOURCE), *libs], capture_output=True, text=True)
    if r.returncode != 0:
        os.unlink(tmp)
        first = next((l for l in r.stderr.splitlines() if "error" in l), r.stderr.strip()[:200])
        raise WncsError(f"building the simavr harness failed: {first}")
    os.replace(tmp, so)
    return so


def elf_symbols(elf: str | os.PathLike) -> dict[str, tuple[int, int]]:
    """Text symbols of an AVR ELF: name -> (byte address, size), from ``avr-nm``."""
    r = subprocess.run(["avr-nm", "-S", "-C", "--defined-only", str(elf)], capture_output=True, text=True)
    if r.returncode != 0:
        raise WncsError(f"avr-nm {elf} failed: {r.stderr.strip()[:200]}")
    out = {}
    for line in r.stdout.splitlines():
        m = re.match(r"([0-9a-f]+) ([0-9a-f]+) [TtWw] (.+)$", line)
        if m:
            out.setdefault(m.group(3), (int(m.group(1), 16), int(m.group(2), 16)))
    return out


def elf_labels(elf: str | os.PathLike, prefixes) -> dict[str, int]:
    """Code labels of an AVR ELF whose names start with one of ``prefixes``: name -> byte address.

    Assembler labels (``asm("name_%=:")``) are local symbols without a size, which
    :func:`elf_symbols` leaves out.
    """
    r = subprocess.run(["avr-nm", "--defined-only", str(elf)], capture_output=True, text=True)
    if r.returncode != 0:
        raise WncsError(f"avr-nm {elf} failed: {r.stderr.strip()[:200]}")
    prefixes = tuple(prefixes)
    out = {}
    for line in r.stdout.splitlines():
        m = re.match(r"([0-9a-f]+) [Tt] (\S+)$", line)
        if m and m.group(2).startswith(prefixes):
            out[m.group(2)] = int(m.group(1), 16)
    return out


def _pin_register(pin: int) -> tuple[int, int]:
    """(data-space address of the PORT register, bit) of an Uno digital pin."""
    if not isinstance(pin, int) or not 0 <= pin <= 13:
        raise WncsError(f"pin {pin!r} is not an Uno digital pin 0..13")
    return (_PORTD, pin) if pin < 8 else (_PORTB, pin - 8)


class AvrChip:
    """One simulated ATmega328P running an ELF, through the harness (see ``wncs_simavr.c``).

    Parameters
    ----------
    elf : path
    library : path, optional
        The harness from :func:`build_harness` (built if omitted).
    """

    def __init__(self, elf: str | os.PathLike, library: str | os.PathLike | None = None):
        lib = ctypes.CDLL(str(library or build_harness()))
        if lib.ws_abi() != _ABI:
            raise WncsError(f"{library}: harness ABI mismatch; delete its build folder")
        p, u8, u16, u32, u64, i32 = (ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32,
                                     ctypes.c_uint64, ctypes.c_int32)
        lib.ws_open.restype = p
        lib.ws_open.argtypes = [ctypes.c_char_p, u32]
        lib.ws_close.argtypes = [p]
        lib.ws_run.argtypes = [p, u64, ctypes.c_int]
        lib.ws_cycle.argtypes = [p]
        lib.ws_cycle.restype = u64
        lib.ws_pc.argtypes = [p]
        lib.ws_pc.restype = u32
        lib.ws_pwm_now.argtypes = [p]
        lib.ws_pwm_now.restype = i32
        lib.ws_rx_push.argtypes = [p, u64, u8]
        lib.ws_rx_pending.argtypes = [p]
        lib.ws_rx_pending.restype = u32
        for name in ("ws_tx_take", "ws_pwm_take", "ws_soft_take", "ws_prof_take"):
            f = getattr(lib, name)
            f.argtypes = [p, p, p, u32]
            f.restype = u32
        lib.ws_enc_push.argtypes = [p, u64]
        lib.ws_enc_width.argtypes = [p, u32]
        lib.ws_enc_clear.argtypes = [p]
        lib.ws_soft_config.argtypes = [p, u16, u8, u32]
        lib.ws_mark.argtypes = [p, u32, u8]
        lib.ws_peek.argtypes = [p, u16]
        lib.ws_peek.restype = u8
        lib.ws_poke.argtypes = [p, u16, u8]
        lib.ws_counters.argtypes = [p, p]
        lib.ws_isr_stats.argtypes = [p, p, p, p, p, p]
        lib.ws_hang.argtypes = [p, ctypes.c_int]
        lib.ws_hist.argtypes = [p, ctypes.c_int, p]
        lib.ws_hist.restype = u32
        self._lib = lib
        self.elf = Path(elf)
        if not self.elf.is_file():
            raise WncsError(f"{elf}: no such ELF; build the project first")
        # libsimavr prints its ELF loading and UART set-up on stdout: keep it off ours
        self._h = _quiet(lambda: lib.ws_open(str(self.elf).encode(), F_CPU))
        if not self._h:
            raise WncsError(f"simavr could not load {elf} (not an ATmega328P ELF?)")
        self._c = (ctypes.c_uint64 * _CAP)()
        self._v = (ctypes.c_uint32 * _CAP)()
        self._run = lib.ws_run
        self._booted = False
        self.symbols = elf_symbols(self.elf)

    # -- time
    @property
    def cycle(self) -> int:
        """Cycles since power-up."""
        return int(self._lib.ws_cycle(self._h))

    @property
    def pc(self) -> int:
        """Byte address of the next instruction."""
        return int(self._lib.ws_pc(self._h))

    def run_until(self, cycle: int, stop_on_pwm: bool = False) -> int:
        """Run to ``cycle`` (or to the instruction that changed the PWM duty); the harness's code."""
        call = lambda: self._run(self._h, int(cycle), _STOP_PWM if stop_on_pwm else 0)  # noqa: E731
        rc = call() if self._booted else _quiet(call)  # the UART set-up in setup() prints on stdout
        self._booted = self._booted or self.cycle > F_CPU // 10
        if rc < 0:
            raise WncsError(f"{self.elf.name}: the simulated AVR stopped or crashed at cycle {self.cycle}")
        return rc

    # -- link
    def push_rx(self, data: bytes, end_cycles) -> None:
        """Queue link bytes, each with the cycle at which its stop bit ends."""
        for b, c in zip(data, end_cycles):
            if self._lib.ws_rx_push(self._h, int(c), b) != 0:
                raise WncsError("simavr harness: the link RX queue is full")

    def _take(self, fn) -> tuple[np.ndarray, np.ndarray]:
        cs, vs = [], []
        while True:
            n = fn(self._h, self._c, self._v, _CAP)
            cs.append(np.frombuffer(self._c, dtype=np.uint64, count=n).copy())
            vs.append(np.frombuffer(self._v, dtype=np.uint32, count=n).copy())
            if n < _CAP:
                break
        return np.concatenate(cs).astype(np.int64), np.concatenate(vs).astype(np.int64)

    def take_tx(self):
        """(cycles, bytes) the firmware wrote to UDR0 since the last call."""
        return self._take(self._lib.ws_tx_take)

    def take_pwm(self):
        """(cycles, duty) of every change of the effective pin-9 duty (0..255; -1 pin not an output)."""
        return self._take(self._lib.ws_pwm_take)

    def take_log(self):
        """(start-bit cycles, bytes) decoded from the soft log pin."""
        return self._take(self._lib.ws_soft_take)

    def take_profile(self):
        """(start cycle, main-context cycles) of every start..stop interval of the profiler."""
        return self._take(self._lib.ws_prof_take)

    @property
    def pwm(self) -> int:
        """The effective duty now (0..255, -1 pin not an output, -2 never looked at)."""
        return int(self._lib.ws_pwm_now(self._h))

    # -- encoder
    def set_edge_width(self, cycles: int) -> None:
        """The width of each encoder pulse on INT0 (default 20 us): a pulse waits for the last one to end."""
        self._lib.ws_enc_width(self._h, int(cycles))

    def push_edges(self, cycles) -> None:
        """Rising edges on INT0 (PD2) at these cycles (ascending)."""
        for c in cycles:
            if self._lib.ws_enc_push(self._h, int(c)) != 0:
                raise WncsError("simavr harness: the encoder queue is full")

    def clear_edges(self) -> None:
        """Forget the queued edges not raised yet."""
        self._lib.ws_enc_clear(self._h)

    # -- instrumentation
    def log_pin(self, pin: int, baud: float) -> None:
        """Decode a SoftwareSerial TX pin as an 8N1 UART at ``baud``."""
        addr, bit = _pin_register(pin)
        self._lib.ws_soft_config(self._h, addr, bit, int(round(F_CPU / float(baud))))

    def mark(self, address: int, start: bool) -> None:
        """A profiler start (``True``) or stop address (byte address of an instruction)."""
        if self._lib.ws_mark(self._h, int(address), 1 if start else 2) != 0:
            raise WncsError(f"profiler address {address:#x} is outside the flash")

    def trap(self, address: int) -> None:
        """Count entries into ``address`` inside profiled intervals (``counters()["traps"]``)."""
        if self._lib.ws_mark(self._h, int(address), 4) != 0:
            raise WncsError(f"profiler address {address:#x} is outside the flash")

    def peek(self, addr: int) -> int:
        """A byte of the data space (registers, I/O, SRAM)."""
        return int(self._lib.ws_peek(self._h, int(addr)))

    def counters(self) -> dict:
        """The harness's counters (:data:`COUNTERS`)."""
        arr = (ctypes.c_uint64 * 16)()
        self._lib.ws_counters(self._h, arr)
        return dict(zip(COUNTERS, map(int, arr)))

    def isr_stats(self) -> dict:
        """Per interrupt vector number: (entries, total cycles, max cycles of one entry, cycle of the
        first entry, cycle of the last entry)."""
        n = (ctypes.c_uint32 * _VECTORS)()
        t, m, f, la = ((ctypes.c_uint64 * _VECTORS)() for _ in range(4))
        self._lib.ws_isr_stats(self._h, n, t, m, f, la)
        return {v: (int(n[v]), int(t[v]), int(m[v]), int(f[v]), int(la[v])) for v in range(_VECTORS) if n[v]}

    def histogram(self, start: bool = False) -> dict[str, int]:
        """Cycles of the profiled intervals per function (``start=True`` switches the histogram on)."""
        if start:
            self._lib.ws_hist(self._h, 1, None)
            return {}
        h = self.instruction_cycles()
        out: dict[str, int] = {}
        spans = sorted((a, a + max(sz, 2), name) for name, (a, sz) in self.symbols.items())
        for word in np.flatnonzero(h):
            addr = int(word) * 2
            name = next((nm for a, e, nm in spans if a <= addr < e), f"?{addr:#x}")
            out[name] = out.get(name, 0) + int(h[word])
        return dict(sorted(out.items(), key=lambda kv: -kv[1]))

    def instruction_cycles(self) -> np.ndarray:
        """Cycles of the profiled intervals per instruction word (index = byte address / 2), since
        ``histogram(start=True)``."""
        n = self._lib.ws_hist(self._h, 0, None)
        buf = (ctypes.c_uint32 * n)()
        self._lib.ws_hist(self._h, 0, buf)
        return np.frombuffer(buf, dtype=np.uint32).astype(np.int64)

    def hang(self, on: bool = True) -> None:
        """Freeze the main context at its next instruction (interrupts still run) until a reset:
        a firmware stuck in a loop, for the watchdog test."""
        self._lib.ws_hang(self._h, 1 if on else 0)

    def data_symbol(self, name: str) -> int:
        """Data-space address of a global variable (``avr-nm``'s 0x800000-based address, less the offset)."""
        r = subprocess.run(["avr-nm", "-C", str(self.elf)], capture_output=True, text=True)
        for line in r.stdout.splitlines():
            parts = line.split(maxsplit=2)
            if len(parts) == 3 and (parts[2] == name or parts[2].startswith(name + ".")) and parts[1] in "BbDd":
                return int(parts[0], 16) - 0x800000
        raise WncsError(f"{self.elf.name} has no global {name!r}")

    def close(self) -> None:
        """Free the simulated chip."""
        h, self._h = getattr(self, "_h", None), None
        if h:
            self._lib.ws_close(h)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _quiet(fn):
    """Call ``fn`` with the process's stdout (fd 1) sent to /dev/null (libsimavr's printf chatter)."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        return fn()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


# ============================================================================ build the nodes


def build_uno_node(design: dict, role: str, controller: str | None = None, delay_model: str | None = None,
                   delay: float | None = None, build_dir: str | os.PathLike | None = None):
    """Generate a node for the Uno and build it exactly as for the board; (project folder, AvrBuild).

    Cached: the ELF is rebuilt only when the generated files change.
    """
    if not toolchain_available("avr-gcc"):
        raise WncsError("the simavr co-simulation needs avr-gcc and the Arduino AVR core; run scripts/setup.sh")
    bdir = Path(build_dir or _default_build_dir())
    proj = generate_sources(design, "uno", role, controller, delay_model, delay, build_dir=bdir)
    return proj, build_avr_project(proj, bdir / "avr")


# ============================================================================ co-simulation


@dataclass
class _Burst:
    """UART bytes written back to back by one chip: one frame for the link model."""

    t0: float
    data: bytearray
    last: int


class _Link:
    """One direction: bursts of the sender -> Channel -> byte arrivals at the receiver."""

    def __init__(self, channel, receiver: AvrChip, gap_cycles: int):
        self.ch = channel
        self.rx = receiver
        self.gap = gap_cycles
        self.burst: _Burst | None = None
        self.sent_cycles: list[int] = []   # first-byte cycle of every frame sent
        self.late_bytes = 0
        self.tb = channel.bits_per_byte / channel.baud

    def feed(self, cycles, values, now_cycle: int) -> None:
        for c, v in zip(cycles.tolist(), values.tolist()):
            b = self.burst
            if b is not None and c - b.last > self.gap:
                self._flush()
                b = None
            if b is None:
                self.burst = _Burst(c / F_CPU, bytearray([v]), c)
                self.sent_cycles.append(c)
            else:
                b.data.append(v)
                b.last = c
        if self.burst is not None and now_cycle - self.burst.last > self.gap:
            self._flush()

    def _flush(self) -> None:
        b, self.burst = self.burst, None
        rec = self.ch.send(b.t0, bytes(b.data))
        self.ch.pop_until(math.inf)  # the record has everything; keep the channel's queue empty
        if rec.delivered:
            n = len(rec.delivered)
            ends = [round((rec.t_arrival - (n - 1 - i) * self.tb) * F_CPU) for i in range(n)]
            now = self.rx.cycle
            self.late_bytes += sum(1 for e in ends if e < now)
            self.rx.push_rx(rec.delivered, ends)


class _Encoder:
    """The motor's slot crossings as INT0 edges (see the module docstring)."""

    def __init__(self, motor, chip: AvrChip, fault=None, seed: int = 0):
        self.motor = motor
        self.chip = chip
        self.slots = motor.slots
        self.pos = 0.0   # total slot edges passed (continuous)
        self.fault = fault   # wncs.sim.sensorfault.SensorFault or None
        self.rng = np.random.default_rng(seed)

    def plan(self, t_b: float) -> tuple:
        """Queue the edges from the motor's time to t_b for the duty held now; the state at t_b."""
        m = self.motor
        t_a = m.time
        if t_b <= t_a:  # the chip stopped past the step's end: nothing to plan
            return (list(m._w), m.theta, m.time), self.pos
        saved = (list(m._w), m.theta, m.time)
        th0 = m.theta
        m.advance(t_b - t_a)
        end = (list(m._w), m.theta, m.time)
        m._w, m.theta, m.time = saved
        p0 = self.pos
        p1 = p0 + (end[1] - th0) * self.slots
        edges = []
        if p1 > p0:
            k0, k1 = math.floor(p0) + 1, math.floor(p1)
            if k1 >= k0:
                span = (t_b - t_a) / (p1 - p0)
                edges = [round((t_a + (k - p0) * span) * F_CPU) for k in range(k0, k1 + 1)]
        f = self.fault
        if f is not None:
            a, b = round(f.start_s * F_CPU), round(min(f.end_s, 1e6) * F_CPU)
            if f.kind == "emi":   # noise edges at RATE per second within the fault, beside the motor's
                lo, hi = max(round(t_a * F_CPU), a), min(round(t_b * F_CPU), b)
                n = int(self.rng.poisson(f.rate * (hi - lo) / F_CPU)) if hi > lo else 0
                edges = sorted(edges + [int(x) for x in self.rng.integers(lo, hi, n)]) if n else edges
            else:                 # cut, stuck high or low, blocked rotor: no edge on the pin
                edges = [c for c in edges if not a <= c < b]
        if edges:
            self.chip.push_edges(edges)
        return end, p1

    def commit(self, end, p1) -> None:
        m = self.motor
        m._w, m.theta, m.time = end
        self.pos = p1
        f = self.fault
        if f is not None and f.kind == "stall" and f.start_s <= m.time < f.end_s:
            m.block()

    def advance_to(self, t_c: float) -> None:
        """Move the real motor to t_c (a duty change there); the edges queued before t_c stand."""
        m = self.motor
        if t_c <= m.time:
            return
        th0 = m.theta
        m.advance(t_c - m.time)
        self.pos += (m.theta - th0) * self.slots


def simulate_simavr(cfg, quantum_s: float = 0.001):
    """:func:`wncs.sim.cosim.simulate` with both Uno nodes on simavr (see the module docstring).

    Parameters
    ----------
    cfg : wncs.sim.cosim.SimConfig
        ``board`` must be ``uno`` (the simulated chip is the ATmega328P); ``controller`` one of
        ``pi``, ``smith``, ``adaptive-smith``; ``motor_noise`` 0.
    quantum_s : float
        Lock-step interval (s): both chips run this long between exchanges with the models.

    Returns
    -------
    wncs.sim.simresult.SimResult
        As the host emulator's, ``meta["hil"] = "simavr"``; ``counters["simavr"]`` has the
        harness's counters of both chips (overruns, late bytes, interrupt cycles).
    """
    check_config(cfg)
    if cfg.board != "uno":
        raise WncsError(f"--hil simavr simulates the Uno's ATmega328P; use --board uno (got {cfg.board!r})")
    kind = ControllerKind.parse(cfg.controller, "controller")
    if kind is ControllerKind.WIRED:
        raise WncsError(f"--hil simavr runs the networked loop (plant and controller nodes); "
                        f"choose --controller {', '.join(FIRMWARE_CONTROLLERS[:-1])} or {FIRMWARE_CONTROLLERS[-1]}")
    if cfg.motor_noise:
        raise WncsError("--hil simavr has no encoder noise model; leave motor_noise at 0")
    board = load_board("uno")
    if board["pins"]["encoder"] != 2 or board["pins"]["pwm"] != 9:
        raise WncsError("the simavr harness wires the encoder to pin 2 (INT0) and reads the PWM of pin 9 (OC1A)")
    design = dict(cfg.design)
    if cfg.setpoint is not None:
        design["setpoint"] = dict(design.get("setpoint", {}), profile=[[float(t), float(r)] for t, r in cfg.setpoint])
    wall0 = time.perf_counter()
    _, pbuild = build_uno_node(design, Role.PLANT, build_dir=cfg.build_dir)
    cproj, cbuild = build_uno_node(design, Role.CONTROLLER, kind, cfg.delay_model if kind.predictor else None,
                                   cfg.delay if kind.fixed_delay else None, build_dir=cfg.build_dir)
    log_spec = log_spec_of(load_manifest(cproj))  # the controller's log columns, by name
    lib = build_harness(cfg.build_dir)
    wall_build = time.perf_counter() - wall0
    ts_ms = int(round(float(design["ts"]) * 1000))
    motor = Motor(design["plant"]["num"], design["plant"]["den"], slots=int(design["sensor"]["slots"]),
                  deadzone=float(cfg.deadzone), seed=cfg.seed)
    net = network_from_spec(cfg.network, seed=cfg.seed, baud=float(design["link"]["baud"]))
    plant, ctrl = AvrChip(pbuild.elf, lib), AvrChip(cbuild.elf, lib)
    try:
        ctrl.log_pin(int(board["log"]["soft_tx_pin"]), float(board["log"]["baud"]))
        t1 = time.perf_counter()
        raw = _run(plant, ctrl, motor, net, cfg, quantum_s)
        wall_run = time.perf_counter() - t1
        res = _assemble(raw, cfg, design, net, ts_ms, log_spec)
        if cfg.motor_fault:
            res.meta["motor_fault"] = {"spec": cfg.motor_fault,
                                       "stop_s": stop_time(raw["pwm_writes"], parse_fault(cfg.motor_fault).start_s)}
        res.counters["simavr"] = {"plant": dict(plant.counters(), late_bytes=raw["late"][0], isr=plant.isr_stats()),
                                  "controller": dict(ctrl.counters(), late_bytes=raw["late"][1],
                                                     isr=ctrl.isr_stats())}
    finally:
        plant.close()
        ctrl.close()
    res.meta.update({
        "board": "uno", "hil": "simavr", "controller": cfg.controller, "duration_s": float(cfg.duration),
        "wall_build_s": wall_build, "wall_run_s": wall_run,
        "realtime_factor": float(cfg.duration) / wall_run if wall_run > 0 else math.inf,
        "wall_total_s": time.perf_counter() - wall0,
        "flash_bytes": {"plant": pbuild.flash, "controller": cbuild.flash},
    })
    return res


def _run(plant: AvrChip, ctrl: AvrChip, motor, net, cfg, quantum_s: float) -> dict:
    q = max(1, int(round(quantum_s * F_CPU)))
    end = int(round(float(cfg.duration) * F_CPU)) + q
    gap = 3 * 1500  # cycles: bytes of one write() leave ~1,500 cycles apart (simavr's byte time)
    up = _Link(net.uplink, ctrl, gap)
    down = _Link(net.downlink, plant, gap)
    enc = _Encoder(motor, plant, parse_fault(cfg.motor_fault) if cfg.motor_fault else None, cfg.seed)
    tr_t, tr_v, tr_u = [], [], []
    pwm_writes = []
    tick_speed = []
    log = bytearray()
    c = 0
    while c < end:
        cb = c + q
        # plant: the encoder edges of this step for the duty held; stop at each duty change
        plan = enc.plan(cb / F_CPU)
        while True:
            rc = plant.run_until(cb, stop_on_pwm=True)
            if rc != 1:
                break
            cc = plant.cycle
            t_c = cc / F_CPU
            plant.clear_edges()
            enc.advance_to(t_c)
            motor.set_duty(max(plant.pwm, 0) * 255.0 / 255.0)
            pwm_writes.append((t_c, max(plant.pwm, 0)))
            tr_t.append(t_c)
            tr_v.append(motor.speed)
            tr_u.append(motor.u)
            plan = enc.plan(cb / F_CPU)
        enc.commit(*plan)
        ctrl.run_until(cb)
        pc, pv = plant.take_tx()
        n_before = len(up.sent_cycles)
        up.feed(pc, pv, cb)
        if len(up.sent_cycles) > n_before:
            # speed at each sensor frame's first byte (the tick's sample just taken)
            for _ in range(len(up.sent_cycles) - n_before):
                tick_speed.append(motor.speed)
        cc_, cv = ctrl.take_tx()
        down.feed(cc_, cv, cb)
        _, lv = ctrl.take_log()
        if lv.size:
            log.extend(lv.astype(np.uint8).tobytes())
        c = cb
    text = log[:log.rfind(b"\n") + 1].decode("ascii", "replace")  # a line cut by the end of the run is dropped
    return {"tick_speed": tick_speed, "trace": (tr_t, tr_v, tr_u), "log": text,
            "late": (down.late_bytes, up.late_bytes), "pwm_writes": pwm_writes}


def _assemble(raw: dict, cfg, design: dict, net, ts_ms: int, log_spec: tuple):
    log, val = parse_log(raw["log"], log_spec, Role.CONTROLLER)  # columns by name, and in their units
    up_log, down_log = net.uplink.log, net.downlink.log
    n = min(len(log["t_ms"]), len(down_log))
    log = {k: v[:n] for k, v in log.items()}
    val = {k: v[:n] for k, v in val.items()}
    t_ms = log["t_ms"]
    s = log["sample"]
    m = np.floor_divide(t_ms // ts_ms - 1 - s, 256)
    k = s + 256 * m
    tick_speed = np.asarray(raw["tick_speed"], dtype=float)
    k = np.clip(k, 0, max(len(up_log) - 1, 0))
    # the tick of each row is the latest plant frame with that sample number sent before the row's time
    up_t = np.array([rec.t_send for rec in up_log])
    sensor = protocol_for(design).message("sensor")
    offs = dict((f.name, o) for f, o in sensor.offsets())
    data = b"".join(rec.sent for rec in up_log)
    data = data[:len(data) - len(data) % sensor.frame_len]  # a frame still on the wire at the end of the run
    sent = np.frombuffer(data, dtype=np.uint8).reshape(-1, sensor.frame_len)
    smp = sent[:, 2 + offs["sample"]].astype(np.int64)
    for i in range(n):
        j = int(k[i])
        while j > 0 and (smp[j] != s[i] or up_t[j] > t_ms[i] / 1000.0 + 1e-9):
            j -= 1
        k[i] = j
    up_delay = np.array([rec.t_arrival - rec.t_send for rec in up_log])
    down_delay = np.array([rec.t_arrival - rec.t_send for rec in down_log[:n]])
    rtt_true = up_delay[k] + down_delay
    st = sent[k, 2 + offs["status"]].astype(np.int64)
    stopped_bit = PROTOCOL.bit("sensor", "status", "stopped")
    us, ds = net.uplink.stats, net.downlink.stats
    nan = np.nan
    tr = raw["trace"]
    counters = {
        "samples": n,
        "ticks": int(len(up_log)),
        "frames_lost_up": us.frames_lost + us.frames_outage,
        "frames_lost_down": ds.frames_lost + ds.frames_outage,
        "frames_lost": us.frames_lost + us.frames_outage + ds.frames_lost + ds.frames_outage,
        "bits_flipped": us.bits_flipped + ds.bits_flipped,
        "bytes_dropped": us.bytes_dropped + ds.bytes_dropped,
        "stopped_samples": int(np.count_nonzero(sent[:, 2 + offs["status"]] & stopped_bit)),
        **status_fault_counters(sent[:, 2 + offs["status"]]),
    }
    counters.update(step_time_counters(log))   # the controller's own loop() time on the chip
    duty_b = log["duty"]
    return SimResult(
        t=val["t_s"], sample=k, t_sample=np.asarray(up_t[k] if len(up_t) else [], dtype=float),
        r=val["setpoint_rps"], y=val["speed_rps"], fb=val["fb_rps"], speed_true=tick_speed[k],
        duty=duty_b.astype(float), duty_ref=np.full(n, nan), duty_board=duty_b, duty_ref_board=np.full(n, -1),
        u_ref=np.full(n, nan), fb_ref=np.full(n, nan), rtt_est=val["rtt_s"], rtt_ref=np.full(n, nan),
        rtt_true=rtt_true, status=st, trace_t=np.asarray(tr[0], float), trace_speed=np.asarray(tr[1], float),
        trace_duty=np.asarray(tr[2], float), counters=counters,
        meta={"network": net.describe(), "pwm_max": 255, "ts": ts_ms / 1000.0,
              "outages": ([list(iv) for iv in net.uplink.outage.intervals_until(float(cfg.duration))]
                          if getattr(net.uplink, "outage", None) is not None else [])},
    )


def mark_controller_step(chip: AvrChip) -> None:
    """Profile the controller's per-frame work on the real sketch, log excluded.

    Each interval starts when the main context takes a link byte and stops when it is back to
    polling or enters the log's code. With the board layer's own link driver
    (``templates/boards/uno_link_uart.h.j2``: inline calls, no symbols) the marks are its zero-cost
    assembler labels: ``wncs_link_read_N`` (a read) starts, ``wncs_link_avail_N`` (an available())
    stops; with the core's driver, ``HardwareSerial::read`` starts and ``HardwareSerial::available``
    stops. Either also stops at the first entry into the log's code: ``wncs_crps`` (its first
    column's conversion), ``wncs_log_line`` (the store), ``Print::print``/``Print::println``/
    ``SoftwareSerial`` (the link's ``write`` of the control frame is part of the step). Where LTO
    inlines ``wncs_crps`` its cycles count as the step's (an overestimate). The intervals of a
    frame's bytes sum to its whole step: parse (every byte), RTT, predictor, PI, encode and send,
    interrupts excluded (the driver's receive and transmit interrupts are ``chip.isr_stats()``).
    """
    labels = elf_labels(chip.elf, ("wncs_link_read_", "wncs_link_avail_"))
    starts = [a for n, a in labels.items() if n.startswith("wncs_link_read_")]
    starts += [a for n, (a, _) in chip.symbols.items() if n.startswith("HardwareSerial::read(")]
    stops = [a for n, a in labels.items() if n.startswith("wncs_link_avail_")]
    stops += [a for n, (a, _) in chip.symbols.items()
              if n.startswith(("HardwareSerial::available(", "Print::print", "SoftwareSerial::", "wncs_crps",
                               "wncs_log_line"))]
    if not starts or not stops:
        raise WncsError(f"{chip.elf.name}: no link read/available marks (wncs_link_read_/wncs_link_avail_ labels or "
                        "HardwareSerial symbols) to profile the step with")
    for a in starts:
        chip.mark(a, True)
    for a in stops:
        chip.mark(a, False)


def mark_control_law(chip: AvrChip) -> int:
    """Profile the controller's control law (RTT estimator, Smith predictor, PI) on the real sketch.

    The runtime's controller step (``firmware/wncs_node.c``) brackets each call of the control law with
    the zero-cost assembler labels of ``WNCS_LAW_MARK`` (``firmware/wncs_fixed.h``): ``wncs_law_on_N``
    starts an interval, ``wncs_law_off_N`` stops it. Per sensor frame the intervals are the RTT
    estimator's receive, the RTT sample to the end of the predictor (set_tau, feedback), the PI, the RTT
    send and the predictor's ``sent`` (five); calls of out-of-line functions inside an interval
    count with their prologue and epilogue, interrupts never. The intervals of one frame sum to its
    control law. Use it on a chip of its own: the profiler has one interval at a time, so this and
    :func:`mark_controller_step` on the same chip would cut each other's intervals.

    Returns
    -------
    int
        The number of start labels found (gcc may copy a call site's code, and its labels with it).

    Raises
    ------
    WncsError
        The ELF has no law labels (built with ``WNCS_NO_LAW_MARKS``, or not a controller).
    """
    labels = elf_labels(chip.elf, ("wncs_law_on_", "wncs_law_off_"))
    starts = [a for n, a in labels.items() if n.startswith("wncs_law_on_")]
    stops = [a for n, a in labels.items() if n.startswith("wncs_law_off_")]
    if not starts or not stops:
        raise WncsError(f"{chip.elf.name}: no control-law marks (wncs_law_on_/wncs_law_off_ labels of WNCS_LAW_MARK); "
                        "build the controller without WNCS_NO_LAW_MARKS")
    for a in stops:
        chip.mark(a, False)
    for a in starts:
        chip.mark(a, True)
    return len(starts)
