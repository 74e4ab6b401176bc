"""Fuzzing in CI: libFuzzer with ASan + UBSan on the C frame parser, the plant's gate and the node steps.

The targets (tests/fuzz/*.c) check their invariants with abort(); a crash, a sanitizer report or a
violated invariant makes libFuzzer exit non-zero with the input that caused it. Each run is bounded
(``-runs`` and ``-max_total_time``; ``WNCS_FUZZ_RUNS`` / ``WNCS_FUZZ_SECONDS`` override the defaults
of 1 000 000 inputs and 50 s). The parser target starts from a corpus of valid frame streams made
with the Python codec (a fuzzer alone rarely hits a 16-bit CRC), which it then mutates.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import ROOT
import goldens as golden

from wncs.firmware import protocol as P

FUZZ = ROOT / "tests" / "fuzz"
FIRMWARE = ROOT / "firmware"
RUNS = int(os.environ.get("WNCS_FUZZ_RUNS", "1000000"))
SECONDS = int(os.environ.get("WNCS_FUZZ_SECONDS", "50"))
FLAGS = ["-g", "-O1", "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all", "-std=c99",
         "-Wall", "-Wextra", "-Werror"]


def _clang_fuzzer_works(tmp: Path) -> bool:
    if shutil.which("clang") is None:
        return False
    src = tmp / "probe.c"
    src.write_text("#include <stdint.h>\n#include <stddef.h>\n"
                   "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { (void)d; (void)n; return 0; }\n")
    res = subprocess.run(["clang", *FLAGS, str(src), "-o", str(tmp / "probe")], capture_output=True, text=True)
    return res.returncode == 0


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    if not _clang_fuzzer_works(d):
        pytest.skip("needs Debian clang with libFuzzer (clang, libclang-rt-dev; scripts/setup.sh)")
    P.write_c(d / "wncs_protocol.h")
    return d


def _run(binary: Path, corpus: Path) -> str:
    res = subprocess.run([str(binary), f"-runs={RUNS}", f"-max_total_time={SECONDS}", "-print_final_stats=1",
                          f"-artifact_prefix={binary.parent}/", str(corpus)],
                         capture_output=True, text=True, timeout=SECONDS + 120)
    tail = res.stderr[-3000:]
    assert res.returncode == 0, tail
    m = re.search(r"Done (\d+) runs", res.stderr)
    assert m, tail
    # bounded by time on a loaded machine (~900 000 inputs in 50 s on a shared 2-core box): it must
    # at least have run 10 000 inputs (or all that were asked for)
    assert int(m.group(1)) >= min(RUNS, 10000), tail
    return res.stderr


def _valid_stream(rng: random.Random) -> bytes:
    out = bytearray()
    for _ in range(rng.randint(1, 6)):
        if rng.random() < 0.5:
            out += P.encode("sensor", sample=rng.randrange(256), counts=rng.randrange(65536), echo=rng.randrange(256),
                            hold_ms=rng.randrange(256), status=rng.randrange(32))
        else:
            out += P.encode("control", seq=rng.randrange(256), answer=rng.randrange(256), duty=rng.randrange(4096))
        if rng.random() < 0.3:
            out += bytes(rng.randrange(256) for _ in range(rng.randint(1, 4)))
    return bytes(out)


def test_fuzz_frame_parser(fuzz_dir):
    binary = fuzz_dir / "fuzz_parser"
    subprocess.run(["clang", *FLAGS, "-I", str(fuzz_dir), "-I", str(FIRMWARE), str(FUZZ / "fuzz_parser.c"), "-o", str(binary)],
                   check=True, capture_output=True)
    corpus = fuzz_dir / "corpus-parser"
    corpus.mkdir()
    rng = random.Random(9)
    for i in range(32):
        (corpus / f"seed{i:02d}").write_bytes(_valid_stream(rng))
    _run(binary, corpus)


def test_fuzz_freshness_gate(fuzz_dir):
    binary = fuzz_dir / "fuzz_fresh"
    subprocess.run(["clang", *FLAGS, "-I", str(FIRMWARE), str(FUZZ / "fuzz_fresh.c"), str(FIRMWARE / "wncs_fresh.c"),
                    "-o", str(binary)], check=True, capture_output=True)
    corpus = fuzz_dir / "corpus-fresh"
    corpus.mkdir()
    _run(binary, corpus)


@pytest.mark.parametrize("variant", ["uno-controller-adaptive-smith-dfr", "due-controller-adaptive-smith-dfr"])
def test_fuzz_node_steps(fuzz_dir, variant):
    """The controller and plant steps of firmware/wncs_node.c on garbage link bytes (tests/fuzz/fuzz_node.c),
    with a generated project's node configuration at its word size (16 bits: Uno, 32: Due)."""
    proj = fuzz_dir / variant
    for rel, text in golden.render_variant(variant).items():
        f = proj / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    lib = proj / "lib" / "wncs"
    binary = fuzz_dir / f"fuzz_node_{variant}"
    word = 16 if variant.startswith("uno") else 32
    res = subprocess.run(["clang", *FLAGS, f"-DWNCS_WORD_BITS={word}", "-I", str(proj / "include"), "-I", str(lib),
                          str(FUZZ / "fuzz_node.c"), *map(str, sorted(lib.glob("*.c"))), "-o", str(binary)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    corpus = fuzz_dir / f"corpus-{variant}"
    corpus.mkdir()
    rng = random.Random(11)
    for i in range(32):
        (corpus / f"seed{i:02d}").write_bytes(bytes([rng.randrange(256)]) + _valid_stream(rng))
    _run(binary, corpus)


def test_fuzz_target_catches_a_broken_parser(fuzz_dir, tmp_path):
    """The parser target can fail: with only the CRC's low byte checked (an 8-bit check) it finds an
    accepted corrupted frame."""
    header = (fuzz_dir / "wncs_protocol.h").read_text()
    broken = header.replace(" || p->buf[(uint8_t)(len - 1u)] != (uint8_t)(crc >> 8)", "")
    assert broken != header
    (tmp_path / "wncs_protocol.h").write_text(broken)
    binary = tmp_path / "fuzz_broken"
    subprocess.run(["clang", *FLAGS, "-I", str(tmp_path), "-I", str(FIRMWARE), str(FUZZ / "fuzz_parser.c"),
                    "-o", str(binary)], check=True, capture_output=True)
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    (corpus / "seed").write_bytes(_valid_stream(random.Random(1)))
    res = subprocess.run([str(binary), "-runs=200000", "-max_total_time=30", f"-artifact_prefix={tmp_path}/",
                          str(corpus)], capture_output=True, text=True, timeout=150)
    assert res.returncode != 0 and "deadly signal" in res.stderr
