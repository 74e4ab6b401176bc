"""Time per controller step: the MicroPython node in the MicroPython unix port against the C node on the host.

Prints, in one run, for each controller variant (``--controllers``, default pi and adaptive-smith/dfr):

1. the C node (the generated Uno project, the C build of the pico's 16-bit profile, ``src/main.cpp`` +
   ``lib/wncs``, built for the host by the emulator with ``-O2``): ``wncs_host_step`` called from a small C driver in a loop over the same
   sensor frames (parser, RTT estimator, predictor, PI, control frame, log line formatted and
   discarded), timed with ``clock_gettime``; ns per step;
2. the MicroPython node (the generated pico project, unchanged, ``machine`` shim of
   ``firmware/mpy/host``) in the ``micropython`` VM: ``main.loop()`` fed one sensor frame per call,
   the node's clock advanced 20 ms per frame, timed with ``time.ticks_us()`` inside the VM, with its log line printed (to /dev/null) and with
   the log off; us per step;
   and the same project with its ``@micropython.native`` decorators removed (plain bytecode);
3. the ratio MicroPython / C, the node's memory after import and ``setup()`` (``gc.mem_alloc()``
   and ``micropython.mem_info()``), and the heap growth over all the steps (gc disabled).

What the figures mean on the chip is in bench/README.md: only ratios and host figures are measured
here. Run: ``python bench/bench_micropython.py [--steps 5000] [--repeat 3]``.

``--m0plus`` prints instead what a step costs on the RP2040's instruction set: the pico controllers and
the plant in the project's 32-bit VM built bare metal for the Cortex-M0+ (Thumb, ARMv6-M, the rp2 port's
emitter), run in ``qemu-system-arm -M mps2-an385 -icount shift=0``: instructions per ``loop()`` (mean and
max, the clock's own cost subtracted), heap bytes per step (gc.mem_alloc()), and the instructions of
one encoder edge of the plant's IRQ handler.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

__all__ = ["sensor_frames", "bench_c", "bench_mpy", "main"]

ROOT = Path(__file__).resolve().parents[1]

_C_DRIVER = r"""
#include <dlfcn.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef void (*setup_f)(uint32_t);
typedef void (*bind_f)(uint8_t *, uint32_t, uint16_t *, uint32_t, uint32_t *);
typedef uint32_t (*step_f)(uint32_t, const uint8_t *, uint32_t, int32_t);
typedef void (*capture_f)(int, int);
int main(int argc, char **argv)
{
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    FILE *f = fopen(argv[2], "rb");
    int len = atoi(argv[3]), repeat = atoi(argv[4]);
    static uint8_t frames[1 << 20], tx[1 << 14];
    static uint16_t lens[256];
    static uint32_t pwm[3];
    size_t n = fread(frames, 1, sizeof frames, f) / (size_t)len;
    ((bind_f)dlsym(h, "wncs_host_bind"))(tx, sizeof tx, lens, 256, pwm);
    ((capture_f)dlsym(h, "wncs_host_capture"))(0, 0);
    ((setup_f)dlsym(h, "wncs_host_setup"))(0);
    step_f step = (step_f)dlsym(h, "wncs_host_step");
    double best = 1e30;
    uint32_t now = 0;
    for (int r = 0; r < repeat; r++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        for (size_t k = 0; k < n; k++) {
            now += 20u;
            step(now, frames + k * (size_t)len, (uint32_t)len, -1);
        }
        clock_gettime(CLOCK_MONOTONIC, &b);
        double ns = ((double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec)) / (double)n;
        if (ns < best) best = ns;
    }
    printf("%.1f\n", best);
    return 0;
}
"""

_MPY_SCRIPT = r"""
import sys
sys.path.insert(1, PROJECT + "/lib")
sys.path.insert(1, PROJECT)
import gc, micropython, time
import machine
import main, wncs_board


NOW = [0]


def bench_millis():
    return NOW[0]


def one_pass(frames, u):
    total = 0
    for fr in frames:
        NOW[0] += 20
        u.push(fr)
        u.clear_tx()
        t0 = time.ticks_us()
        main.loop()
        total += time.ticks_diff(time.ticks_us(), t0)
    return total / len(frames)


def growth(frames, u):
    gc.collect()
    gc.disable()
    grown = 0
    for fr in frames:
        NOW[0] += 20
        u.push(fr)
        u.clear_tx()
        a = gc.mem_alloc()
        main.loop()
        grown += gc.mem_alloc() - a
    gc.enable()
    return grown


