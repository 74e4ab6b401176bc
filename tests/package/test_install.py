"""A wheel of wncs, installed into a fresh virtual environment, is a complete tool outside the source tree.

The wheel is built from this checkout (``pip wheel --no-build-isolation``, the setuptools of the
test environment), installed without dependencies into a new venv in a temporary folder, and run
from a folder that has no source tree above it. The new venv sees the test environment's
third-party packages (numpy, scipy, control, jinja2 ...) through a ``.pth`` line, so nothing is
downloaded; ``wncs`` itself comes only from the wheel (the test checks ``wncs.__file__``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
from pathlib import Path

import pytest
from conftest import ROOT


pytestmark = pytest.mark.toolchain


def _run(cmd, cwd, env, timeout=600):
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd}: rc {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv with the wncs wheel installed; returns (bin dir, clean env, work dir)."""
    base = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MPLBACKEND"] = "Agg"
    wheels = base / "wheels"
    # from a copy of the tracked files, as a clean clone has them: setuptools reuses a build/ folder of the
    # checkout, whose copies may be older than the sources
    src = base / "src"
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout.split(b"\0")
    for rel in filter(None, (t.decode() for t in tracked)):
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels), str(src)],
         base, env)
    (whl,) = wheels.glob("wncs-*.whl")
    vdir = base / "venv"
    venv.EnvBuilder(with_pip=False).create(vdir)
    vbin = vdir / "bin"
    vpy = vbin / "python"
    purelib = subprocess.run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    # the test environment's third-party packages, but not its (editable) wncs
    deps = sysconfig.get_paths()["purelib"]
    Path(purelib, "wncs_test_deps.pth").write_text(deps + "\n", encoding="utf-8")
    _run([sys.executable, "-m", "pip", "--python", str(vpy), "install", "--no-deps", "-q", str(whl)], base, env)
    work = base / "work"
    work.mkdir()
    env["PATH"] = str(vbin) + os.pathsep + env.get("PATH", "")
    return vbin, env, work


def test_wheel_holds_templates_runtime_and_boards(installed):
    vbin, env, work = installed
    out = _run([str(vbin / "python"), "-c",
                "import wncs, json; from wncs.assets import templates_dir, runtime_dir, boards_dir, mpy_runtime_dir;"
                "print(json.dumps([wncs.__file__, str(templates_dir()), str(runtime_dir()), str(boards_dir()),"
                " str(mpy_runtime_dir())]))"],
               work, env).stdout
    paths = json.loads(out)
    venv_root = str(vbin.parent)
    for p in paths:
        assert p.startswith(venv_root), f"{p} is not inside the fresh venv: the wheel is not self-contained"
    tdir, rdir, bdir, mdir = map(Path, paths[1:])
    assert (tdir / "roles" / "controller.cpp.j2").is_file()
    assert (tdir / "protocol" / "wncs_protocol.h.j2").is_file()
    assert {p.name for p in rdir.glob("wncs_*.c")} >= {"wncs_pi.c", "wncs_rtt.c", "wncs_smith.c", "wncs_df1.c"}
    assert (rdir / "host" / "wncs_host.cpp").is_file()
    assert sorted(p.name for p in mdir.glob("*.py")) == sorted(p.name for p in (ROOT / "firmware" / "mpy").glob("*.py"))
    assert {p.name for p in (mdir / "host").glob("*.py")} == {"machine.py", "select.py", "time.py", "wncs_emu.py"}
    # the 32-bit VM's port, usermod included: `python -m wncs.sim.vm32` builds it from an installed wheel
    port = ROOT / "firmware" / "mpy" / "vm32"
    assert ({p.relative_to(mdir / "vm32") for p in (mdir / "vm32").rglob("*") if p.is_file()}
            >= {p.relative_to(port) for p in port.rglob("*") if p.is_file()})
    assert (tdir / "mpy" / "main.py.j2").is_file()
    assert sorted(p.name for p in bdir.glob("*.toml")) == sorted(p.name for p in (ROOT / "boards").glob("*.toml"))


def test_installed_tool_designs_generates_and_simulates(installed):
    vbin, env, work = installed
    _run([str(vbin / "wncs"), "design", "-o", "design.json"], work, env)
    boards = sorted(p.stem for p in (ROOT / "boards").glob("*.toml"))
    roles = ("plant", "controller", "wired", "echo-master", "echo-slave", "ident", "hc05-at")
    for board in boards:
        for role in roles:
            out = work / f"fw-{board}-{role}"
            _run([str(vbin / "gen-firmware"), "--board", board, "--role", role, "--design", "design.json", "-o", str(out)],
                 work, env)
            if tomllib.loads((ROOT / "boards" / f"{board}.toml").read_text())["board"].get("kind") == "micropython":
                assert (out / "main.py").is_file() and (out / "lib" / "wncs_node.py").is_file()
            else:
                assert (out / "platformio.ini").is_file() and (out / "src" / "main.cpp").is_file()
                assert (out / "lib" / "wncs").is_dir()
    res = _run([str(vbin / "wncs"), "simulate", "--design", "design.json", "--duration", "2", "--json"], work, env)
    metrics = json.loads(res.stdout)
    assert metrics["iae"] > 0 and metrics["controller"]


def test_unknown_board_lists_the_real_boards(installed):
    vbin, env, work = installed
    proc = subprocess.run([str(vbin / "gen-firmware"), "--board", "mega", "--role", "plant", "-o", "x"], cwd=work, env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    for b in sorted(p.stem for p in (ROOT / "boards").glob("*.toml")):
        assert b in line, line


def test_user_board_file_by_path(installed, tmp_path):
    vbin, env, work = installed
    mine = work / "myboard.toml"
    mine.write_text((ROOT / "boards" / "uno.toml").read_text(encoding="utf-8"), encoding="utf-8")
    out = work / "fw-mine"
    _run([str(vbin / "gen-firmware"), "--board", "./myboard.toml", "--role", "plant", "-o", str(out)], work, env)
    # the banner's regenerate command repeats the board file as given
    assert "--board ./myboard.toml --role plant" in (out / "platformio.ini").read_text(encoding="utf-8")
