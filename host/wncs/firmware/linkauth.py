"""The link's authentication: Chaskey-12 MACs truncated to 32 bits, and the pair's key.

Chaskey (Mouha et al., "Chaskey: an efficient MAC algorithm for 32-bit microcontrollers", SAC 2014)
is a permutation-based MAC of 128-bit key, state and block, made of 32-bit additions, rotations and
xors: no table, no multiplication, a few hundred instructions per block on an 8-bit AVR. Chaskey-12
(Mouha, "Chaskey: a MAC algorithm for microcontrollers -- status update and proposal of Chaskey-12",
ePrint 2015/1182; ISO/IEC 29192-6:2019) runs the permutation 12 rounds instead of 8. This module is
the definition the firmware mirrors bit for bit (``firmware/wncs_auth.c``, the AVR permutation in
``firmware/arch/avr``, the MicroPython ``wncs_auth.py``); ``tests/firmware/test_linkauth.py`` checks it
against the published test vectors of both round counts (``tests/data/chaskey``).

The algorithm (paper, Algorithm 1): the key K gives the subkeys K1 = 2K and K2 = 4K (times x in
GF(2^128) mod x^128 + x^7 + x^2 + x + 1, :func:`times_two`). A message is cut into 16-byte blocks
m_1..m_n read as four little-endian 32-bit words; the state starts at K, each block but the last is
xored in and permuted; the last block is xored in with K1 if it is whole, else padded (a 0x01 byte,
then zeros) and xored in with K2; after a last permutation the state xored with that subkey is the
128-bit tag, of which a truncated tag keeps the first bytes.

Every frame of the link is authenticated by one block: the messages are 13 and 15 bytes, so the tag
is ``pi(K ^ K2 ^ pad(m)) ^ K2`` truncated to its first word -- the firmware keeps only ``K ^ K2`` and
the first word of K2 (:func:`firmware_key`). What each frame's MAC covers is defined with the protocol
(:mod:`wncs.firmware.protocol`, ``PROTOCOL_AUTH``).

The key is 16 random bytes (:func:`secrets.token_bytes`), one per pair of boards, in a key file of
its own (:func:`write_key`, mode 0600), never in the design: a design can be shared, the key not.
"""

from __future__ import annotations

import hashlib
import os
import re
import secrets
import sys
from pathlib import Path

from wncs.errors import WncsError

__all__ = [
    "ROUNDS",
    "TAG_BYTES",
    "KEY_BYTES",
    "KEY_FILE_HEADER",
    "permute",
    "times_two",
    "subkeys",
    "chaskey",
    "link_tag",
    "firmware_key",
    "key_id",
    "generate_key",
    "format_key",
    "parse_key",
    "write_key",
    "read_key",
    "TEST_KEY",
    "KEY_FILES",
    "render_c_key",
    "render_py_key",
    "GITIGNORE",
]

#: Rounds of the permutation: Chaskey-12.
ROUNDS = 12
#: Bytes of the truncated tag each frame carries.
TAG_BYTES = 4
#: Bytes of a key.
KEY_BYTES = 16
#: The key file's one non-comment line starts with this.
KEY_FILE_HEADER = "wncs-link-key v1"

_M32 = 0xFFFFFFFF


def _rotl(x: int, b: int) -> int:
    return ((x << b) | (x >> (32 - b))) & _M32


def permute(v, rounds: int = ROUNDS) -> list[int]:
    """The Chaskey permutation pi on four 32-bit words (paper, fig. 2: one round is four additions, six
    rotations by 5, 16, 8, 13, 7, 16 and four xors)."""
    v0, v1, v2, v3 = (int(x) & _M32 for x in v)
    for _ in range(rounds):
        v0 = (v0 + v1) & _M32
        v1 = _rotl(v1, 5) ^ v0
        v0 = _rotl(v0, 16)
        v2 = (v2 + v3) & _M32
        v3 = _rotl(v3, 8) ^ v2
        v0 = (v0 + v3) & _M32
        v3 = _rotl(v3, 13) ^ v0
        v2 = (v2 + v1) & _M32
        v1 = _rotl(v1, 7) ^ v2
        v2 = _rotl(v2, 16)
    return [v0, v1, v2, v3]


