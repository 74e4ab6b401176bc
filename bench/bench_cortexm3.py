#!/usr/bin/env python3
"""The controller step on the Due's Cortex-M3: Thumb-2 instruction count, run in unicorn.

Generates the Due controller (adaptive Smith predictor, each delay model) for the thesis design,
compiles its runtime (``lib/wncs`` with the design's constants ``wncs_consts.h``, 32-bit words) and a small
driver with ``arm-none-eabi-gcc -mcpu=cortex-m3 -mthumb -Os`` into a bare-metal image, and runs the driver's
per-frame step in unicorn's Cortex-M3: what the sketch's frame handler runs for a sensor frame without the
Arduino serial calls and the log (the SAM core is not packaged in Debian) -- every byte into the node's
parser (wncs_ctrl_rx), then the node step wncs_ctrl_on_sensor (restart rules, RTT estimator, Smith
predictor, PI, duty -> Q12, control frame). Inputs: sensor frame k with 40 + k mod 7 counts, echoing the
last control frame, held 5 ms (bench_cycles.py's real-sketch inputs); instructions per step (min / mean /
max over steps 10..199). Also for the plain PI controller.

unicorn models instructions, not the SAM3X8E's pipeline or flash wait states: the time printed is
the instruction count at one instruction per cycle of 84 MHz, a lower bound (loads, taken branches
and UDIV take more; the 4 flash wait states are mostly hidden by the 128-bit prefetch buffer).

    python bench/bench_cortexm3.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import goldens as golden  # noqa: E402  (the golden tool lives with the tests)
from wncs.firmware.project import generate
from wncs.firmware.request import GenOptions

RAM = 0x2000_0000
RAM_SIZE = 0x2_0000
RETURN = RAM + RAM_SIZE - 0x100  # a return address nothing executes
F_CPU = 84_000_000

DRIVER = r"""
#include <stdint.h>
#include <stddef.h>
#include "wncs_design.h"
#include "wncs_node.h"

/* freestanding: what the compiler may call for struct copies */
void *memcpy(void *d, const void *s, size_t n) { uint8_t *a = d; const uint8_t *b = s; while (n--) *a++ = *b++; return d; }
void *memset(void *d, int c, size_t n) { uint8_t *a = d; while (n--) *a++ = (uint8_t)c; return d; }

static wncs_ctrl_t node;
#if BENCH_SMITH
static wncs_smith_t smith;
#endif
static uint8_t frame[WNCS_SENSOR_FRAME_LEN];
static uint8_t frame_len;
uint8_t out[WNCS_CONTROL_FRAME_LEN];
volatile uint32_t bench_sink;

void bench_init(void) {
#if BENCH_SMITH
  bench_sink = (uint32_t)wncs_ctrl_init(&node, &wncs_node_cfg, &smith, 0u);
#else
  bench_sink = (uint32_t)wncs_ctrl_init(&node, &wncs_node_cfg, 0, 0u);
#endif
}

/* the input of step k (not measured): sensor frame k echoing the last control frame, held 5 ms (the
   inputs of bench_cycles.py's real-sketch run) */
void bench_prepare(uint32_t k) {
  wncs_sensor_t m; m.sample = (uint8_t)k; m.counts = (uint16_t)(40 + (k % 7)); m.echo = node.seq;
  m.hold_ms = 5; m.status = 0;
  frame_len = wncs_encode_sensor(&m, frame);
}

/* the measured step: what the sketch's frame handler (templates/roles/controller.cpp.j2, wncs_link_poll) runs
   for a sensor frame without the Arduino serial calls and the log: every byte into the node's parser, then
   the node step (restart rules, RTT, predictor, PI, duty -> Q12, control frame) */
