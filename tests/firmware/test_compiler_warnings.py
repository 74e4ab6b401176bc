"""Warning-free generated code: 0 warnings with -Wall -Wextra (and -Wshadow) for every role on both boards.

Uno: the whole generated project is compiled and linked with Debian's avr-gcc against the real
arduino-core-avr (wncs.firmware.toolchain.build_avr_project with warn_flags); the core and its
SoftwareSerial library are compiled as they ship (-w), and only warnings located in the project's
own files count. Due: the Arduino SAM core is not packaged in Debian, so the runtime and every
generated header (a C translation unit) and the sketch itself (src/main.cpp with include/wncs_board.h,
as C++ against tests/c/sam_core/Arduino.h, the SAM core's declarations) are compiled with
arm-none-eabi-gcc/g++; warnings in the stand-in core do not count.
"""

from __future__ import annotations

import pytest

from conftest import ROOT
import goldens as golden
from wncs.firmware.toolchain import WARN_FLAGS, arm_warnings, build_avr_project, toolchain_available

SAM_CORE = ROOT / "tests" / "c" / "sam_core"


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


def _write(files, proj):
    for rel, text in files.items():
        p = proj / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return proj


@pytest.mark.toolchain
@pytest.mark.skipif(not toolchain_available("avr-gcc"), reason="avr-gcc not installed (scripts/setup.sh)")
@pytest.mark.parametrize("name", sorted(n for n in golden.VARIANTS if n.startswith("uno-")))
def test_uno_project_has_no_warnings(name, design, tmp_path_factory):
    proj = _write(golden.render_variant(name, design), tmp_path_factory.mktemp(name))
    build = build_avr_project(proj, tmp_path_factory.getbasetemp() / "avr-warn", warn_flags=WARN_FLAGS)
    assert build.hex.stat().st_size > 0
    assert list(build.warnings) == [], "\n".join(build.warnings)


@pytest.mark.toolchain
@pytest.mark.skipif(not toolchain_available("arm-none-eabi-g++"), reason="arm-none-eabi-gcc/g++ not installed")
@pytest.mark.parametrize("name", sorted(n for n in golden.VARIANTS if n.startswith("due-")))
def test_due_project_has_no_warnings(name, design, tmp_path):
    proj = _write(golden.render_variant(name, design), tmp_path / name)
    unit = proj / "generated_unit.c"
    unit.write_text('#include "wncs_design.h"\n#include "wncs_protocol.h"\n#include "wncs_node.h"\n'
                    "int wncs_unit_anchor(void) { return (int)wncs_node_cfg.ts_ms; }\n")
    sources = sorted((proj / "lib" / "wncs").glob("*.c")) + [unit, proj / "src" / "main.cpp"]
    warnings = arm_warnings(sources, [SAM_CORE, proj / "include", proj / "lib" / "wncs"], tmp_path / "obj",
                            roots=[proj])
    assert warnings == [], "\n".join(warnings)


@pytest.mark.toolchain
@pytest.mark.skipif(not (toolchain_available("avr-gcc") and toolchain_available("arm-none-eabi-g++")),
                    reason="avr-gcc and arm-none-eabi-g++ needed")
def test_the_warning_check_sees_a_warning(design, tmp_path):
    """The checks can fail: an unused static function and a parameter named `byte` in the project are reported
    on both boards, a warning inside the Arduino core is not."""
    bad = ("static void wncs_unused_helper(void) {}\n"
           "static inline int wncs_shadowing(int byte) { return byte; }\n"
           "int wncs_uses(void) { return wncs_shadowing(1); }\n")
    for board in ("uno", "due"):
        files = golden.render_variant(f"{board}-plant", design)
        files["src/extra.cpp"] = "#include <Arduino.h>\n" + bad
        proj = _write(files, tmp_path / board)
        if board == "uno":
            found = list(build_avr_project(proj, tmp_path / "avr", warn_flags=WARN_FLAGS).warnings)
        else:
            found = arm_warnings([proj / "src" / "extra.cpp"], [SAM_CORE, proj / "include"], tmp_path / "obj", roots=[proj])
        text = "\n".join(found)
        assert "wncs_unused_helper" in text and "shadows" in text, (board, text)
        assert all(str(proj) in w for w in found)
