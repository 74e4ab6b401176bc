"""Shared test fixtures.

``run_cli`` runs the real console entry point in a subprocess (so exit codes,
stderr lines and the absence of tracebacks are what a user sees).
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


@dataclass
class CliResult:
    rc: int
    stdout: str
    stderr: str


def _run(module_args, cwd, input_text=None, timeout=300):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "host") + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("MPLBACKEND", "Agg")
    proc = subprocess.run(
        [sys.executable, *module_args],
        cwd=cwd,
        env=env,
        input=input_text,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture
def run_cli(tmp_path):
    """Run ``wncs ARGS...`` in ``tmp_path``; returns rc, stdout, stderr."""

    def run(*args, cwd=None, input_text=None, timeout=300):
        return _run(["-m", "wncs", *map(str, args)], cwd or tmp_path, input_text, timeout)

    return run


@pytest.fixture
def run_gen_firmware(tmp_path):
    """Run ``gen-firmware ARGS...`` in ``tmp_path``."""

    def run(*args, cwd=None, timeout=300):
        code = "import sys; from wncs.cli import gen_firmware_main; sys.exit(gen_firmware_main(sys.argv[1:]))"
        return _run(["-c", code, *map(str, args)], cwd or tmp_path, None, timeout)

    return run


def assert_raises_one_line(fn, *needles: str) -> None:
    """``fn()`` raises WncsError with one line (no newline) naming each of ``needles``."""
    from wncs.errors import WncsError

    with pytest.raises(WncsError) as exc:
        fn()
    msg = str(exc.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, msg


def assert_one_line_error(res: CliResult, *needles: str) -> None:
    """A bad input: non-zero exit, one line on stderr naming the problem, no traceback."""
    assert res.rc != 0, res
    lines = [l for l in res.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, f"expected one error line, got: {res.stderr!r}"
    assert "Traceback" not in res.stderr
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
