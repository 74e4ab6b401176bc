"""gen-firmware: golden projects, idempotence, validation, real compilers, PlatformIO config.

Golden files (tests/golden/<variant>/*.golden) are the projects rendered for the
built-in thesis design; a stale committed file fails here. Regenerate after an
intended change with ``python tests/goldens.py`` (or WNCS_REGEN_GOLDEN=1).
"""

from __future__ import annotations

import re

import os
import shutil
import subprocess


import pytest

from conftest import ROOT, assert_one_line_error
import goldens as golden
from wncs.firmware.project import generate
from wncs.firmware.request import GenOptions
from wncs.firmware.toolchain import UNO_FLASH_BYTES, UNO_SRAM_BYTES, build_avr_project, compile_arm_sources, toolchain_available

REGEN = os.environ.get("WNCS_REGEN_GOLDEN") == "1"


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


@pytest.fixture(scope="module")
def rendered(design):
    return {name: golden.render_variant(name, design) for name in golden.VARIANTS}


@pytest.fixture(scope="module")
def projects(tmp_path_factory, design):
    """Every golden variant written to disk once (for the compilers and pio)."""
    root = tmp_path_factory.mktemp("projects")
    out = {}
    for name, opts in golden.VARIANTS.items():
        generate(design, opts, root / name, design_source="thesis defaults")
        out[name] = root / name
    return out


def test_regenerate_golden_if_asked():
    if not REGEN:
        pytest.skip("set WNCS_REGEN_GOLDEN=1 to rewrite tests/golden")
    golden.regenerate()


@pytest.mark.parametrize("name", sorted(golden.VARIANTS))
def test_golden_project_is_current(name, rendered):
    files = golden.golden_files(rendered[name])
    gdir = golden.GOLDEN_DIR / name
    stored = {str(p.relative_to(gdir))[: -len(golden.SUFFIX)] for p in gdir.rglob("*" + golden.SUFFIX)}
    assert stored == set(files), f"golden file set of {name} is stale: run python tests/goldens.py"
    for rel, text in files.items():
        want = (gdir / (rel + golden.SUFFIX)).read_text(encoding="utf-8")
        assert text == want, f"{name}/{rel} differs from its golden file: run python tests/goldens.py if intended"


@pytest.mark.parametrize("name", sorted(golden.AUTH_VARIANTS))
def test_authenticated_golden_project_is_current(name, design):
    """The frame roles with the authenticated link: their files (the key file of the public test key
    included) and the tagged protocol (v3), stored once."""
    files = golden.render_variant(name, design)
    own = golden.golden_files(files)
    gdir = golden.GOLDEN_DIR / name
    stored = {str(p.relative_to(gdir))[: -len(golden.SUFFIX)] for p in gdir.rglob("*" + golden.SUFFIX)}
    assert stored == set(own), f"golden file set of {name} is stale: run python tests/goldens.py"
    for rel, text in own.items():
        assert text == (gdir / (rel + golden.SUFFIX)).read_text(encoding="utf-8"), f"{name}/{rel}: run python tests/goldens.py"
    proto = files.get("lib/wncs/wncs_protocol.h") or files["lib/wncs_protocol.py"]
    module = "wncs_protocol.h" if "lib/wncs/wncs_protocol.h" in files else "wncs_protocol.py"
    assert proto == (golden.AUTH_PROTOCOL_DIR / (module + golden.SUFFIX)).read_text(encoding="utf-8")
    assert ("include/wncs_key.h" in files) != ("wncs_key.py" in files)
    assert "wncs_key" in files[".gitignore"]


