"""Chaskey and the link's tags: the Python definition, the portable C and the AVR assembler, against the
published test vectors (tests/data/chaskey, 8 and 12 rounds) and against each other.

The vectors are the authors' (64 messages 00 01 .. of 0..63 bytes under one key: every padding case,
one to four blocks, whole and partial last blocks); the link's one-block tag (``wncs_auth_tag``, K ^ K2
and K2[0] only) is checked against the whole algorithm on random messages of 0..15 bytes and keys. The
AVR build runs in simavr with the AVR layer and with -DWNCS_PORTABLE, and its permutation's cycles are
counted with Timer 1.
"""

from __future__ import annotations

import ctypes
import json
import random
import re
import subprocess

import pytest

from avr_program import NEEDS_CHIP, PRELUDE, build, run_elf
from conftest import DATA, ROOT
from wncs.errors import WncsError
from wncs.firmware import linkauth as L

FIRMWARE = ROOT / "firmware"
VECTORS = json.loads((DATA / "chaskey" / "vectors.json").read_text())
KEY = b"".join(int(w, 16).to_bytes(4, "little") for w in VECTORS["key_words"])
MESSAGE = bytes(range(64))


def _tags(rounds: int) -> list[bytes]:
    return [b"".join(int(w, 16).to_bytes(4, "little") for w in row) for row in VECTORS[f"chaskey_{rounds}"]]


def _random_cases(n: int, seed: int = 7):
    rng = random.Random(seed)
    return [(rng.randbytes(16), rng.randbytes(rng.randrange(16))) for _ in range(n)]


# ============================================================================ Python
@pytest.mark.parametrize("rounds", [8, 12])
def test_python_chaskey_meets_the_published_vectors(rounds):
    assert [L.chaskey(KEY, MESSAGE[:i], rounds) for i in range(64)] == _tags(rounds)


def test_the_test_key_is_the_vectors_key():
    assert L.TEST_KEY == KEY


def test_the_link_tag_is_the_first_word_of_the_tag_and_the_firmware_key_gives_it():
    for key, msg in _random_cases(300):
        tag = L.chaskey(key, msg)
        assert L.link_tag(key, msg) == tag[:4]
        kk2, k2_0 = L.firmware_key(key)
        block = msg + b"\x01" + bytes(15 - len(msg))
        v = L.permute([a ^ int.from_bytes(block[4 * i:4 * i + 4], "little") for i, a in enumerate(kk2)])
        assert (v[0] ^ k2_0).to_bytes(4, "little") == tag[:4]
    with pytest.raises(ValueError, match="shorter than one block"):
        L.link_tag(KEY, bytes(16))


def test_subkeys_reduce_by_the_field_polynomial():
    k = [0, 0, 0, 0x80000000]
    assert L.times_two(k) == [0x87, 0, 0, 0]                   # x^128 = x^7 + x^2 + x + 1
    assert L.times_two([0x80000000, 1, 0, 0]) == [0, 3, 0, 0]   # carries between words


# ============================================================================ key files
def test_a_key_file_round_trips_with_owner_only_mode(tmp_path):
    key = L.generate_key()
    p = L.write_key(tmp_path / "pair.key", key)
    assert L.read_key(p) == key and (p.stat().st_mode & 0o777) == 0o600
    assert re.fullmatch(r"[0-9a-f]{8}", L.key_id(key)) and L.key_id(key) != L.key_id(L.generate_key())
    assert L.key_id(L.TEST_KEY) == L.key_id(bytes(L.TEST_KEY))              # a function of the key alone
    assert key.hex() in p.read_text() and p.read_text().startswith("# wncs link key")


def test_an_existing_key_is_not_replaced_without_force(tmp_path):
    p = L.write_key(tmp_path / "pair.key", L.generate_key())
    old = p.read_text()
    with pytest.raises(WncsError, match="exists; boards built with it would not talk"):
        L.write_key(p, L.generate_key())
    assert p.read_text() == old
    L.write_key(p, L.TEST_KEY, force=True)
    assert L.read_key(p) == L.TEST_KEY


@pytest.mark.parametrize("text, needle", [
    ("", "is not a wncs key file"),
    ("wncs-link-key v1 0011", "is not a wncs key file"),
    ("wncs-link-key v1 " + "00" * 16 + "\nwncs-link-key v1 " + "11" * 16, "is not a wncs key file"),
    ("wncs-link-key v1 " + "zz" * 16, "is not a wncs key file"),
    ("wncs-link-key v1 " + "00" * 16, "one repeated byte"),
])
def test_a_bad_key_file_is_one_line(tmp_path, text, needle):
    p = tmp_path / "k.key"
    p.write_text(text)
    with pytest.raises(WncsError, match=needle) as ei:
        L.read_key(p)
    assert "\n" not in str(ei.value) and str(p) in str(ei.value)


def test_a_readable_key_file_is_read_with_a_warning(tmp_path, capsys):
    p = L.write_key(tmp_path / "pair.key", L.TEST_KEY)
    p.chmod(0o644)
    assert L.read_key(p) == L.TEST_KEY
    assert "can be read by other users; chmod 600" in capsys.readouterr().err