def times_two(k) -> list[int]:
    """2 K in GF(2^128) (the paper's key schedule): a left shift of the 128-bit little-endian K, the
    bit shifted out reduced by x^7 + x^2 + x + 1 (0x87)."""
    k = [int(x) & _M32 for x in k]
    return [((k[0] << 1) & _M32) ^ (0x87 if k[3] >> 31 else 0),
            ((k[1] << 1) | (k[0] >> 31)) & _M32,
            ((k[2] << 1) | (k[1] >> 31)) & _M32,
            ((k[3] << 1) | (k[2] >> 31)) & _M32]


def _words(b: bytes) -> list[int]:
    return [int.from_bytes(b[i:i + 4], "little") for i in range(0, 16, 4)]


def subkeys(key: bytes) -> tuple[list[int], list[int], list[int]]:
    """(K, K1, K2) as words: K1 = 2 K, K2 = 4 K."""
    if len(key) != KEY_BYTES:
        raise ValueError("a Chaskey key is 16 bytes")
    k = _words(key)
    k1 = times_two(k)
    return k, k1, times_two(k1)


def chaskey(key: bytes, message: bytes, rounds: int = ROUNDS) -> bytes:
    """The 16-byte Chaskey tag of ``message`` (any length) under the 16-byte ``key``."""
    k, k1, k2 = subkeys(bytes(key))
    message = bytes(message)
    v = list(k)
    n = len(message)
    whole = (n - 1) // 16 if n else 0                 # blocks before the last
    for i in range(whole):
        v = permute([a ^ b for a, b in zip(v, _words(message[16 * i:16 * i + 16]))], rounds)
    last = message[16 * whole:]
    if n and len(last) == 16:
        sub = k1
    else:
        sub = k2
        last = last + b"\x01" + bytes(15 - len(last))
    v = permute([a ^ b ^ c for a, b, c in zip(v, _words(last), sub)], rounds)
    return b"".join((a ^ c).to_bytes(4, "little") for a, c in zip(v, sub))


def link_tag(key: bytes, message: bytes) -> bytes:
    """The :data:`TAG_BYTES`-byte tag a frame carries: the first bytes of ``chaskey(key, message)``. The
    link's messages are shorter than a block (the firmware computes the one padded block)."""
    if len(message) >= 16:
        raise ValueError("a link MAC message is shorter than one block (16 bytes)")
    return chaskey(key, message)[:TAG_BYTES]


def firmware_key(key: bytes) -> tuple[list[int], int]:
    """What a node keeps of the key: the words of K ^ K2 and the first word of K2.

    A message shorter than a block is one padded block xored with K2 on top of the initial state K, and
    only the first word of the final K2 xor survives the truncation to 32 bits."""
    k, _, k2 = subkeys(bytes(key))
    return [a ^ b for a, b in zip(k, k2)], k2[0]


def key_id(key: bytes) -> str:
    """A short public name of a key (8 hex digits of a SHA-256 of it): which key a project was built with,
    shown in its manifest and README, without giving the key away."""
    return hashlib.sha256(b"wncs-link-key-id\x00" + bytes(key)).hexdigest()[:8]


def generate_key() -> bytes:
    """16 bytes from the operating system's random source."""
    return secrets.token_bytes(KEY_BYTES)


def format_key(key: bytes) -> str:
    """The text of a key file."""
    return ("# wncs link key: the secret shared by one controller and one plant board. Keep it private:\n"
            "# anyone with it can drive the motor. Build both boards with it: gen-firmware --key FILE\n"
            f"{KEY_FILE_HEADER} {bytes(key).hex()}\n")


_KEY_LINE = re.compile(r"wncs-link-key v1 ([0-9a-fA-F]{32})")


