"""Hardware watchdog on the nodes that drive the motor.

Uno: the generated sketch is built against Debian's Arduino AVR core and the ELF is inspected: the
MCUSR-clear / WDT-disable routine runs in .init3 (after the stack set-up, before the C runtime's data
copy and the core's init()), the plant's loop kicks the WDT, and ``wdt_enable(WDTO_250MS)`` is
compiled in (WDTCSR = WDE | WDP2 = 0x0C, checked in the disassembly). The test that a
deliberately hung loop (``-DWNCS_TEST_HANG_AFTER_MS=N``) resets the MCU runs in simavr (the simavr
harness); here the hang build must compile and contain the hang loop.

Due: the Arduino SAM core is not packaged in Debian. The generated sketch is compiled with
arm-none-eabi-g++ against ``tests/c/sam_api``, the declarations of the SAM core's API the board layer
uses (signatures as in ArduinoCore-sam ``cores/arduino``), and the object is checked: a motor node
defines ``watchdogSetup`` (so the core's init() does not disable the WDT, whose mode register is
write-once) and calls ``watchdogEnable``/``watchdogReset``; the controller does not define it.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import ROOT
import goldens as golden
from wncs.firmware.fixeddesign import WATCHDOG_MS
from wncs.firmware.project import generate
from wncs.registry import Role
from wncs.firmware.toolchain import build_avr_project, toolchain_available

SAM_API = ROOT / "tests" / "c" / "sam_api"

needs_avr = pytest.mark.skipif(not toolchain_available("avr-gcc"), reason="needs avr-gcc and arduino-core-avr")
needs_arm = pytest.mark.skipif(shutil.which("arm-none-eabi-g++") is None, reason="needs arm-none-eabi-g++")


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


def _project(design, name, root: Path, extra_flags: str = "") -> Path:
    out = root / (name + ("-hang" if extra_flags else ""))
    generate(design, golden.VARIANTS[name], out, design_source="thesis defaults")
    if extra_flags:
        ini = out / "platformio.ini"
        text = ini.read_text()
        text = re.sub(r"^(build_flags\s*=.*)$", lambda m: m.group(1) + " " + extra_flags, text, count=1, flags=re.M)
        assert extra_flags in text
        ini.write_text(text)
    return out


def _symbols(elf: Path) -> dict[str, int]:
    out = subprocess.run(["avr-nm", "-n", str(elf)], capture_output=True, text=True, check=True).stdout
    return {parts[2]: int(parts[0], 16) for parts in (line.split() for line in out.splitlines()) if len(parts) == 3}


def _disasm(elf: Path, func: str) -> str:
    out = subprocess.run(["avr-objdump", "-d", str(elf)], capture_output=True, text=True, check=True).stdout
    m = re.search(rf"^[0-9a-f]+ <{func}>:\n(.*?)(?:\n\n|\Z)", out, re.S | re.M)
    assert m, func
    return m.group(1)


def test_watchdog_timeout_is_one_the_boards_have():
    # AVR: fixed timeouts of 2^(11 + k) cycles of the 128 kHz WDT oscillator; WDTO_250MS is k = 4
    # (32768 cycles, 0.25 s). SAM3X: WDV = ms * 256 / 1000 ticks of the 256 Hz slow clock, 12 bits.
    assert WATCHDOG_MS == 250
    wdv = WATCHDOG_MS * 256 // 1000
    assert wdv == 64 and 0 < wdv <= 0xFFF and wdv * 1000 / 256 == WATCHDOG_MS
    assert {r for r in Role if r.motor} == {Role.PLANT, Role.WIRED, Role.IDENT}  # the roles that arm it


@needs_avr
def test_uno_plant_clears_mcusr_in_init3_and_kicks_the_wdt(design, tmp_path_factory):
    root = tmp_path_factory.mktemp("wdt")
    build = build_avr_project(_project(design, "uno-plant", root), root / "avr")
    sym = _symbols(build.elf)
    # .init3 sits between .init2 (__init: r1 = 0, stack) and .init4 (__do_copy_data)
    assert sym["__init"] < sym["wncs_wdt_early"] < sym["__do_copy_data"] < sym["main"]
    early = _disasm(build.elf, "wncs_wdt_early")
    assert re.search(r"in\s+r\d+, 0x34", early)      # read MCUSR (I/O 0x34)
    assert re.search(r"out\s+0x34, r1", early)       # MCUSR = 0 (r1 is zero after .init2)
    assert "wdr" in early and "sts\t0x0060, r1" in early  # wdt_disable: WDCE|WDE then WDTCSR = 0
    assert "wncs_reset_flags" in sym                 # MCUSR kept for the simavr harness
    text = subprocess.run(["avr-objdump", "-d", str(build.elf)], capture_output=True, text=True, check=True).stdout
    # wdt_enable(WDTO_250MS): WDTCSR (0x60) gets WDCE|WDE (0x18) then WDE|WDP2 (0x0C)
    assert re.search(r"ldi\s+r\d+, 0x0C", text)
    assert text.count("wdr") >= 3                    # disable, enable and the loop's kick


@needs_avr
def test_uno_controller_arms_the_watchdog_after_clearing_mcusr(design, tmp_path_factory):
    """The controller closes the loop: a hung one resets (and answers again) within 250 ms, as the motor nodes do."""
    root = tmp_path_factory.mktemp("wdt-ctrl")
    build = build_avr_project(_project(design, "uno-controller-pi", root), root / "avr")
    sym = _symbols(build.elf)
    assert sym["__init"] < sym["wncs_wdt_early"] < sym["__do_copy_data"]
    text = subprocess.run(["avr-objdump", "-d", str(build.elf)], capture_output=True, text=True, check=True).stdout
    assert text.count("wdr") >= 2                    # the early disable, then the kick of every loop()


@needs_avr
def test_uno_hang_build_flag_compiles_the_deliberate_hang(design, tmp_path_factory):
    root = tmp_path_factory.mktemp("wdt-hang")
    build = build_avr_project(_project(design, "uno-plant", root, "-DWNCS_TEST_HANG_AFTER_MS=3000"), root / "avr")
    sym = _symbols(build.elf)
    # the volatile hang flag survives (the loop cannot be optimised out); C++ mangles the static's name
    assert any("wncs_test_hang" in name for name in sym)
    plain = build_avr_project(_project(design, "uno-plant", root), root / "avr-plain")
    assert not any("wncs_test_hang" in name for name in _symbols(plain.elf))


def _arm_object(design, name: str, tmp: Path) -> str:
    proj = _project(design, name, tmp)
    obj = tmp / (name + ".o")
    res = subprocess.run(
        ["arm-none-eabi-g++", "-mcpu=cortex-m3", "-mthumb", "-Os", "-std=gnu++11", "-fno-exceptions", "-fno-rtti",
         "-Wall", "-Wextra", "-Werror", "-Wno-unused-function", "-DWNCS_WORD_BITS=32", "-I", str(SAM_API),
         "-I", str(proj / "include"), "-I", str(proj / "lib" / "wncs"), "-c", str(proj / "src" / "main.cpp"),
         "-o", str(obj)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return subprocess.run(["arm-none-eabi-nm", "-C", str(obj)], capture_output=True, text=True, check=True).stdout


@needs_arm
@pytest.mark.parametrize("name, motor", [("due-plant", True), ("due-wired", True), ("due-ident", True),
                                         ("due-controller-pi", True), ("due-echo-master", False)])
def test_due_sketch_defines_watchdog_setup_on_motor_and_loop_nodes(design, tmp_path, name, motor):
    nm = _arm_object(design, name, tmp_path)
    defined = {line.split(None, 2)[2] for line in nm.splitlines() if re.match(r"^[0-9a-f]+ T ", line)}
    undefined = {line.strip()[2:] for line in nm.splitlines() if line.strip().startswith("U ")}
    assert ("watchdogSetup()" in defined) == motor
    if motor:
        assert "watchdogEnable(unsigned long)" in undefined and "watchdogReset()" in undefined
    else:
        assert not any(s.startswith("watchdog") for s in undefined)
