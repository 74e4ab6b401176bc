"""The design ABI (wncs.abi): one typed declaration of what crosses from a design to every target.

* every golden project's include/wncs_design.h (C), wncs_design.py (MicroPython) and manifest
  (the emulator's view) carry exactly the ABI's values of its groups, and the C and MicroPython
  projects of one variant at one word size carry the same set and the same integers;
* a value out of its range is refused by the generator with one line naming it and where it
  comes from, and by the C compiler (the header's static asserts) at exactly the same bound;
* a project of another ABI version is refused by the C compiler, the MicroPython runtime and the
  emulator, each with one line.
"""

from __future__ import annotations

import re
import subprocess

import pytest

import goldens as golden
from conftest import ROOT
from wncs import abi
from wncs.errors import WncsError
from wncs.firmware import variants
from wncs.firmware.fixeddesign import fixed_design
from wncs.firmware.request import GenOptions, resolve_options
from wncs.sim.mpyref import load_design, load_runtime

IDS = {f"WNCS_{n}": v for n, v, _ in variants.constants()}


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


def _c_values(header: str) -> dict:
    """ABI name -> value of every ABI define and array in a generated wncs_design.h."""
    out = {}
    for p in abi.PARAMS:
        if p.is_array:
            m = re.search(rf"\b{p.c_macro}\[[^\]]+\][^=]*= \{{(.*?)\}};", header, re.S)
            if m:
                out[p.name] = tuple(int(x) for x in re.findall(r"\(?(-?\d+)(?: - 1\))?[uUL]*", m.group(1)))
        else:
            m = re.search(rf"^#define {p.c_macro} (\S+)", header, re.M)
            if m:
                lit = m.group(1)
                out[p.name] = IDS[lit] if lit in IDS else int(lit.rstrip("UL").rstrip("u"))
    return out


def _py_values(text: str) -> dict:
    mod = load_design(text)
    return {p.name: (tuple(getattr(mod, p.py_name)) if p.is_array else getattr(mod, p.py_name))
            for p in abi.PARAMS if hasattr(mod, p.py_name)}


@pytest.mark.parametrize("name", sorted(golden.ALL_VARIANTS))
def test_every_target_carries_exactly_the_abi_values(name, design):
    opts = golden.ALL_VARIANTS[name]
    fx = fixed_design(design, resolve_options(design, opts))
    want = {k: (tuple(v) if isinstance(v, (list, tuple)) else v) for k, v in fx.values.items()}
    assert set(want) == {p.name for p in abi.params(fx.groups)}
    files = golden.render_variant(name, design)
    if "include/wncs_design.h" in files:
        assert _c_values(files["include/wncs_design.h"]) == want
    else:
        assert _py_values(files["wncs_design.py"]) == want
    import json

    view = json.loads(files["wncs-project.json"])["design_abi"]
    assert view["version"] == abi.ABI_VERSION and view["groups"] == [str(g) for g in fx.groups]
    assert view["values"] == {k: v for k, v in want.items() if not abi.param(k).is_array}
    assert view["arrays"] == {k: len(v) for k, v in want.items() if abi.param(k).is_array}


@pytest.mark.parametrize("variant", ["controller-adaptive-smith-dfr", "controller-smith-exact", "controller-pi", "plant",
                                     "wired"])
def test_the_uno_and_a_micropython_board_get_the_same_set_and_integers(variant, design):
    """Both the 16-bit profile with 8-bit control counts: the MicroPython node is bit-exact with the Uno's C
    (the values that differ are the board's own: its link rate)."""
    uno = _c_values(golden.render_variant(f"uno-{variant}", design)["include/wncs_design.h"])
    pico = _py_values(golden.render_variant(f"pico-{variant}", design)["wncs_design.py"])
    assert uno.pop("word_bits") == pico.pop("word_bits") == 16
    assert {k for k in uno if uno[k] != pico.get(k)} <= {"link_baud"}
    assert uno.keys() == pico.keys() and len(uno) >= 24


def _values(design, board="uno", **kw):
    return dict(fixed_design(design, resolve_options(design, GenOptions(board=board, role="controller", **kw))).values)


@pytest.mark.parametrize("name, value, needle", [
    ("missed_frames_stop", 255, "missed_frames_stop = 255 (from link.failsafe_s"),
    ("overdue_ms", 20, "overdue_ms = 20 (from link.overdue_s"),
    ("profile_len", 300, "profile_len = 300"),
    ("ts_ms", 256, "ts_ms = 256 (from ts"),
    ("pi_u_min", 300, "pi_u_min = 300"),
    ("smith_kind", 7, "smith_kind = 7 (from delay.model) must be one of 0, 1, 2"),
    ("word_bits", 24, "word_bits = 24"),
])
def test_validate_refuses_a_value_out_of_range_with_one_line(design, name, value, needle):
    v = _values(design, controller="adaptive-smith", delay_model="dfr")
    v[name] = value
    with pytest.raises(WncsError, match=re.escape(needle)) as e:
        abi.validate(v)
    assert "\n" not in str(e.value)


