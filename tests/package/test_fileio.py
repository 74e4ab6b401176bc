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


# ----------------------------------------------------------------------------- contained manifests


@pytest.mark.parametrize("entry", ["../victim.txt", "/ABS/victim.txt", "a/../../victim.txt", "./x", "a//b", "a\\b",
                                   ""])
def test_a_manifest_entry_outside_the_folder_stops_the_claim(tmp_path, entry):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("mine")
    entry = entry.replace("/ABS", str(tmp_path))
    (out / ".m").write_text("src/main.cpp\n" + entry + ("\n" if entry else "x\n\n"))
    if not entry:          # an empty line is only a blank line: not an entry
        assert fileio.claim_folder(out, ".m", "tool") == {"src/main.cpp", "x"}
        return
    with pytest.raises(WncsError, match=r"\.m lists .* not a plain relative path inside the folder; delete"):
        fileio.claim_folder(out, ".m", "tool")
    assert victim.read_text() == "mine"


def test_a_manifest_reached_through_a_linked_folder_is_refused(tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (elsewhere / "main.cpp").write_text("theirs")
    (out / "src").symlink_to(elsewhere)
    (out / ".m").write_text("src/main.cpp\n")
    with pytest.raises(WncsError, match=r"src is a symbolic link"):
        fileio.claim_folder(out, ".m", "tool")
    with pytest.raises(WncsError, match=r"cannot write src/main.cpp: .*src is a symbolic link"):
        fileio.check_writable_tree(out, ["src/main.cpp"])
    (out / ".m").unlink()
    (out / ".m").symlink_to(elsewhere / "main.cpp")
    with pytest.raises(WncsError, match=r"\.m is a symbolic link"):
        fileio.claim_folder(out, ".m", "tool")
    assert (elsewhere / "main.cpp").read_text() == "theirs"


# ----------------------------------------------------------------------------- bounded inputs


def test_an_input_larger_than_its_limit_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(fileio.MAX_INPUT_BYTES["json"] + 1)          # a sparse file: no time, no disk
    with pytest.raises(WncsError, match=r"design file .*big.json is 8.0 MiB, more than the 8 MiB wncs reads"):
        fileio.read_json(big, "design file")
    with pytest.raises(WncsError, match=r"more than the 1 MiB"):
        fileio.read_text(big, "data file", max_bytes=1 << 20)


@pytest.mark.parametrize("kind, text", [
    ("json", "[" * 100_000 + "]" * 100_000),
    ("json", '{"a":' * 40 + "1" + "}" * 40),
    ("toml", "a = " + "[" * 5_000 + "]" * 5_000 + "\n"),
    ("toml", "x = " + "{ a = " * 40 + "1" + " }" * 40 + "\n"),
])
def test_nesting_is_bounded_with_one_line(tmp_path, kind, text):
    p = tmp_path / f"deep.{kind}"
    p.write_text(text)
    read = fileio.read_json if kind == "json" else fileio.read_toml
    with pytest.raises(WncsError, match=rf"nested deeper than {fileio.MAX_NESTING} levels") as ei:
        read(p, "input")
    assert "\n" not in str(ei.value)


def test_nesting_within_the_limit_is_read(tmp_path):
    p = tmp_path / "ok.json"
    p.write_text('{"a":' * 10 + "1" + "}" * 10)
    assert fileio.read_json(p)["a"]["a"]["a"]["a"]["a"]["a"]["a"]["a"]["a"]["a"] == 1
