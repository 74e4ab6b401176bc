"""docs/thesis-errata.md cites real tests: every `tests/<stage>/test_file.py::test_name` it names exists."""

import re

from conftest import ROOT


def test_every_cited_test_exists():
    text = (ROOT / "docs" / "thesis-errata.md").read_text(encoding="utf-8")
    cited = re.findall(r"`(tests/\w+/test_\w+\.py)::(test_\w+)`", text)
    assert len(cited) >= 30
    missing = []
    for fname, test in cited:
        path = ROOT / fname
        if not path.is_file() or not re.search(rf"^\s*def {test}\b", path.read_text(encoding="utf-8"), re.M):
            missing.append(f"{fname}::{test}")
    assert not missing, f"errata cite tests that do not exist: {missing}"
