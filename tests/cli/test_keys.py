"""The pair's key on the command line: `wncs keygen`, the key `wncs design` writes, what gen-firmware reads."""

from __future__ import annotations

import json
import stat

from conftest import assert_one_line_error
from wncs.firmware import linkauth as L


def _mode(p) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_keygen_writes_a_private_key_and_keeps_an_existing_one(run_cli, tmp_path):
    res = run_cli("keygen", "-o", "pair.key")
    assert res.rc == 0, res.stderr
    key = L.read_key(tmp_path / "pair.key")
    assert _mode(tmp_path / "pair.key") == 0o600 and f"key id {L.key_id(key)}" in res.stdout
    again = run_cli("keygen", "-o", "pair.key")
    assert_one_line_error(again, "pair.key exists", "--force")
    assert L.read_key(tmp_path / "pair.key") == key
    assert run_cli("keygen", "-o", "pair.key", "--force").rc == 0
    assert L.read_key(tmp_path / "pair.key") != key


def test_design_writes_the_key_beside_the_design_and_gen_firmware_reads_it(run_cli, run_gen_firmware, tmp_path):
    res = run_cli("design", "-o", "d.json", "-q")
    assert res.rc == 0, res.stderr
    d = json.loads((tmp_path / "d.json").read_text())
    assert d["link"]["auth"] == "chaskey12-32"
    key = L.read_key(tmp_path / "d.key")
    assert key.hex() not in (tmp_path / "d.json").read_text()          # the design can be shared
    assert run_cli("design", "-o", "d.json", "-q").rc == 0 and L.read_key(tmp_path / "d.key") == key  # kept
    for board, role, keyfile in (("uno", "plant", "include/wncs_key.h"), ("pico", "controller", "wncs_key.py")):
        out = tmp_path / f"fw-{board}"
        r = run_gen_firmware("--board", board, "--role", role, "--design", "d.json", "-o", out)
        assert r.rc == 0, r.stderr
        man = json.loads((out / "wncs-project.json").read_text())
        assert man["link"]["auth"] == "chaskey12-32" and man["link"]["key_id"] == L.key_id(key)
        assert _mode(out / keyfile) == 0o600 and keyfile in (out / ".gitignore").read_text()
        assert key.hex() not in "".join(p.read_text() for p in out.rglob("*") if p.is_file())   # only K ^ K2 in it
    # a role without frames needs no key
    (tmp_path / "d.key").rename(tmp_path / "elsewhere.key")
    assert run_gen_firmware("--board", "uno", "--role", "hc05-at", "--design", "d.json", "-o", "fw-at").rc == 0
    res = run_gen_firmware("--board", "uno", "--role", "plant", "--design", "d.json", "-o", "fw-nokey")
    assert_one_line_error(res, "d.json", "link is authenticated", "--key FILE")
    assert not (tmp_path / "fw-nokey").exists()
    ok = run_gen_firmware("--board", "uno", "--role", "plant", "--design", "d.json", "--key", "elsewhere.key",
                          "-o", "fw-key")
    assert ok.rc == 0, ok.stderr


def test_a_key_for_an_unauthenticated_design_is_refused(run_cli, run_gen_firmware, tmp_path):
    assert run_cli("keygen", "-o", "k.key").rc == 0
    res = run_gen_firmware("--board", "uno", "--role", "plant", "--key", "k.key", "-o", "fw")
    assert_one_line_error(res, "--key k.key", "not authenticated", "link.auth = none")
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    res = run_cli("design", "-o", "d.json", "--key", "bad.key")
    assert_one_line_error(res, "bad.key is not a wncs key file", "wncs keygen")
    assert not (tmp_path / "d.json").exists()