def run():
    wncs_board.millis = bench_millis  # the node's clock: 20 ms per sensor frame, as on the link
    main.setup()
    gc.collect()
    node_alloc = gc.mem_alloc()
    micropython.mem_info()
    data = open(FRAMES, "rb").read()
    frames = [data[k * LEN:(k + 1) * LEN] for k in range(len(data) // LEN)]
    u = machine._uarts[wncs_board.LINK_UART]
    node = main.node
    bare = log = 1e9
    for r in range(REPEAT):  # interleaved, best of each: the machine is shared
        node.log = 0
        bare = min(bare, one_pass(frames, u))
        node.log = 1
        log = min(log, one_pass(frames, u))
    grown = growth(frames, u)
    out = open(RESULT, "w")
    out.write("%.3f %.3f %d %d %d\n" % (log, bare, grown, node_alloc, gc.mem_free()))
    out.close()


run()
"""


#: The clock and the file reader of the project's VM: wncs_vm32.ticks_cpu counts virtual ns, an instruction each
_M0_PRELUDE_VM32 = r"""
import wncs_vm32

clock = wncs_vm32.ticks_cpu
readfile = wncs_vm32.readfile
"""

#: ... of MicroPython's qemu port: the built-in time.ticks_us (taken before the shim shadows `time`) counts virtual
#: us, 1000 instructions each; the project, the shims and the frames are in the ROMFS image, mounted at /rom
_M0_PRELUDE_QEMU_PORT = r"""
import os
import time as _builtin_time
import vfs

if "rom" not in os.listdir("/"):   # the port may have mounted it at boot
    vfs.mount(vfs.VfsRom(vfs.rom_ioctl(2, 0)), "/rom")
_us = _builtin_time.ticks_us


# ticks_us read twice: the port's clock now and then reads a whole ms off (its ms count and its sub-ms
# timer read apart), so a pair more than 50 us apart is read once more
def clock():
    a = _us()
    b = _us()
    return a if ((b - a) & 0x3FFFFFFF) < 50 else _us()


def readfile(path):
    with open(path, "rb") as f:
        return f.read()
"""

_M0_SCRIPT = r"""
import sys
sys.path.insert(0, HOST)
sys.path.insert(1, PROJECT)
sys.path.insert(2, PROJECT + "/lib")
import gc

# the frames first, into a fresh heap: one 10 kB block, which the imports' compile garbage may leave nowhere
data = readfile(FRAMES)
import machine
import time
# the node's modules compiled from source one at a time, each with the garbage of the last one collected: on
# a 192 kB heap the compiler's peak for wncs_node.py (about 70 kB) does not fit beside main.py's
for _m in ("wncs_fixed", "wncs_protocol", "wncs_node"):
    __import__(_m)
    gc.collect()
import main
import wncs_board
import wncs_protocol as P


def calibrate():
    best = 1 << 29
    for _ in range(20):
        a = clock()
        b = clock()
        d = (b - a) & 0x3FFFFFFF
        if d < best:
            best = d
    return best


def run():
    main.setup()
    node = main.node
    node.log = 0
    u = machine._uarts[wncs_board.LINK_UART]
    n = len(data) // LEN
    frames = memoryview(data)   # one buffer: a list of 1000 frames would take 30 kB of the heap
    ctl = bytearray(P.CONTROL_FRAME_LEN)
    pin = machine._pins.get(wncs_board._enc.ident) if wncs_board._enc is not None else None
    over = calibrate()
    gc.collect()
    total = worst = first = alloc = edges = 0
    for k in range(n):
        time.NOW[0] += 20
        if ROLE == "controller":
            u.push(frames[k * LEN:(k + 1) * LEN])
        else:   # the plant: 40 encoder edges in this tick (timed apart), the tick, the control frame of the last sample
            if pin is not None and pin.handler is not None:
                a = clock()
                for _ in range(40):
                    pin.handler(pin)
                edges += (clock() - a) & 0x3FFFFFFF
            for t in machine._timers:
                if t.callback is not None:
                    t.callback(t)
            if k:
                P.encode_control(ctl, k & 0xFF, (k - 1) & 0xFF, (k * 37) % 4096)
                u.push(ctl)
        u.clear_tx()
        if gc.mem_free() < 32768:
            gc.collect()
        m = gc.mem_alloc()
        a = clock()
        main.loop()
        d = ((clock() - a) & 0x3FFFFFFF) - over
        alloc += gc.mem_alloc() - m
        total += d
        if k == 0:
            first = d   # the first step: the controller's link-up (its loop reset from rest), the plant's first tick
        elif d > worst:
            worst = d
    gc.collect()
    print("RESULT", total, worst, alloc, n, edges, gc.mem_alloc(), gc.mem_free(), first)


run()
"""


def _m0_result(out: str, name: str, scale: int) -> dict:
    """The RESULT line of an M0 script's output, in instructions (``scale`` instructions a clock unit)."""
    line = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
    if not line:
        tail = out.strip().splitlines()
        raise SystemExit(f"bench_micropython: the M0 run of {name} printed no result: {tail[-1] if tail else 'no output'}")
    total, worst, alloc, n, edges, used, free, first = (int(x) for x in line[0].split()[1:])
    return {"mean": round(total * scale / n), "max": worst * scale, "first": first * scale, "alloc": alloc, "steps": n,
            "edge": round(edges * scale / (40 * n)) if edges else 0, "heap_used": used, "heap_free": free}


def bench_m0plus(project: Path, role: str, frames: Path, frame_len: int, elf: Path, tmp: Path) -> dict:
    """Instructions per step of a generated pico node on the Cortex-M0+ instruction set (qemu -icount), bytes per step."""
    from wncs.assets import mpy_host_dir
    from wncs.sim.vm32 import qemu_m0plus

    run = tmp / f"m0-{project.name}"
    run.mkdir()
    script = run / "bench_m0.py"
    script.write_text(_M0_PRELUDE_VM32 + f"HOST = {str(mpy_host_dir())!r}\nPROJECT = {str(project)!r}\n"
                      f"FRAMES = {str(frames)!r}\nLEN = {frame_len}\nROLE = {role!r}\n" + _M0_SCRIPT)
    r = qemu_m0plus(elf, script)
    if r.returncode != 0:
        tail = (r.stdout + r.stderr).strip().splitlines()
        raise SystemExit(f"bench_micropython: the M0+ run of {project.name} failed (status {r.returncode}): "
                         f"{tail[-1] if tail else 'no output'}")
    return _m0_result(r.stdout, project.name, 1)


#: The environment variable naming a MicroPython source tree (a clone of micropython/micropython) for
#: ``--m0plus --qemu-port``
QEMU_PORT_SRC = "WNCS_MICROPYTHON_SRC"


def qemu_port_build(src: Path, build: Path) -> tuple[Path, Path]:
    """mpy-cross and MicroPython's qemu port (MPS2_AN385, Cortex-M3) from the source tree ``src``, with the
    project's ``wncs_shim`` as a user C module (the shims' built-ins, as on the project's own VM); the
    firmware is built into ``build``. Returns (mpy-cross, firmware.elf)."""
    jobs = f"-j{os.cpu_count() or 1}"
    usermod = ROOT / "firmware" / "mpy" / "vm32" / "usermod"
    for cmd in (["make", "-s", jobs, "-C", str(src / "mpy-cross")],
                # nothing frozen (the port's test manifest needs micropython-lib); the heap of the project's VM
                ["make", "-s", jobs, "-C", str(src / "ports" / "qemu"), "BOARD=MPS2_AN385", f"BUILD={build}",
                 f"USER_C_MODULES={usermod}", "FROZEN_MANIFEST=", "MICROPY_HEAP_SIZE=196608"]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            tail = [ln for ln in (r.stderr + r.stdout).splitlines() if ln.strip()]
            raise SystemExit(f"bench_micropython: {' '.join(cmd[:5])} failed: {tail[-1] if tail else 'make failed'}")
    return src / "mpy-cross" / "build" / "mpy-cross", build / "firmware.elf"


def _romfs(src: Path, mpy_cross: Path, project: Path, frames: Path, out: Path) -> None:
    """A ROMFS image of the project (its .py compiled with ``mpy-cross -march=armv6m``: the RP2040's native
    code), the shims of firmware/mpy/host and the frames, written with the tree's own ROMFS writer
    (tools/mpremote/mpremote/romfs.py)."""
    import importlib.util

    from wncs.assets import mpy_host_dir

    spec = importlib.util.spec_from_file_location("mp_romfs", src / "tools" / "mpremote" / "mpremote" / "romfs.py")
    romfs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(romfs)
    w = romfs.VfsRomWriter()

    def add_dir(name: str, files: list[Path]) -> None:
        w.opendir(name)
        for f in sorted(files):
            if f.suffix == ".py":
                mpy = out.parent / (f.stem + ".mpy")
                r = subprocess.run([str(mpy_cross), "-march=armv6m", "-o", str(mpy), str(f)], capture_output=True,
                                   text=True)
                if r.returncode != 0:
                    raise SystemExit(f"bench_micropython: mpy-cross {f.name}: {r.stderr.strip().splitlines()[-1]}")
                w.mkfile(mpy.name, mpy.read_bytes())
            else:
                w.mkfile(f.name, f.read_bytes())
        w.closedir()

    add_dir("host", [f for f in mpy_host_dir().glob("*.py") if f.name != "wncs_emu.py"])
    add_dir("project", list(project.glob("*.py")))
    add_dir("lib", list((project / "lib").glob("*.py")))
    add_dir("data", [frames])
    out.write_bytes(w.finalise())


def bench_qemu_port(src: Path, mpy_cross: Path, firmware: Path, project: Path, role: str, frames: Path,
                    frame_len: int, tmp: Path) -> dict:
    """The same bench script in MicroPython's qemu port (mps2-an385 under -icount shift=0), over its REPL UART
    with the tree's tools/pyboard.py (``execpty:``, as the tree's own ``make test`` runs it)."""
    run = tmp / f"qp-{project.name}"
    run.mkdir()
    img = run / "romfs.img"
    _romfs(src, mpy_cross, project, frames, img)
    script = (_M0_PRELUDE_QEMU_PORT + f"HOST = '/rom/host'\nPROJECT = '/rom/project'\nFRAMES = '/rom/data/{frames.name}'\n"
              f"LEN = {frame_len}\nROLE = {role!r}\n" + _M0_SCRIPT.replace('PROJECT + "/lib"', '"/rom/lib"'))
    sys.path.insert(0, str(src / "tools"))
    try:
        import pyboard
    finally:
        sys.path.pop(0)
    qemu = (f"qemu-system-arm -machine mps2-an385 -nographic -monitor null -semihosting -icount shift=0 "
            f"-device loader,file={img},addr=0x21000000,force-raw=on -serial pty -kernel {firmware}")
    pyb = pyboard.Pyboard("execpty:" + qemu)
    try:
        pyb.enter_raw_repl()
        out = pyb.exec_(script, timeout=600).decode("ascii", "replace")
    except pyboard.PyboardError as exc:
        raise SystemExit(f"bench_micropython: the qemu port run of {project.name} failed: "
                         f"{str(exc).strip().splitlines()[-1] if str(exc).strip() else exc}")
    finally:
        pyb.close()
    return _m0_result(out, project.name, 1000)


def sensor_frames(n: int) -> bytes:
    """n sensor frames as a plant sends them (sample k, a speed ramp, echo of the last control seq, 5 ms hold)."""
    from wncs.firmware.protocol import encode

    out = bytearray()
    for k in range(n):
        counts = 20 + (k * 7) % 80
        out += encode("sensor", sample=k & 0xFF, counts=counts, echo=k & 0xFF, hold_ms=5, status=16 if k < 8 else 0)
    return bytes(out)


def _projects(design, controller, delay_model, tmp: Path):
    from wncs.firmware.project import generate
    from wncs.firmware.request import GenOptions
    from wncs.sim.emulator import build_node

    c = tmp / f"uno-{controller}"   # the C build of the pico's fixed-point profile (16-bit words)
    m = tmp / f"pico-{controller}"
    generate(design, GenOptions(board="uno", role="controller", controller=controller, delay_model=delay_model), c)
    generate(design, GenOptions(board="pico", role="controller", controller=controller, delay_model=delay_model), m)
    return build_node(c), m


def _bytecode_copy(project: Path, tmp: Path) -> Path:
    """The project with every ``@micropython.native`` removed: what the native emitter buys."""
    out = tmp / (project.name + "-bytecode")
    shutil.copytree(project, out)
    for p in out.rglob("*.py"):
        p.write_text("".join(ln for ln in p.read_text().splitlines(True) if ln.strip() != "@micropython.native"))
    return out


def bench_c(so: Path, frames: Path, frame_len: int, repeat: int, tmp: Path) -> float:
    """ns per step of the C node (best of ``repeat`` passes over the frames)."""
    src = tmp / "cdrv.c"
    exe = tmp / "cdrv"
    src.write_text(_C_DRIVER)
    subprocess.run(["gcc", "-O2", "-o", str(exe), str(src), "-ldl"], check=True)
    r = subprocess.run([str(exe), str(so), str(frames), str(frame_len), str(repeat)], capture_output=True, text=True,
                       check=True)
    return float(r.stdout.strip())


def bench_mpy(project: Path, frames: Path, frame_len: int, repeat: int, tmp: Path) -> dict:
    """us per step of the MicroPython node (with and without its log line), heap growth, memory."""
    from wncs.assets import mpy_host_dir
    from wncs.sim.mpy_node import micropython_command

    run = tmp / f"mpy-{project.name}"
    run.mkdir()
    shutil.copy(mpy_host_dir() / "machine.py", run / "machine.py")  # the real time module: ticks_us is the clock
    result = run / "result.txt"
    script = run / "bench.py"
    script.write_text(f"PROJECT = {str(project)!r}\nFRAMES = {str(frames)!r}\nRESULT = {str(result)!r}\n"
                      f"LEN = {frame_len}\nREPEAT = {repeat}\n" + textwrap.dedent(_MPY_SCRIPT))
    with open(run / "stdout.txt", "w") as so:
        subprocess.run([micropython_command(), str(script)], stdout=so, stderr=subprocess.PIPE, check=True)
    log_us, bare_us, grown, alloc, free = result.read_text().split()
    lines = (run / "stdout.txt").read_text().splitlines()
    mem = [ln for ln in lines if ln.startswith(("stack:", "GC:", " No.", "mem:")) or "max new split" in ln
           or ln.startswith(" 1-blocks")]
    return {"us_log": float(log_us), "us_bare": float(bare_us), "heap_growth": int(grown), "mem_alloc": int(alloc),
            "mem_free": int(free), "mem_info": mem}


def _every_controller() -> list[str]:
    """controller[:delay model] of every controller gen-firmware renders, with each delay model the firmware realises."""
    from wncs.registry import FIRMWARE_CONTROLLERS, DelayModel

    models = [m for m in DelayModel if m.firmware]
    return [f"{c}:{m}" if c.predictor else str(c) for c in FIRMWARE_CONTROLLERS for m in (models if c.predictor else [None])]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, help="sensor frames per pass (default 5000; 1000 with --m0plus, whose "
                                                 "192 kB heap holds the frames of 1000)")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best is reported (default 3)")
    ap.add_argument("--controllers", default=None,
                    help="comma-separated controller[:delay model] list (default pi,adaptive-smith:dfr,smith:exact; "
                         "with --m0plus every firmware controller with every delay model the firmware realises)")
    ap.add_argument("--m0plus", action="store_true",
                    help="instead: instructions and heap bytes per step of the pico controllers and plant on the "
                         "Cortex-M0+ instruction set (the 32-bit VM bare metal in qemu-system-arm -icount)")
    ap.add_argument("--qemu-port", action="store_true",
                    help=f"with --m0plus: the same nodes also in MicroPython's own qemu port (mps2-an385), built from "
                         f"the source tree ${QEMU_PORT_SRC} names, their .mpy from its mpy-cross -march=armv6m")
    args = ap.parse_args(argv)
    if args.qemu_port and not args.m0plus:
        ap.error("--qemu-port goes with --m0plus")
    if args.steps is None:
        args.steps = 1000 if args.m0plus else 5000
    if args.controllers is None:
        args.controllers = ",".join(_every_controller()) if args.m0plus else "pi,adaptive-smith:dfr,smith:exact"
    from wncs.design.pipeline import load_design
    from wncs.firmware.protocol import frame_len

    design = load_design(None)
    flen = frame_len("sensor")
    if args.m0plus:
        return main_m0plus(design, args, flen)
    with tempfile.TemporaryDirectory(prefix="wncs-bench-mpy-") as t:
        tmp = Path(t)
        frames = tmp / "frames.bin"
        frames.write_bytes(sensor_frames(args.steps))
        print(f"controller step per sensor frame, {args.steps} frames, best of {args.repeat}"
              f" (host: {sys.platform}, MicroPython unix port)")
        print(f"{'controller':<29} {'C node ns':>10} {'MPy us':>9} {'MPy us':>9} {'ratio':>7} {'ratio':>7} {'heap':>6}")
        print(f"{'':<29} {'(log)':>10} {'(log)':>9} {'(no log)':>9} {'(log)':>7} {'(nolog)':>7} {'grew':>6}")
        mems = []
        for item in args.controllers.split(","):
            ctl, _, dm = item.partition(":")
            so, proj = _projects(design, ctl, dm or None, tmp)
            c_ns = bench_c(so, frames, flen, args.repeat, tmp)
            byte = _bytecode_copy(proj, tmp)
            for label, p in ((item, proj), (item + " bytecode", byte)):
                m = bench_mpy(p, frames, flen, args.repeat, tmp)
                print(f"{label:<29} {c_ns:>10.0f} {m['us_log']:>9.1f} {m['us_bare']:>9.1f}"
                      f" {m['us_log'] * 1000 / c_ns:>7.0f} {m['us_bare'] * 1000 / c_ns:>7.0f} {m['heap_growth']:>5d}B")
                if p is proj:
                    mems.append((item, m))
        for item, m in mems:
            print(f"\n{item}: after import and setup() gc.mem_alloc() = {m['mem_alloc']} B (the node's modules, "
                  "bytecode and state, 64-bit port); micropython.mem_info() then:")
            for ln in m["mem_info"]:
                print("   " + ln)
    return 0


def main_m0plus(design, args, flen: int) -> int:
    """The --m0plus table: each pico controller of --controllers and the plant, --steps frames each."""
    from wncs.firmware.project import generate
    from wncs.firmware.request import GenOptions
    from wncs.sim.vm32 import M0PLUS_ELF, build, sdist_dir

    port = None
    if args.qemu_port:
        src = os.environ.get(QEMU_PORT_SRC, "")
        if not src or not (Path(src) / "ports" / "qemu" / "Makefile").is_file():
            raise SystemExit(f"bench_micropython: --qemu-port needs ${QEMU_PORT_SRC}, a MicroPython source tree "
                             f"(git clone https://github.com/micropython/micropython), got {src or 'nothing'}")
        src = Path(src).resolve()
        port = (src, *qemu_port_build(src, ROOT / ".cache" / "vm32" / "qemu-port-mps2-an385"))
    elf = build(sdist_dir(), ROOT / ".cache" / "vm32" / M0PLUS_ELF, ROOT / ".cache" / "vm32" / "build-m0plus",
                cross="cortex-m0plus")
    with tempfile.TemporaryDirectory(prefix="wncs-bench-m0-") as t:
        tmp = Path(t)
        frames = tmp / "frames.bin"
        frames.write_bytes(sensor_frames(args.steps))
        print(f"pico nodes on the Cortex-M0+ instruction set: MicroPython {M0PLUS_ELF} (the project's 32-bit VM, "
              f"thumb emitter for armv6m) on qemu-system-arm mps2-an385 -icount shift=0; {args.steps} steps each, "
              "the log off")
        print(f"{'node':<32} {'insns/step':>10} {'max':>8} {'step 0':>8} {'heap B/step':>11} {'at 125 MHz':>11}")
        items = [("controller", *it.partition(":")[::2]) for it in args.controllers.split(",")] + [("plant", "", "")]
        for role, ctl, dm in items:
            proj = tmp / f"pico-{role}-{ctl}-{dm}"
            generate(design, GenOptions(board="pico", role=role, controller=ctl or None, delay_model=dm or None), proj)
            m = bench_m0plus(proj, role, frames, flen, elf, tmp)
            label = f"{role} {ctl}{':' + dm if dm else ''}".strip()
            print(f"{label:<32} {m['mean']:>10,} {m['max']:>8,} {m['first']:>8,} {m['alloc'] / m['steps']:>11.1f} "
                  f"{m['mean'] / 125:>8.0f} us" + (f"   (+ {m['edge']:,} insns per encoder edge)" if m["edge"] else ""))
            if port is not None:
                q = bench_qemu_port(*port, proj, role, frames, flen, tmp)
                print(f"{'  qemu port (Cortex-M3 VM)':<32} {q['mean']:>10,} {q['max']:>8,} {q['first']:>8,} {q['alloc'] / q['steps']:>11.1f} "
                      f"{q['mean'] / 125:>8.0f} us" + (f"   (+ {q['edge']:,} insns per encoder edge)" if q["edge"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
