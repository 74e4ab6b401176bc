"""The docs are true to the tree: every repository path and every wncs module they name exists.

The READMEs, CONTRIBUTING and docs/ name files (``firmware/wncs_fixed.h``, ``tests/firmware/test_abi.py``) and
modules (``wncs.firmware.fixeddesign.fixed_design``). A rename that forgets a doc fails here, with the doc,
the line and the name. A path may carry a glob (``templates/roles/*.cpp.j2``) or ``<placeholder>`` parts
(``boards/<board>.toml``), which match any name.
"""

from __future__ import annotations

import importlib
import re

import pytest
from conftest import ROOT

DOCS = sorted([ROOT / "README.md", ROOT / "CONTRIBUTING.md", ROOT / "firmware" / "README.md", ROOT / "bench" / "README.md"]
              + list((ROOT / "docs").glob("*.md")))
#: The top-level folders a repository path starts with.
TOP = ("host", "firmware", "templates", "tests", "boards", "bench", "docs", "scripts", ".ci")
_PATH = re.compile(r"(?<![\w./-])((?:" + "|".join(re.escape(t) for t in TOP) + r")/[\w.*/<>{}…-]*[\w*>}…/])")
_MODULE = re.compile(r"(?<![\w./-])(wncs(?:\.[a-z_][a-z0-9_]*)+\*?)(?![\w/-])")
#: File names that look like dotted names (``wncs.toml``).
_FILE_SUFFIXES = (".toml", ".json", ".csv", ".md", ".h", ".c", ".py")


def _names(pattern, text):
    for lineno, line in enumerate(text.splitlines(), 1):
        for m in pattern.finditer(line):
            yield lineno, m.group(1)


def _exists(path: str) -> bool:
    glob = re.sub(r"<[^>]+>|\{[^}]+\}|…", "*", path).rstrip("/")
    if any(ch in glob for ch in "*?["):
        return any(ROOT.glob(glob))
    return (ROOT / glob).exists()


def _resource_packages() -> set[str]:
    """The resource packages of pyproject.toml (``wncs.assets.templates`` ...: importable from a wheel only)."""
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    return set(re.findall(r'"(wncs\.assets\.[a-z]+)"', text))


def _resolves(dotted: str) -> bool:
    if dotted.endswith(_FILE_SUFFIXES) or dotted in _resource_packages():
        return True
    prefix = dotted.endswith("*")
    parts = dotted.rstrip("*").split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ImportError:
            continue
        rest = parts[n:]
        for i, attr in enumerate(rest):
            if prefix and i == len(rest) - 1:
                return any(name.startswith(attr) for name in dir(obj))
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_path_a_doc_names_exists(doc):
    missing = [f"{doc.relative_to(ROOT)}:{n}: {p}" for n, p in _names(_PATH, doc.read_text(encoding="utf-8"))
               if not _exists(p)]
    assert not missing, "paths named in the docs that do not exist:\n" + "\n".join(missing)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_module_a_doc_names_resolves(doc):
    bad = [f"{doc.relative_to(ROOT)}:{n}: {m}" for n, m in _names(_MODULE, doc.read_text(encoding="utf-8"))
           if not _resolves(m)]
    assert not bad, "wncs modules or names in the docs that do not exist:\n" + "\n".join(bad)


def test_the_checks_can_fail():
    assert _exists("firmware/wncs_fixed.h") and _exists("boards/<board>.toml") and _exists("templates/roles/*.cpp.j2")
    assert not _exists("firmware/wncs_codegen.h") and not _exists("boards/<board>.yaml")
    assert _resolves("wncs.abi.ABI_VERSION") and _resolves("wncs.firmware.fixeddesign")
    assert not _resolves("wncs.firmware.codegen") and not _resolves("wncs.abi.NO_SUCH_NAME")
    assert _resolves("wncs.fileio.atomic_write_*") and not _resolves("wncs.fileio.no_such_*")
    assert _resolves("wncs.toml") and _resolves("wncs.assets.templates")
    found = [p for _, p in _names(_PATH, "see `firmware/arch/avr/` and tests/firmware/test_abi.py, not http://x/firmware/y")]
    assert found == ["firmware/arch/avr/", "tests/firmware/test_abi.py"]