# ============================================================================ portable C on the host
HOST_HARNESS = r"""
#include <stdint.h>
#include "wncs_auth.h"
void h_chaskey(const uint8_t key[16], const uint8_t *m, uint16_t len, uint8_t out[16])
{
    uint32_t k[4], k1[4], k2[4], t[4];
    uint8_t i;
    for (i = 0; i < 4; i++) {
        k[i] = (uint32_t)key[4*i] | ((uint32_t)key[4*i+1] << 8) | ((uint32_t)key[4*i+2] << 16) | ((uint32_t)key[4*i+3] << 24);
    }
    wncs_chaskey_subkeys(k, k1, k2);
    wncs_chaskey(k, k1, k2, m, len, t);
    for (i = 0; i < 16; i++) {
        out[i] = (uint8_t)(t[i / 4] >> (8 * (i % 4)));
    }
}
uint32_t h_tag(const uint32_t kk2[4], uint32_t k2_0, const uint8_t *m, uint8_t len)
{
    wncs_auth_key_t key;
    uint8_t i;
    for (i = 0; i < 4; i++) key.kk2[i] = kk2[i];
    key.k2_0 = k2_0;
    return wncs_auth_tag(&key, m, len);
}
uint8_t h_equal(const uint8_t *t, uint32_t tag) { return wncs_auth_tag_equal(t, tag); }
"""


@pytest.fixture(scope="module")
def host_lib(tmp_path_factory):
    libs = {}
    d = tmp_path_factory.mktemp("auth")
    (d / "h.c").write_text(HOST_HARNESS)
    for rounds in (8, 12):
        so = d / f"auth{rounds}.so"
        subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-shared", "-fPIC",
                        f"-DWNCS_CHASKEY_ROUNDS={rounds}", "-I", str(FIRMWARE), str(d / "h.c"),
                        str(FIRMWARE / "wncs_auth.c"), "-o", str(so)], check=True)
        lib = ctypes.CDLL(str(so))
        lib.h_tag.restype = ctypes.c_uint32
        lib.h_tag.argtypes = [ctypes.POINTER(ctypes.c_uint32), ctypes.c_uint32, ctypes.c_char_p, ctypes.c_uint8]
        lib.h_equal.argtypes, lib.h_equal.restype = [ctypes.c_char_p, ctypes.c_uint32], ctypes.c_uint8
        libs[rounds] = lib
    return libs


@pytest.mark.parametrize("rounds", [8, 12])
def test_portable_c_meets_the_published_vectors(host_lib, rounds):
    out = ctypes.create_string_buffer(16)
    got = []
    for i in range(64):
        host_lib[rounds].h_chaskey(KEY, MESSAGE, i, out)
        got.append(out.raw)
    assert got == _tags(rounds)


def test_portable_c_link_tag_equals_python(host_lib):
    lib = host_lib[12]
    for key, msg in _random_cases(500, seed=11):
        kk2, k2_0 = L.firmware_key(key)
        tag = lib.h_tag((ctypes.c_uint32 * 4)(*kk2), k2_0, msg, len(msg))
        assert tag.to_bytes(4, "little") == L.link_tag(key, msg)
        assert lib.h_equal(tag.to_bytes(4, "little"), tag) == 1
        for bit in range(32):                                   # any one flipped bit is a different tag
            assert lib.h_equal((tag ^ (1 << bit)).to_bytes(4, "little"), tag) == 0


# ============================================================================ AVR in simavr
AVR_MAIN = PRELUDE + r"""
#include "wncs_auth.h"
int main(void)
{
    static const uint32_t k[4] = {0x833D3433UL, 0x009F389FUL, 0x2398E64FUL, 0x417ACF39UL};
    uint32_t k1[4], k2[4], t[4], v[4] = {1u, 2u, 3u, 4u};
    uint8_t m[64], i, j;
    uint16_t t0, t1;
    uart_init();
    wncs_chaskey_subkeys(k, k1, k2);
    for (i = 0; i < 64; i++) m[i] = i;
    TCCR1A = 0; TCCR1B = _BV(CS10);                 /* Timer 1 at the CPU clock: cycles */
    t0 = TCNT1; wncs_chaskey_permute(v); t1 = TCNT1;
    put16((uint16_t)(t1 - t0));
    for (i = 0; i < 64; i++) {
        wncs_chaskey(k, k1, k2, m, i, t);
        for (j = 0; j < 4; j++) put32(t[j]);
    }
    for (;;) { }
}
"""


@NEEDS_CHIP
@pytest.mark.parametrize("rounds", [8, 12])
@pytest.mark.parametrize("layer", ["avr", "portable"])
def test_the_avr_permutation_meets_the_published_vectors(tmp_path, rounds, layer):
    flags = ["-std=gnu11", f"-DWNCS_CHASKEY_ROUNDS={rounds}", "-DWNCS_WORD_BITS=16"]
    if layer == "portable":
        flags.append("-DWNCS_PORTABLE")
    elf = build(tmp_path, AVR_MAIN, include_dirs=[FIRMWARE],
                sources=[FIRMWARE / "wncs_auth.c", FIRMWARE / "arch" / "avr" / "wncs_auth_avr.c"], flags=flags)
    out = run_elf(elf, 2 + 64 * 16, 60_000_000)
    cycles = int.from_bytes(out[:2], "little")
    assert [out[2 + 16 * i:18 + 16 * i] for i in range(64)] == _tags(rounds)
    if layer == "avr":
        # 74 cycles a round, the loads, stores, saves and the call: measured 705 (8) and 1,005 (12)
        assert cycles <= 80 * rounds + 120, cycles
    else:
        assert cycles > 5 * (80 * rounds + 120)                # what the assembler saves