def test_runtime_copies_and_generated_headers_are_current(rendered):
    headers = {h: (golden.GOLDEN_DIR / "protocol" / (h + golden.SUFFIX)).read_text(encoding="utf-8")
               for h in golden.GENERATED_LIB_HEADERS}
    fw = ROOT / "firmware"
    runtime = {p.relative_to(fw).as_posix(): p.read_text(encoding="utf-8")
               for p in [*fw.glob("wncs_*.[ch]"), *fw.glob("arch/*/wncs_*.[ch]")]}
    assert any(k.startswith("arch/avr/") for k in runtime), "no architecture layer in firmware/arch/"
    assert runtime, "no runtime sources in firmware/"
    assert not set(headers) & set(runtime), "a generated header has a hand-written copy in firmware/"
    # the design's constants replace the runtime's default (which defines none: the runtime tests' path)
    for h in golden.PROJECT_LIB_HEADERS:
        assert "#define WNCS_K_" not in runtime.pop(h), f"firmware/{h} must define no constant"
    for name, files in rendered.items():
        libs = {rel[len("lib/wncs/"):]: t for rel, t in files.items() if rel.startswith("lib/wncs/")}
        for h, text in headers.items():
            assert libs.pop(h) == text, f"{name}: lib/wncs/{h} differs from its golden file"
        for h in golden.PROJECT_LIB_HEADERS:
            assert "do not edit" in libs.pop(h).splitlines()[0], f"{name}: lib/wncs/{h} is not the generated one"
        assert libs == runtime, f"{name}: lib/wncs is not a copy of firmware/"


def test_every_generated_file_has_the_banner(rendered):
    for name, files in rendered.items():
        for rel, text in files.items():
            copy = rel.startswith("lib/wncs/wncs_") or rel.startswith("lib/wncs/arch/")
            if copy and rel.split("/")[-1] not in golden.GENERATED_LIB_HEADERS:
                continue  # runtime copies (sources, not generated)
            head = "\n".join(text.splitlines()[:3])
            assert "do not edit" in head, f"{name}/{rel} has no 'generated, do not edit' banner"


def test_generate_is_idempotent(tmp_path, design):
    opts = GenOptions(board="uno", role="controller", controller="adaptive-smith", delay_model="dfr")
    first = generate(design, opts, tmp_path / "p")
    mtimes = {p: p.stat().st_mtime_ns for p in (tmp_path / "p").rglob("*") if p.is_file()}
    second = generate(design, opts, tmp_path / "p")
    assert first.written and not first.unchanged
    assert second.written == [] and len(second.unchanged) == len(first.written)
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "p").rglob("*") if p.is_file()} == mtimes


def test_changed_design_rewrites_only_what_changed_and_removes_stale(tmp_path, design):
    out = tmp_path / "p"
    generate(design, GenOptions(board="due", role="controller", controller="adaptive-smith", delay_model="dfr"), out)
    d2 = dict(design, controller=dict(design["controller"], kp=2.0))
    res = generate(d2, GenOptions(board="due", role="controller", controller="pi"), out)
    assert "include/wncs_design.h" in res.written and "lib/wncs/wncs_pi.c" in res.unchanged
    assert not res.removed  # same file set
    assert "kp    = 2  ->" in (out / "include/wncs_design.h").read_text()  # the Due drives 8-bit PWM: scale 1


def test_report_is_stored_and_printed(run_gen_firmware, tmp_path):
    res = run_gen_firmware("--board", "uno", "--role", "controller", "--controller", "adaptive-smith",
                           "--delay-model", "pade", "-o", tmp_path / "p", "--report")
    assert res.rc == 0, res.stderr
    assert "plant model Ghat(z)" in res.stdout and "delay model pade: 512-entry table" in res.stdout
    stored = (tmp_path / "p" / "wncs-report.txt").read_text()
    assert "worst |y_fixed - y_float|" in stored