def parse_key(text: str, where: str = "key file") -> bytes:
    """The key of a key file's text; one line naming what is wrong otherwise."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) != 1 or not _KEY_LINE.fullmatch(lines[0]):
        raise WncsError(f"{where} is not a wncs key file (one line '{KEY_FILE_HEADER} <32 hex digits>'); "
                        "make one with `wncs keygen -o FILE`")
    key = bytes.fromhex(_KEY_LINE.fullmatch(lines[0]).group(1))
    if key == bytes(KEY_BYTES) or len(set(key)) == 1:
        raise WncsError(f"{where} holds a key of one repeated byte, which is no secret; make one with `wncs keygen`")
    return key


def write_key(path, key: bytes, force: bool = False) -> Path:
    """Write ``key`` to the key file ``path``, readable by its owner only (mode 0600), atomically.

    An existing key file is not replaced unless ``force``: boards built with it would stop talking to
    boards built with a new one.
    """
    from wncs.fileio import atomic_write_text, check_output_file

    path = check_output_file(path, "--key", "pair.key")
    if path.exists() and not force:
        raise WncsError(f"{path} exists; boards built with it would not talk to boards built with a new key. "
                        "Keep it, or pass --force to replace it")
    atomic_write_text(path, format_key(key), mode=0o600)
    return path


def read_key(path) -> bytes:
    """The key of the key file ``path`` (one line naming what is wrong otherwise); a warning on stderr if
    other users may read it."""
    from wncs.fileio import read_text

    path = Path(path)
    key = parse_key(read_text(path, "key file", max_bytes=4096), f"key file {path}")
    try:
        if os.stat(path).st_mode & 0o077:
            print(f"wncs: warning: key file {path} can be read by other users; chmod 600 {path}", file=sys.stderr)
    except OSError:
        pass
    return key


#: The key of the published test vectors (Chaskey's reference code): for tests and golden files only,
#: never for a pair of boards (it is public).
TEST_KEY = b"".join(w.to_bytes(4, "little") for w in (0x833D3433, 0x009F389F, 0x2398E64F, 0x417ACF39))


#: A generated project's key files (the pair's key in the node's language): mode 0600, kept out of git.
KEY_FILES = ("include/wncs_key.h", "wncs_key.py")

_SECRET = ("SECRET: the key of one pair of boards. Anyone with it can drive the motor: do not share this "
           "file or commit it (the project's .gitignore leaves it out).")


def render_c_key(key: bytes, banner_c: str) -> str:
    """``include/wncs_key.h``: the node's part of the key (:func:`firmware_key`) and its public id."""
    kk2, k2_0 = firmware_key(key)
    words = ", ".join(f"0x{w:08X}UL" for w in kk2)
    return (f"{banner_c}\n/* {_SECRET} */\n#ifndef WNCS_KEY_H\n#define WNCS_KEY_H\n\n"
            f"#define WNCS_LINK_KEY_ID \"{key_id(key)}\" /* the key's public name (wncs-project.json, README) */\n"
            "/* K ^ K2 and K2[0] (wncs.firmware.linkauth.firmware_key): all a node needs for the link's one-block tags */\n"
            f"#define WNCS_LINK_KEY {{ {{ {words} }}, 0x{k2_0:08X}UL }}\n\n#endif /* WNCS_KEY_H */\n")


def render_py_key(key: bytes, banner_py: str) -> str:
    """``wncs_key.py``: the same for MicroPython, as 16-bit halves (small ints on a 32-bit port)."""
    kk2, k2_0 = firmware_key(key)
    halves = [h for w in (*kk2, k2_0) for h in (w >> 16, w & 0xFFFF)]
    return (f"{banner_py}\n# {_SECRET}\n\nKEY_ID = {key_id(key)!r}  # the key's public name\n"
            "# K ^ K2 and K2[0] as (high, low) 16-bit halves (wncs.firmware.linkauth.firmware_key)\n"
            f"KEY = ({', '.join(f'0x{h:04X}' for h in halves)})\n")


#: A generated project's ``.gitignore``: the key file, and the build folders.
GITIGNORE = "# the pair's key (wncs_key.*) never goes into version control; nor do build folders\n" \
            "include/wncs_key.h\nwncs_key.py\n.pio/\n"
