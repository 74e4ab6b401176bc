"""The golden projects: what ``gen-firmware`` renders for the thesis design.

``tests/golden/<variant>/`` holds every generated file of each (board, role,
controller variant) for the built-in thesis design, with a ``.golden``
suffix (they are expected outputs, not sources). ``tests/firmware/test_project.py``
regenerates them in memory and diffs, so CI fails when committed generated
code is stale. Regenerate after an intended change with::

    python tests/goldens.py           # or: WNCS_REGEN_GOLDEN=1 pytest tests/firmware/test_project.py

The runtime copies in ``lib/wncs/`` are not stored per project: the test
checks they equal ``firmware/`` byte for byte, and the generated protocol
and variant headers are stored once (``tests/golden/protocol/``). The design's
compile-time constants ``lib/wncs/wncs_consts.h`` differ per project: each golden
project stores its own (it replaces the runtime's empty default).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from wncs.firmware.project import render_project
from wncs.firmware.request import GenOptions
from wncs.fileio import atomic_write_text

__all__ = ["GOLDEN_DIR", "GENERATED_LIB_HEADERS", "GENERATED_MPY_MODULES", "PROJECT_LIB_HEADERS", "VARIANTS", "MPY_VARIANTS", "ALL_VARIANTS", "AUTH_VARIANTS", "AUTH_PROTOCOL_DIR", "auth_design", "render_variant",
           "golden_files", "regenerate"]

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
SUFFIX = ".golden"
#: The generated headers of ``lib/wncs/`` (the rest of it is a copy of ``firmware/``).
GENERATED_LIB_HEADERS = ("wncs_protocol.h", "wncs_variants.h")
#: The generated modules of a MicroPython project's ``lib/`` (the rest of it is a copy of ``firmware/mpy/``).
GENERATED_MPY_MODULES = ("wncs_protocol.py", "wncs_variants.py")
#: Generated headers of ``lib/wncs/`` that replace a runtime default and differ per project.
PROJECT_LIB_HEADERS = ("wncs_consts.h",)

_OTHER_ROLES = ("plant", "wired", "echo-master", "echo-slave", "ident", "hc05-at")
_CONTROLLER_VARIANTS = (
    ("pi", None),
    ("smith", "exact"),
    ("smith", "dfr"),
    ("adaptive-smith", "dfr"),
    ("adaptive-smith", "pade"),
    ("adaptive-smith", "exact"),
)


def _variants(boards=("due", "uno")):
    out = {}
    for board in boards:
        for role in _OTHER_ROLES:
            out[f"{board}-{role}"] = GenOptions(board=board, role=role)
        for ctl, dm in _CONTROLLER_VARIANTS:
            name = f"{board}-controller-{ctl}" + (f"-{dm}" if dm else "")
            out[name] = GenOptions(board=board, role="controller", controller=ctl, delay_model=dm)
    return out


#: variant name -> the gen-firmware options it stands for (C boards: PlatformIO projects).
VARIANTS = _variants()
#: the same for the MicroPython boards (MicroPython projects; their lib/ holds the runtime copies
#: and the generated wncs_protocol.py, stored once as tests/golden/protocol/wncs_protocol.py.golden).
MPY_VARIANTS = _variants(("pico", "esp32"))
ALL_VARIANTS = {**VARIANTS, **MPY_VARIANTS}
#: the authenticated link (link.auth = chaskey12-32): the frame roles on each kind of board, rendered with the
#: public test-vector key (wncs.firmware.linkauth.TEST_KEY: golden files hold no secret); their generated
#: protocol modules are stored once under tests/golden/protocol/v3/.
AUTH_VARIANTS = {
    f"{name}-auth": ALL_VARIANTS[name]
    for name in ("uno-plant", "uno-controller-adaptive-smith-dfr", "due-plant", "due-controller-pi", "pico-plant",
                 "pico-controller-adaptive-smith-dfr")
}
#: where the authenticated protocol's generated modules are stored
AUTH_PROTOCOL_DIR = GOLDEN_DIR / "protocol" / "v3"


def thesis_design() -> dict:
    """The built-in thesis-motor design every golden file is rendered from."""
    from wncs.design.pipeline import load_design

    return load_design(None)


def auth_design(design: dict | None = None) -> dict:
    """The thesis design with the authenticated link."""
    import copy

    d = copy.deepcopy(design or thesis_design())
    d["link"]["auth"] = "chaskey12-32"
    return d


def render_variant(name: str, design: dict | None = None) -> dict:
    """Render one golden variant: relative path -> text (every file of the project)."""
    if name in AUTH_VARIANTS:
        from wncs.firmware.linkauth import TEST_KEY

        files, _, _ = render_project(auth_design(design), AUTH_VARIANTS[name], design_source="thesis defaults",
                                     key=TEST_KEY)
        return files
    files, _, _ = render_project(design or thesis_design(), ALL_VARIANTS[name], design_source="thesis defaults")
    return files


def golden_files(files: dict) -> dict:
    """The files a golden project stores (generated ones; not the runtime copies, not the protocol header)."""
    own = {f"lib/wncs/{h}" for h in PROJECT_LIB_HEADERS}
    return {rel: text for rel, text in files.items() if not rel.startswith("lib/") or rel in own}


def regenerate(root: Path = GOLDEN_DIR) -> int:
    """Rewrite every golden project; returns the number of files changed."""
    design = thesis_design()
    changed = 0
    keep = set()


    def store(name: str, files: dict) -> int:
        n = 0
        for rel, text in golden_files(files).items():
            path = root / name / (rel + SUFFIX)
            keep.add(path)
            n += atomic_write_text(path, text)
        return n

    for name in ALL_VARIANTS:
        files = render_variant(name, design)
        changed += store(name, files)
        if name in MPY_VARIANTS:
            for module in GENERATED_MPY_MODULES:
                path = root / "protocol" / (module + SUFFIX)
                keep.add(path)
                changed += atomic_write_text(path, files[f"lib/{module}"])
        else:
            for header in GENERATED_LIB_HEADERS:
                path = root / "protocol" / (header + SUFFIX)
                keep.add(path)
                changed += atomic_write_text(path, files[f"lib/wncs/{header}"])
    for name in AUTH_VARIANTS:
        files = render_variant(name, design)
        changed += store(name, files)
        for lib_rel in ("lib/wncs/wncs_protocol.h", "lib/wncs_protocol.py"):
            if lib_rel in files:
                path = root / "protocol" / "v3" / (Path(lib_rel).name + SUFFIX)
                keep.add(path)
                changed += atomic_write_text(path, files[lib_rel])
    for path in root.rglob("*" + SUFFIX):
        if path not in keep and path.parent.name != "numeric":
            path.unlink()
            changed += 1
    for d in sorted(root.iterdir()) if root.is_dir() else []:
        if d.is_dir() and d.name not in ALL_VARIANTS and d.name not in AUTH_VARIANTS and d.name not in ("protocol", "numeric"):
            shutil.rmtree(d)
    return changed


if __name__ == "__main__":  # pragma: no cover
    n = regenerate()
    print(f"golden projects regenerated under {GOLDEN_DIR} ({n} file(s) changed)")
    sys.exit(0)
