"""The variant registry (wncs.registry): one place for every variant name and shared size.

* no variant name is a string literal anywhere in host/wncs outside registry.py (AST scan);
* the generated C header carries exactly the registry's values, and the C runtime has no copy;
* the registry's members behave as the strings users type.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess

import pytest

from conftest import ROOT
from wncs import registry as R
from wncs.errors import WncsError
from wncs.firmware import variants

PKG = ROOT / "host" / "wncs"
FW = ROOT / "firmware"

ENUMS = [R.ControllerKind, R.DelayModel, R.AntiWindup, R.SmithMode, R.Role, R.SetpointSource, R.NetworkPreset, R.Discretisation,
         R.OpenLoop, R.BoardKind, R.EncoderPull, R.LinkDirection, R.PredictorModel]
#: Every name a user types for a variant.
VARIANT_NAMES = {m.value for e in ENUMS for m in e}
#: Variant names that are also the names of data fields: design.json / wncs.toml sections and keys
#: (``design["plant"]``, ``cfg["controller"]``, ``design["smith"]``, ``setpoint.profile``), board pins
#: (``pins.pot``), template-context keys (``ctx["pi"]``, ``ctx["adaptive"]``), SimConfig fields and
#: table headers (``"controller"``, ``"thesis"``). As a bare string they mostly name the field, so
#: they are flagged only where they act as a variant: in a comparison (``==``, ``!=``, ``in``, also
#: inside the tuple compared against) and as a parameter default. Every other variant name is
#: flagged wherever it appears.
FIELD_NAMES = {"plant", "controller", "smith", "pi", "profile", "pot", "adaptive", "thesis",
               "micropython",  # also the [micropython] section of a board file and the VM command
               "encoder"}      # also a board's pins.encoder and [encoder] section


def _docstring_nodes(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def _variant_positions(tree: ast.AST) -> set[int]:
    """Constants compared against (``a == "pi"``, ``k in ("smith", ...)``) or used as a parameter default."""
    out = set()

    def mark(node):
        if isinstance(node, ast.Constant):
            out.add(id(node))
        elif isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            for e in node.elts:
                mark(e)

    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            for operand in (node.left, *node.comparators):
                mark(operand)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            for d in (*node.args.defaults, *node.args.kw_defaults):
                if d is not None:
                    mark(d)
    return out


def variant_literals(source: str, where: str = "<string>") -> list[str]:
    """``where:line: 'name'`` for every string constant that spells a variant name (see FIELD_NAMES)."""
    tree = ast.parse(source)
    docs, as_variant = _docstring_nodes(tree), _variant_positions(tree)
    hits = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Constant) and isinstance(node.value, str)) or id(node) in docs:
            continue
        if node.value in VARIANT_NAMES and (node.value not in FIELD_NAMES or id(node) in as_variant):
            hits.append((node.lineno, node.col_offset, f"{where}:{node.lineno}: {node.value!r}"))
    return [h for _, _, h in sorted(hits)]


def test_the_scan_finds_what_it_should():
    src = '''"""Docstring naming pi and 'dfr' is fine."""
x = "adaptive-smith"
if kind == "pi": pass
y = c in ("smith", "exact")
z = design["plant"]["num"]
w = {"controller": 1}
v = d.get("smith", {})
u = {"pade": 1}
f"{'dfr'}"
def f(mode="thesis", role=None): pass
cols = ("controller", "network")
'''
    hits = variant_literals(src)
    assert [h.split(": ", 1)[1] for h in hits] == ["'adaptive-smith'", "'pi'", "'smith'", "'exact'", "'pade'", "'dfr'",
                                                   "'thesis'"]


def test_no_variant_name_is_a_string_literal_outside_the_registry():
    hits = []
    for path in sorted(PKG.rglob("*.py")):
        if path.name == "registry.py" and path.parent == PKG:
            continue
        hits += variant_literals(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT)))
    assert not hits, "variant names typed outside wncs/registry.py (use the registry's members):\n" + "\n".join(hits)


def test_members_are_the_strings_users_type():
    assert R.ControllerKind.ADAPTIVE_SMITH == "adaptive-smith"
    assert f"{R.DelayModel.DFR}" == "dfr" and str(R.Role.HC05_AT) == "hc05-at"
    assert json.dumps({"m": R.SmithMode.ADAPTIVE}) == '{"m": "adaptive"}'
    assert R.DelayModel("pade") is R.DelayModel.PADE
    for e in ENUMS:
        for m in e:
            assert m.description, m
            assert isinstance(m.thesis, str), m


def test_variant_relations():
    assert [k.value for k in R.FIRMWARE_CONTROLLERS] == ["pi", "smith", "adaptive-smith"]
    assert [k.value for k in R.PREDICTOR_CONTROLLERS] == ["smith", "adaptive-smith"]
    assert [m.controller.value for m in R.SmithMode] == ["pi", "smith", "adaptive-smith"]
    assert [m.value for m in R.FIRMWARE_DELAY_MODELS] == ["exact", "pade", "dfr"]
    assert [m.c_id for m in R.FIRMWARE_DELAY_MODELS] == [0, 1, 2]
    assert sorted(m.value for m in R.SERIES_DELAY_MODELS) == sorted(m.value for m in R.DelayModel if m.series)
    assert len(R.SERIES_DELAY_MODELS) == 6  # Table 4.2
    assert [m.c_id for m in R.AntiWindup] == [0, 1, 2, 3]
    assert [r.value for r in R.LOOP_ROLES] == ["controller", "wired"]
    assert R.Role.ECHO_MASTER.template == "echo_master" and R.Role.ECHO_MASTER.macro == "ECHO_MASTER"
    with pytest.raises(WncsError, match=r"^unknown --controller 'lqr'; choose one of pi, smith, adaptive-smith$"):
        R.ControllerKind.parse("lqr", "--controller", R.FIRMWARE_CONTROLLERS)
    with pytest.raises(WncsError):
        R.DelayModel.MARSHALL.c_name  # noqa: B018 - no firmware realisation


def test_shared_sizes_follow_from_their_bit_widths():
    assert R.DUTY_Q12_MAX == 4095 and R.MODEL_FULL_SCALE == 255 and R.TABLE_MAX_MS == 511
    assert R.RTT_RING == 32 and R.SMITH_RING == 32 and R.LOST_FRAMES_MAX == R.SMITH_RING - 1
    assert R.HOLD_SATURATED_MS == 255  # hold_ms is a uint8_t on the wire
    from wncs.firmware.protocol import PROTOCOL

    hold = next(f for f, _ in PROTOCOL.message("sensor").offsets() if f.name == "hold_ms")
    assert hold.max == R.HOLD_SATURATED_MS


def test_generated_header_and_module_carry_the_registry(tmp_path):
    text = variants.render_c()
    defs = dict(re.findall(r"^#define (WNCS_\w+) (\w+)", text, flags=re.M))
    defs.pop("WNCS_VARIANTS_H", None)
    assert defs == {f"WNCS_{name}": f"{value}u" for name, value, _ in variants.constants()}
    # the MicroPython module: the same names (without WNCS_) and values, and nothing else
    from wncs.sim.mpyref import load_runtime

    mod = load_runtime().wncs_variants
    assert {k: v for k, v in vars(mod).items() if k.isupper()} == {n: v for n, v, _ in variants.constants()}
    # compile it and read the values back through the preprocessor of the host compiler
    (tmp_path / variants.HEADER).write_text(text)
    prog = tmp_path / "p.c"
    prog.write_text('#include <stdio.h>\n#include "wncs_variants.h"\nint main(void) {\n'
                    + "".join(f'    printf("{n} %u\\n", (unsigned){n});\n' for n in defs) + "    return 0;\n}\n")
    exe = tmp_path / "p"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(tmp_path), str(prog), "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    got = dict(line.split() for line in subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines())
    assert got == {n: str(int(v.rstrip("u"))) for n, v in defs.items()}
    assert int(got["WNCS_SMITH_DFR"]) == R.DelayModel.DFR.c_id and int(got["WNCS_AW_BACKCALC"]) == R.AntiWindup.BACKCALC.c_id


def test_the_runtime_has_no_second_definition():
    names = [f"WNCS_{n}" for n, _, _ in variants.constants()]
    for src in sorted(FW.rglob("*.[ch]")) + sorted(FW.rglob("*.cpp")):
        text = src.read_text(encoding="utf-8")
        for n in names:
            assert not re.search(rf"^\s*#\s*define\s+{n}\b", text, flags=re.M), f"{src.name} defines {n} itself"
    for header in ("wncs_rtt.h", "wncs_smith.h", "wncs_pi.h", "wncs_fixed.h"):
        assert '#include "wncs_variants.h"' in (FW / header).read_text(encoding="utf-8"), header
    # nor the MicroPython runtime: its shared constants come from the generated wncs_variants.py
    for src in sorted((FW / "mpy").glob("wncs_*.py")):
        text = src.read_text(encoding="utf-8")
        for n, v, _ in variants.constants():
            assert not re.search(rf"^{n[6:] if n.startswith('SMITH_') else n}\s*=\s*{v}\b", text, flags=re.M), \
                f"{src.name} defines {n} = {v} itself"
    # no hand-typed Q12 full scale or ring size in the templates either
    for tpl in sorted((ROOT / "templates").rglob("*.j2")):
        text = tpl.read_text(encoding="utf-8")
        assert not re.search(r"\b4095u?\b|\b2047u?\b|\b511u\b", text), tpl.name
