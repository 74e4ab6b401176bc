"""gen-firmware writes only inside its output folder, and a run cut short can be run again.

The folder's manifest (``.wncs-manifest``) lists what an earlier run wrote, so a rerun can remove
the files it no longer writes. The manifest is data a shared folder can carry: an entry outside the
folder (``../victim.txt``, an absolute path) or a folder inside it that is a symbolic link stops the
run with one line before anything is written or deleted. The manifest is written first (old and new
files), so a run interrupted part-way leaves a folder the next run takes.
"""

from __future__ import annotations

import pytest

from conftest import assert_one_line_error
import goldens as golden
from wncs.errors import WncsError
from wncs.firmware import project
from wncs.firmware.project import MANIFEST, generate

OPTS = golden.VARIANTS["uno-plant"]


@pytest.fixture(scope="module")
def design():
    return golden.thesis_design()


def _snapshot(root):
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() and not p.is_symlink() else None)
            for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize("planted", ["../victim.txt", "ABS"])
def test_a_planted_manifest_deletes_nothing_outside(run_gen_firmware, tmp_path, design, planted):
    out = tmp_path / "fw"
    generate(design, OPTS, out)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    entry = str(victim) if planted == "ABS" else planted
    (out / MANIFEST).write_text((out / MANIFEST).read_text() + entry + "\n")
    before = _snapshot(tmp_path)
    res = run_gen_firmware("--board", "uno", "--role", "plant", "-o", out)
    assert_one_line_error(res, str(out / MANIFEST), "not a plain relative path inside the folder")
    assert _snapshot(tmp_path) == before                       # nothing written, nothing deleted
    assert victim.read_text() == "keep me"


def test_a_symlinked_subfolder_is_refused_and_its_target_untouched(run_gen_firmware, tmp_path, design):
    out, elsewhere = tmp_path / "fw", tmp_path / "elsewhere"
    generate(design, OPTS, out)
    elsewhere.mkdir()
    (elsewhere / "main.cpp").write_text("theirs")
    for p in sorted((out / "src").iterdir()):
        p.unlink()
    (out / "src").rmdir()
    (out / "src").symlink_to(elsewhere, target_is_directory=True)
    before = _snapshot(tmp_path)
    res = run_gen_firmware("--board", "uno", "--role", "plant", "-o", out)
    assert_one_line_error(res, "src is a symbolic link")
    assert _snapshot(tmp_path) == before and (elsewhere / "main.cpp").read_text() == "theirs"


def test_an_interrupted_first_run_can_be_run_again(tmp_path, design, monkeypatch):
    out = tmp_path / "fw"
    real = project.atomic_write_text
    calls = {"n": 0}

    def dies_after_three(path, text, mode=None):
        calls["n"] += 1
        if calls["n"] > 3:                   # the manifest and two files written, then the power goes
            raise KeyboardInterrupt
        return real(path, text, mode=mode)

    monkeypatch.setattr(project, "atomic_write_text", dies_after_three)
    with pytest.raises(KeyboardInterrupt):
        generate(design, OPTS, out)
    monkeypatch.undo()
    assert (out / MANIFEST).is_file() and len(list(out.rglob("*.*"))) < 10
    result = generate(design, OPTS, out)                   # taken: the manifest says it is gen-firmware's
    clean = tmp_path / "clean"
    generate(design, OPTS, clean)
    assert _snapshot(out) == _snapshot(clean)
    assert result.removed == []


def test_a_folder_of_someone_elses_files_is_still_refused(tmp_path, design):
    out = tmp_path / "fw"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(WncsError, match="not written by gen-firmware"):
        generate(design, OPTS, out)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