def test_classical_delay_flag_reaches_the_header(tmp_path, design):
    generate(design, GenOptions(board="uno", role="controller", controller="smith", delay_model="exact", delay=0.24), tmp_path / "p")
    hdr = (tmp_path / "p" / "include/wncs_design.h").read_text()
    assert re.search(r"^#define WNCS_TAU_MS 240u  /\* .*: fixed delay \(classical\) \*/$", hdr, re.M)
    assert re.search(r"^#define WNCS_ADAPTIVE 0u ", hdr, re.M)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--board", "mega", "--role", "plant"], "unknown board 'mega'"),
        (["--board", "uno", "--role", "sensor"], "unknown role 'sensor'"),
        (["--board", "uno", "--role", "plant", "--controller", "pi"], "--controller applies to --role controller or wired"),
        (["--board", "uno", "--role", "wired", "--controller", "smith"], "the wired loop has no network delay"),
        (["--board", "uno", "--role", "controller", "--controller", "fuzzy"], "unknown controller 'fuzzy'"),
        (["--board", "uno", "--role", "controller", "--controller", "pi", "--delay-model", "dfr"], "--delay-model applies to"),
        (["--board", "uno", "--role", "controller", "--controller", "adaptive-smith", "--delay", "0.1"], "--delay sets the classical"),
        (["--board", "uno", "--role", "controller", "--controller", "smith", "--delay", "-1"], "--delay must be between 0 and 0.511"),
        (["--board", "uno", "--role", "controller", "--controller", "smith", "--delay", "abc"], "--delay must be a number"),
        (["--board", "uno", "--role", "controller", "--controller", "smith", "--delay-model", "marshall"], "unknown --delay-model 'marshall'"),
        (["--board", "uno", "--role", "ident", "--setpoint", "pot"], "--setpoint applies to"),
        (["--board", "uno", "--role", "controller", "--setpoint", "knob"], "unknown setpoint source 'knob'"),
        (["--board", "uno", "--role", "plant", "--design", "missing.json"], "design file missing.json does not exist"),
        (["--board", "uno"], "the following arguments are required: --role"),
    ],
)
def test_bad_flags_give_one_line(run_gen_firmware, tmp_path, args, needle):
    res = run_gen_firmware(*args, "-o", tmp_path / "out")
    assert_one_line_error(res, needle)
    assert not (tmp_path / "out").exists(), "a failed run must not leave a half-written project"


def test_bad_design_file_and_output(run_gen_firmware, tmp_path):
    (tmp_path / "bad.json").write_text("{not json")
    assert_one_line_error(run_gen_firmware("--board", "uno", "--role", "plant", "--design", tmp_path / "bad.json", "-o", tmp_path / "o"),
                          "is not valid JSON")
    (tmp_path / "old.json").write_text('{"wncs_design": 0}')
    assert_one_line_error(run_gen_firmware("--board", "uno", "--role", "plant", "--design", tmp_path / "old.json", "-o", tmp_path / "o"),
                          "not a wncs design file")
    (tmp_path / "afile").write_text("x")
    assert_one_line_error(run_gen_firmware("--board", "uno", "--role", "plant", "-o", tmp_path / "afile"), "is not a folder")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("user data")
    assert_one_line_error(run_gen_firmware("--board", "uno", "--role", "plant", "-o", tmp_path / "mine"), "not empty and was not written by gen-firmware")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "user data"


# ----------------------------------------------------------------- real compilers
needs_avr = pytest.mark.skipif(not toolchain_available("avr-gcc"), reason="avr-gcc not installed (scripts/setup.sh)")
needs_arm = pytest.mark.skipif(not toolchain_available("arm-none-eabi-gcc"), reason="arm-none-eabi-gcc not installed")


@needs_avr
@pytest.mark.parametrize("name", sorted(n for n in golden.VARIANTS if n.startswith("uno-")))
def test_uno_project_builds_against_the_arduino_avr_core(name, projects, tmp_path_factory):
    build = build_avr_project(projects[name], tmp_path_factory.getbasetemp() / "avr-build")
    assert build.hex.stat().st_size > 0
    # every Uno role fits with room to spare (the bootloader's 512 bytes are already excluded)
    assert build.flash < UNO_FLASH_BYTES * 0.6, (name, build.flash)
    assert build.sram < UNO_SRAM_BYTES * 0.6, (name, build.sram)


