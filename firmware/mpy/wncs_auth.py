"""Chaskey-12 and the link's 32-bit tags for MicroPython: the twin of wncs_auth.c (wncs.firmware.linkauth).

A 32-bit word is kept as its two 16-bit halves, so every intermediate is below 2^30: a small int on a
32-bit port (31-bit small ints), no heap allocation per tag. A frame's tag is one padded block:

    tag = word 0 of pi(K ^ K2 ^ block) ^ K2[0],   block = the MAC message, 0x01, zeros (16 bytes)

``key`` is the project's ``wncs_key.KEY``: K ^ K2 and K2[0] as ten halves (high, low), from the generator.
"""

# the real module on MicroPython (its compiler takes @micropython.native by name), the stand-in on CPython
from wncs_fixed import micropython  # noqa: F401

__all__ = ["ROUNDS", "Tagger"]

#: Rounds of the permutation (Chaskey-12; the tests set 8 to meet the original Chaskey's vectors too).
ROUNDS = 12


class Tagger:
    """The link's tags under one key: :meth:`block` and :meth:`put32` build the MAC message, :meth:`tag`
    computes into four bytes, :meth:`check` compares with four bytes of a frame (every byte, no early exit)."""

    def __init__(self, key, rounds=ROUNDS):
        self.key = tuple(key)
        self.rounds = rounds
        self.blk = bytearray(16)
        self.out = bytearray(4)

    def block(self, src, start, n):
        """The MAC message's first ``n`` bytes from ``src[start:]`` into the block; returns the next free
        position (the caller may append more with :meth:`put32`, then calls :meth:`tag` with the length)."""
        b = self.blk
        for i in range(n):
            b[i] = src[start + i]
        return n

    def put32(self, pos, hi, lo):
        """A 32-bit value given as its 16-bit halves, little endian at ``pos``; returns ``pos + 4``."""
        b = self.blk
        b[pos] = lo & 0xFF
        b[pos + 1] = lo >> 8
        b[pos + 2] = hi & 0xFF
        b[pos + 3] = hi >> 8
        return pos + 4

    @micropython.native
    def tag(self, length):
        """The tag of the block's first ``length`` (< 16) bytes, into ``self.out`` (little endian)."""
        b = self.blk
        b[length] = 0x01
        for i in range(length + 1, 16):
            b[i] = 0
        k = self.key
        h0 = k[0] ^ ((b[3] << 8) | b[2])
        l0 = k[1] ^ ((b[1] << 8) | b[0])
        h1 = k[2] ^ ((b[7] << 8) | b[6])
        l1 = k[3] ^ ((b[5] << 8) | b[4])
        h2 = k[4] ^ ((b[11] << 8) | b[10])
        l2 = k[5] ^ ((b[9] << 8) | b[8])
        h3 = k[6] ^ ((b[15] << 8) | b[14])
        l3 = k[7] ^ ((b[13] << 8) | b[12])
        for _ in range(self.rounds):
            # v0 += v1
            l0 += l1
            h0 = (h0 + h1 + (l0 >> 16)) & 0xFFFF
            l0 &= 0xFFFF
            # v1 = rotl(v1, 5) ^ v0
            t = ((h1 << 5) | (l1 >> 11)) & 0xFFFF
            l1 = (((l1 << 5) | (h1 >> 11)) & 0xFFFF) ^ l0
            h1 = t ^ h0
            # v0 = rotl(v0, 16)
            t = h0
            h0 = l0
            l0 = t
            # v2 += v3
            l2 += l3
            h2 = (h2 + h3 + (l2 >> 16)) & 0xFFFF
            l2 &= 0xFFFF
            # v3 = rotl(v3, 8) ^ v2
            t = ((h3 << 8) | (l3 >> 8)) & 0xFFFF
            l3 = (((l3 << 8) | (h3 >> 8)) & 0xFFFF) ^ l2
            h3 = t ^ h2
            # v0 += v3
            l0 += l3
            h0 = (h0 + h3 + (l0 >> 16)) & 0xFFFF
            l0 &= 0xFFFF
            # v3 = rotl(v3, 13) ^ v0
            t = ((h3 << 13) | (l3 >> 3)) & 0xFFFF
            l3 = (((l3 << 13) | (h3 >> 3)) & 0xFFFF) ^ l0
            h3 = t ^ h0
            # v2 += v1
            l2 += l1
            h2 = (h2 + h1 + (l2 >> 16)) & 0xFFFF
            l2 &= 0xFFFF
            # v1 = rotl(v1, 7) ^ v2
            t = ((h1 << 7) | (l1 >> 9)) & 0xFFFF
            l1 = (((l1 << 7) | (h1 >> 9)) & 0xFFFF) ^ l2
            h1 = t ^ h2
            # v2 = rotl(v2, 16)
            t = h2
            h2 = l2
            l2 = t
        h0 ^= k[8]
        l0 ^= k[9]
        o = self.out
        o[0] = l0 & 0xFF
        o[1] = l0 >> 8
        o[2] = h0 & 0xFF
        o[3] = h0 >> 8
        return o

    @micropython.native
    def check(self, length, frame, off):
        """1 if ``frame[off:off + 4]`` is the tag of the block's first ``length`` bytes."""
        o = self.tag(length)
        d = (o[0] ^ frame[off]) | (o[1] ^ frame[off + 1]) | (o[2] ^ frame[off + 2]) | (o[3] ^ frame[off + 3])
        return 1 if d == 0 else 0