def test_validate_refuses_missing_extra_and_malformed_values(design):
    v = _values(design, controller="adaptive-smith", delay_model="dfr")
    with pytest.raises(WncsError, match="tau_ms .* is missing"):
        abi.validate({k: x for k, x in v.items() if k != "tau_ms"})
    with pytest.raises(WncsError, match=f"bogus are not values of the design ABI v{abi.ABI_VERSION}"):
        abi.validate(dict(v, bogus=1))
    with pytest.raises(WncsError, match="plant_a has 2 entries, the design ABI wants plant_order = 1"):
        abi.validate(dict(v, plant_a=(1, 2)))
    with pytest.raises(WncsError, match="profile_ms\\[1\\] = 1.5 is not an integer"):
        abi.validate(dict(v, profile_ms=(0, 1.5, 8000, 12000)))
    with pytest.raises(WncsError, match="times must increase"):
        abi.validate(dict(v, profile_ms=(0, 8000, 8000, 12000)))


def test_a_hostile_project_name_is_refused_before_anything_is_rendered(design):
    for name in ("x */ system(\"id\"); /*", "a\nb", "{{ 7*7 }}", "x" * 65):
        with pytest.raises(WncsError, match="^project "):
            fixed_design(dict(design, project=name), resolve_options(design, GenOptions(board="uno", role="plant")))
    fixed_design(dict(design, project="motor-2 v1.0_a"), resolve_options(design, GenOptions(board="uno", role="plant")))


def _compile(header_text: str, tmp_path, name: str):
    """Compile a translation unit that includes the edited header with the project's runtime."""
    files = golden.render_variant("uno-controller-adaptive-smith-dfr")
    proj = tmp_path / name
    for rel, text in files.items():
        (proj / rel).parent.mkdir(parents=True, exist_ok=True)
        (proj / rel).write_text(text)
    (proj / "include" / "wncs_design.h").write_text(header_text)
    unit = proj / "unit.c"
    unit.write_text('#include "wncs_design.h"\nint main(void) { return (int)wncs_node_cfg.ts_ms; }\n')
    return subprocess.run(["gcc", "-std=c99", "-fsyntax-only", "-DWNCS_WORD_BITS=16", "-I", str(proj / "include"),
                           "-I", str(proj / "lib" / "wncs"), str(unit)], capture_output=True, text=True)


@pytest.mark.parametrize("macro, good, bad, needle", [
    ("WNCS_MISSED_FRAMES_STOP", "254u", "255u", "missed_frames_stop out of its range 1..254"),
    ("WNCS_OVERDUE_MS", "19u", "20u", "overdue_ms out of its range 1..ts_ms - 1"),
    ("WNCS_PI_U_MIN", "255", "256", "pi_u_min out of its range -32767..pi_u_max"),
    ("WNCS_DESIGN_ABI_VERSION", f"{abi.ABI_VERSION}u", "99u", "generated for another design ABI"),
])
def test_the_c_compiler_holds_the_same_bounds(macro, good, bad, needle, tmp_path, design):
    """The header's static asserts refuse exactly where abi.validate does: the last good value compiles."""
    header = golden.render_variant("uno-controller-adaptive-smith-dfr", design)["include/wncs_design.h"]
    assert re.search(rf"^#define {macro} ", header, re.M)
    for value, ok in ((good, True), (bad, False)):
        text = re.sub(rf"^#define {macro} \S+", f"#define {macro} {value}", header, flags=re.M)
        r = _compile(text, tmp_path, f"{macro}-{value}")
        assert (r.returncode == 0) == ok, r.stderr
        if not ok:
            assert needle in r.stderr


def test_the_micropython_runtime_refuses_another_abi(design):
    rt = load_runtime(32)
    text = golden.render_variant("pico-plant", design)["wncs_design.py"]
    d = load_design(text)
    rt.wncs_node.check_design(d)
    d.ABI_VERSION = abi.ABI_VERSION + 1
    with pytest.raises(ValueError, match=f"design ABI v{abi.ABI_VERSION + 1}, this runtime .* reads v{abi.ABI_VERSION}: regenerate"):
        rt.wncs_node.PlantNode(object(), d)


def test_the_abi_table_is_consistent():
    """Every name in a range or length resolves; every const parameter has a WNCS_K_ name the runtime may use."""
    used = set()
    for src in (ROOT / "firmware").glob("wncs_*.[ch]"):
        used |= set(re.findall(r"\bWNCS_K_[A-Z0-9_]+\b", src.read_text()))
    consts = {p.const_name for p in abi.PARAMS if p.const}
    used = {n for n in used if not n.endswith("_")}  # WNCS_K_PI_ ## name: a token-pasting prefix
    assert used - {"WNCS_K_PI", "WNCS_K_SMITH"} <= consts, "the runtime reads a constant the ABI does not declare"
    assert abi.evaluate("2 * word_bits - 2 - sig_frac", {"word_bits": 16, "sig_frac": 5}) == 25
    with pytest.raises(AssertionError):
        abi.evaluate("__import__('os')", {})
