#!/usr/bin/env python3
"""Print the AVR code size of every Uno role (and controller variant) of the thesis design.

Builds the generated projects with Debian's avr-gcc against the real Arduino AVR core
(wncs.firmware.toolchain) and prints flash / SRAM from avr-size, in bytes and as a share of the
ATmega328P (32256 bytes of flash after the bootloader, 2048 bytes of SRAM). With simavr
installed it also prints the cycle cost of one controller step (see bench_cycles.py).

    python bench/bench_codesize.py
"""

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import goldens as golden  # noqa: E402  (the golden tool lives with the tests)
from wncs.firmware.project import generate
from wncs.firmware.toolchain import UNO_FLASH_BYTES, UNO_SRAM_BYTES, build_avr_project


def main() -> int:
    design = golden.thesis_design()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print(f"{'variant':42s} {'flash B':>8s} {'flash %':>8s} {'SRAM B':>7s} {'SRAM %':>7s}")
        for name, opts in golden.VARIANTS.items():
            if not name.startswith("uno-"):
                continue
            generate(design, opts, tmp / name)
            b = build_avr_project(tmp / name, tmp / "build")
            print(f"{name:42s} {b.flash:8d} {100 * b.flash / UNO_FLASH_BYTES:7.1f}% {b.sram:7d} {100 * b.sram / UNO_SRAM_BYTES:6.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