@needs_avr
@pytest.mark.parametrize("dm", ["dfr", "pade", "exact"])
def test_uno_adaptive_smith_controller_within_its_guard(dm, projects, tmp_path_factory):
    """The controller with the adaptive Smith predictor, the Uno's largest role, within its guard: 40 % of flash
    and of SRAM, the memory budget of a role (bench/bench_codesize.py prints every role's figures); the DFR
    controller stays some 3 points below it in both."""
    build = build_avr_project(projects[f"uno-controller-adaptive-smith-{dm}"], tmp_path_factory.getbasetemp() / "avr-build")
    assert build.flash <= 0.40 * UNO_FLASH_BYTES, f"flash {build.flash} B = {100 * build.flash / UNO_FLASH_BYTES:.1f} %"
    assert build.sram <= 0.40 * UNO_SRAM_BYTES, f"SRAM {build.sram} B = {100 * build.sram / UNO_SRAM_BYTES:.1f} %"


@needs_avr
def test_uno_controller_hot_path_has_no_float_or_64bit_multiply(projects, tmp_path_factory):
    build = build_avr_project(projects["uno-controller-adaptive-smith-dfr"], tmp_path_factory.getbasetemp() / "avr-build")
    syms = subprocess.run(["avr-nm", str(build.elf)], capture_output=True, text=True, check=True).stdout
    for helper in ("__addsf3", "__mulsf3", "__divsf3", "__fixsfsi", "__floatsisf", "__muldi3"):
        assert helper not in syms, helper


@needs_arm
@pytest.mark.parametrize("name", sorted(n for n in golden.VARIANTS if n.startswith("due-")))
def test_due_runtime_and_generated_code_compile_for_cortex_m3(name, projects, tmp_path):
    """The Arduino SAM core is not in Debian: compile the runtime and every generated header for the M3."""
    proj = projects[name]
    unit = tmp_path / "generated_unit.c"
    unit.write_text('#include "wncs_design.h"\n#include "wncs_protocol.h"\nint wncs_unit_anchor(void) { return WNCS_TS_MS; }\n')
    sources = sorted((proj / "lib" / "wncs").glob("*.c")) + [unit]
    objs = compile_arm_sources(sources, [proj / "include", proj / "lib" / "wncs"], tmp_path / "obj")
    assert len(objs) == len(sources)


@pytest.mark.skipif(shutil.which("pio") is None, reason="platformio not installed")
def test_every_platformio_ini_passes_pio_project_config(projects):
    env = dict(os.environ, PLATFORMIO_CORE_DIR=str(next(iter(projects.values())).parent / ".pio-core"))
    for name, proj in projects.items():
        res = subprocess.run(["pio", "project", "config", "--json-output"], cwd=proj, capture_output=True, text=True, env=env, timeout=120)
        assert res.returncode == 0, (name, res.stderr[-500:])
        board = name.split("-")[0]
        assert f'"env:{board}"' in res.stdout and ("atmelsam" if board == "due" else "atmelavr") in res.stdout