void bench_step(uint32_t k) {
  wncs_ctrl_out_t o;
  uint32_t now = 20u * k + 3u;
  uint8_t i, got = 0u;
  for (i = 0; i < frame_len; i++) got = wncs_ctrl_rx(&node, frame[i]);
  if (got) {
    wncs_ctrl_on_sensor(&node, &wncs_node_cfg, &node.parser.msg.sensor, now, &o);
    for (i = 0; i < o.frame_len; i++) out[i] = o.frame[i];
  }
  bench_sink = got;
}
"""

LINKER = """
MEMORY { RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 0x1F000 }
SECTIONS {
  .text : { *(.text*) *(.rodata*) } > RAM
  .data : { *(.data*) } > RAM
  .bss : { *(.bss*) *(COMMON) } > RAM
}
"""


def build(delay_model: str | None, tmp: Path) -> tuple[Path, dict]:
    """The bare-metal image of the driver and the Due runtime (adaptive Smith predictor with delay_model, or the
    plain PI for None); (binary, symbol -> address)."""
    name = delay_model or "pi"
    proj = tmp / f"due-{name}"
    generate(golden.thesis_design(), GenOptions(board="due", role="controller",
                                                controller="adaptive-smith" if delay_model else "pi",
                                                delay_model=delay_model), proj)
    (tmp / "driver.c").write_text(f"#define BENCH_SMITH {1 if delay_model else 0}\n" + DRIVER)
    (tmp / "link.ld").write_text(LINKER)
    elf = tmp / f"bench-{name}.elf"
    srcs = [str(tmp / "driver.c")] + sorted(str(p) for p in (proj / "lib" / "wncs").glob("*.c"))
    subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-Os", "-std=c99", "-DWNCS_WORD_BITS=32",
                    "-ffreestanding", "-nostdlib", "-ffunction-sections", "-fdata-sections", "-Wl,--gc-sections",
                    "-Wl,-e,bench_init", "-Wl,-u,bench_prepare", "-Wl,-u,bench_step",
                    "-I", str(proj / "include"), "-I", str(proj / "lib" / "wncs"), "-T", str(tmp / "link.ld"),
                    *srcs, "-lgcc", "-o", str(elf)], check=True)
    binary = elf.with_suffix(".bin")
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", str(elf), str(binary)], check=True)
    nm = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    syms = {p[2]: int(p[0], 16) for p in (l.split() for l in nm.splitlines()) if len(p) == 3}
    return binary, syms


def measure(delay_model: str | None, tmp: Path, steps: int = 200) -> list[int]:
    """Instructions executed by each bench_step call."""
    from unicorn import UC_ARCH_ARM, UC_HOOK_CODE, UC_MODE_MCLASS, UC_MODE_THUMB, Uc
    from unicorn.arm_const import UC_ARM_REG_LR, UC_ARM_REG_R0, UC_ARM_REG_SP

    binary, syms = build(delay_model, tmp)
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
    uc.mem_map(RAM, RAM_SIZE)
    uc.mem_write(RAM, binary.read_bytes())
    count = [0]
    uc.hook_add(UC_HOOK_CODE, lambda *a: count.__setitem__(0, count[0] + 1))

    def call(name: str, arg: int = 0) -> int:
        uc.reg_write(UC_ARM_REG_SP, RAM + RAM_SIZE - 0x200)
        uc.reg_write(UC_ARM_REG_LR, RETURN | 1)
        uc.reg_write(UC_ARM_REG_R0, arg)
        count[0] = 0
        uc.emu_start(syms[name] | 1, RETURN, count=2_000_000)
        return count[0]

    call("bench_init")
    if uc.mem_read(syms["bench_sink"], 1) != b"\x00":
        raise SystemExit("wncs_ctrl_init refused the generated configuration")
    out = []
    for k in range(steps):
        call("bench_prepare", k)
        out.append(call("bench_step", k))
        frame = bytes(uc.mem_read(syms["out"], 8))
        if frame[0] != 0xA5 or frame[2] != (k + 1) & 0xFF:  # SYNC, seq: the step really ran
            raise SystemExit(f"step {k}: the control frame {frame.hex()} is not what the driver encoded")
    return out


def main() -> int:
    try:
        import unicorn  # noqa: F401
    except ImportError:
        print("unicorn is not installed (pip install unicorn; scripts/setup.sh installs the bench extra)")
        return 1
    if not shutil.which("arm-none-eabi-gcc"):
        print("arm-none-eabi-gcc is not installed (scripts/setup.sh installs it)")
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        for dm in ("dfr", "pade", "exact", None):
            n = measure(dm, Path(tmp))[10:]  # from the 11th frame: the estimator has measured
            mean = sum(n) / len(n)
            what = f"adaptive Smith predictor ({dm})" if dm else "plain PI"
            print(f"Cortex-M3 (Due), controller node step (parse + wncs_ctrl_on_sensor), {what}, Thumb-2 instructions "
                  f"min/mean/max {min(n)} / {mean:.0f} / {max(n)}  (>= {mean / F_CPU * 1e6:.1f} us at 84 MHz)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
