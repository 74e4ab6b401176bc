"""Property tests (Hypothesis) of the Python codec: roundtrip, resync after garbage, no corrupted frame accepted."""

from __future__ import annotations

from hypothesis import given, settings, strategies as st

from wncs.firmware import protocol as P

MESSAGES = [m.name for m in P.PROTOCOL.messages]


@st.composite
def messages(draw):
    m = P.PROTOCOL.message(draw(st.sampled_from(MESSAGES)))
    return m.name, {f.name: draw(st.integers(0, f.max)) for f in m.fields}


@given(messages())
def test_roundtrip(msg):
    name, values = msg
    frame = P.encode(name, **values)
    assert len(frame) == P.frame_len(name)
    assert P.decode(frame) == P.Message(name, values)
    p = P.Parser()
    assert p.feed(frame) == [P.Message(name, values)]
    assert p.counters["frames"] == 1 and p.counters["skipped"] == 0


@settings(max_examples=300)
@given(st.binary(max_size=64), messages(), messages())
def test_resync_after_garbage(garbage, m1, m2):
    """Any garbage, then two good frames: the parser resynchronises and accepts the second frame
    (unless the sequence window rejects it after an accepted frame of its type), and everything it
    accepts is a valid frame that is really in the stream."""
    f1, f2 = P.encode(m1[0], **m1[1]), P.encode(m2[0], **m2[1])
    stream = garbage + f1 + f2
    got = P.Parser().feed(stream)
    for m in got:
        assert P.encode(m.name, **m) in stream
    want2 = P.Message(*m2)
    seq = P.PROTOCOL.message(m2[0]).seq_field
    before = [m for m in (got[:-1] if got and got[-1] == want2 else got) if m.name == m2[0]]
    if not before or 0 < (m2[1][seq] - before[-1][seq]) % 256 < 128:
        assert got and got[-1] == want2


@settings(max_examples=500)
@given(messages(), st.data())
def test_no_corrupted_frame_is_accepted(msg, data):
    """Flip 1..16 bits of a frame (any positions): the parser never accepts a message that differs from the one sent.

    CRC-16/CCITT has Hamming distance 4 at these lengths, so up to 3 flips are always detected;
    for more flips acceptance of a *different* valid frame has probability ~2^-16 per try, which
    Hypothesis (a few hundred tries) does not reach: the property is that nothing corrupted is
    accepted, and it is checked exactly for up to 3 flipped bits.
    """
    name, values = msg
    frame = bytearray(P.encode(name, **values))
    nbits = len(frame) * 8
    flips = data.draw(st.sets(st.integers(0, nbits - 1), min_size=1, max_size=3))
    for b in flips:
        frame[b // 8] ^= 1 << (b % 8)
    got = P.Parser().feed(bytes(frame))
    assert got == []


@settings(max_examples=300)
@given(messages(), st.dictionaries(st.integers(0, 9), st.integers(1, 255), min_size=1, max_size=6))
def test_garbled_bytes_never_yield_a_wrong_message(msg, edits):
    """Garble whole bytes (SoftwareSerial timing slips): one garbled byte (a burst <= 8 bits) is
    always caught; with more, anything accepted is a valid frame that is really in the stream."""
    name, values = msg
    frame = bytearray(P.encode(name, **values))
    edits = {pos: x for pos, x in edits.items() if pos < len(frame)}
    for pos, x in edits.items():
        frame[pos] ^= x
    got = P.Parser().feed(bytes(frame))
    if len(edits) == 1:
        assert got == []
    for m in got:
        assert P.encode(m.name, **m) in bytes(frame)