def test_a_board_with_finer_pwm_scales_gains_limits_and_model(monkeypatch, design):
    """A board declaring 12-bit PWM runs its controller in 0..4095 counts: gains and limits x 4095/255,
    the predictor's model input gain / 4095/255 (both shipped boards drive 8-bit PWM today)."""
    import copy

    from wncs.firmware import fixeddesign, request
    from wncs.firmware.boards import Board, load_board

    due = load_board("due")
    data = copy.deepcopy(due.data)
    data["pwm"]["bits"] = 12
    monkeypatch.setattr(request, "load_board", lambda name: Board(name="due12", data=data, path=due.path))
    res = request.resolve_options(design, GenOptions(board="due", role="controller", controller="adaptive-smith", delay_model="dfr"))
    fx = fixeddesign.fixed_design(design, res)
    s = 4095 / 255
    v = fx.values
    assert fx.scale == pytest.approx(s) and v["pwm_full"] == 4095
    assert v["pi_kp"] / 2 ** v["pi_kp_frac"] == pytest.approx(design["controller"]["kp"] * s, rel=1e-8)
    assert v["pi_ki_ts"] / 2 ** v["pi_ki_frac"] == pytest.approx(design["controller"]["ki_ts"] * s, rel=1e-8)
    assert (v["pi_u_min"], v["pi_u_max"], v["pi_threshold"]) == (0, 4095, 4095)
    assert v["plant_b"][1] / 2 ** v["plant_frac"] == pytest.approx(design["plant_discrete"]["num"][1] / s, rel=1e-7)
    # the signal format must hold the largest board duty
    assert fx.sig_q.max_value >= 4095


# --------------------------------------------------------------------------- banners and a user's own design


def test_banners_name_the_design_file_and_the_design(run_gen_firmware, tmp_path):
    """Headers said "from design.json" (whatever the file) and carried no design name; the regenerate
    command lacked --design, so following it rebuilt the thesis design."""
    import json as _json

    from wncs.design.pipeline import load_design

    d = load_design(None)
    d["project"] = "motor2"
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "m2.json").write_text(_json.dumps(d))
    res = run_gen_firmware("--board", "due", "--role", "plant", "--design", "sub/m2.json", "-o", "fw")
    assert res.rc == 0, res.stderr
    head = (tmp_path / "fw" / "include" / "wncs_design.h").read_text().splitlines()[0]
    assert "from sub/m2.json (design 'motor2', sha256 " in head and "design.json" not in head
    assert head.endswith("regenerate: gen-firmware --board due --role plant --design sub/m2.json */")
    readme = (tmp_path / "fw" / "README.md").read_text()
    assert "Generated from `sub/m2.json` (design 'motor2', Ts = 20 ms" in readme
    res = run_gen_firmware("--board", "due", "--role", "plant", "-o", "fw0")
    assert res.rc == 0, res.stderr
    head = (tmp_path / "fw0" / "include" / "wncs_design.h").read_text().splitlines()[0]
    assert "from thesis defaults (design 'thesis-motor', sha256 " in head and "--design" not in head


def test_speed_whole_multiple_only_where_exact():
    """fixeddesign.speed_whole_multiple: rpc >> s for a positive whole multiple of 2^s on 16-bit words (the thesis
    motor's 20480 in Q.13 with signals in Q.5: 80), None otherwise (not a multiple, 32-bit words, s < 0)."""
    from wncs.firmware.fixeddesign import speed_whole_multiple

    assert speed_whole_multiple(20480, 13, 5, 16) == 80
    assert speed_whole_multiple(20481, 13, 5, 16) is None
    assert speed_whole_multiple(20480, 13, 5, 32) is None
    assert speed_whole_multiple(20480, 4, 5, 16) is None
    assert speed_whole_multiple(3, 5, 5, 16) == 3  # s = 0: counts * rpc


@pytest.mark.parametrize("variant", ["uno-plant", "due-controller-pi"])
def test_platformio_names_the_upload_port_to_set(variant):
    """Two boards on one PC: the project shows where to name this node's port (commented: a port that does not
    exist on the user's PC would fail the upload), and configparser reads the file with no such key set."""
    import configparser

    text = golden.render_variant(variant)["platformio.ini"]
    assert ";upload_port = /dev/serial/by-id/" in text and ";monitor_port = /dev/serial/by-id/" in text
    cp = configparser.ConfigParser(inline_comment_prefixes=(";",))
    cp.read_string(text)
    env = cp[f"env:{variant.split('-')[0]}"]
    assert "upload_port" not in env and env["board"]
