"""wncs.fileio: the shared readers and the output rules (one line per problem, nothing half-written)."""

from __future__ import annotations

import pytest

from wncs import fileio
from wncs.errors import WncsError


@pytest.mark.parametrize("data, needle", [
    (b"\xff\xfe{}", "invalid UTF-8 at byte 0"),
    (b'{"a": 1}\x00', "NUL bytes"),
])
def test_read_text_names_a_binary_file(tmp_path, data, needle):
    p = tmp_path / "f"
    p.write_bytes(data)
    for reader in (fileio.read_text, fileio.read_json, fileio.read_toml):
        with pytest.raises(WncsError, match=needle) as ei:
            reader(p, "design file")
        assert "\n" not in str(ei.value) and "design file" in str(ei.value)


def test_readers_parse_and_name_syntax_errors(tmp_path):
    p = tmp_path / "f"
    p.write_bytes("\ufeff".encode() + b'{"a": [1, 2]}')          # a BOM, as Windows editors write
    assert fileio.read_json(p) == {"a": [1, 2]}
    p.write_text('a = 1\n[b]\nc = "x"\n')
    assert fileio.read_toml(p) == {"a": 1, "b": {"c": "x"}}
    with pytest.raises(WncsError, match="is not valid JSON"):
        fileio.read_json(p)
    p.write_text('{"a": 1}')
    with pytest.raises(WncsError, match="is not valid TOML"):
        fileio.read_toml(p)
    with pytest.raises(WncsError, match="does not exist"):
        fileio.read_text(tmp_path / "missing")
    with pytest.raises(WncsError, match="is a folder"):
        fileio.read_text(tmp_path)


def test_check_output_file(tmp_path):
    assert fileio.check_output_file(tmp_path / "new" / "deeper" / "o.csv") == tmp_path / "new" / "deeper" / "o.csv"
    assert not (tmp_path / "new").exists()                             # a check creates nothing
    (tmp_path / "f").write_text("x")
    for bad, needle in [(tmp_path, "is a folder"), (tmp_path / "f" / "o.csv", "is not a folder"), ("  ", "needs a file")]:
        with pytest.raises(WncsError, match=needle):
            fileio.check_output_file(bad, "-o")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]          # no probe file left


def test_claim_folder_is_the_gen_firmware_rule(tmp_path):
    assert fileio.claim_folder(tmp_path / "new", ".m", "tool") == set()
    (tmp_path / "empty").mkdir()
    assert fileio.claim_folder(tmp_path / "empty", ".m", "tool") == set()
    (tmp_path / "ours").mkdir()
    fileio.write_manifest(tmp_path / "ours", ".m", ["b.png", "README.md"])
    assert fileio.claim_folder(tmp_path / "ours", ".m", "tool") == {"README.md", "b.png"}
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("x")
    with pytest.raises(WncsError, match=r"not empty and was not written by tool \(it holds notes.txt\)"):
        fileio.claim_folder(tmp_path / "theirs", ".m", "tool")
    (tmp_path / "ide").mkdir()
    (tmp_path / "ide" / ".vscode").mkdir()
    assert fileio.claim_folder(tmp_path / "ide", ".m", "tool", ignore=(".vscode",)) == set()
    with pytest.raises(WncsError, match="not a folder"):
        fileio.claim_folder(tmp_path / "theirs" / "notes.txt", ".m", "tool")
