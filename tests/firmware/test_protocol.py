"""The link protocol: generated C header vs the Python codec, and the log-line formats.

The C side is the generated ``wncs_protocol.h`` compiled by the host gcc into a
small driver (bytes on stdin, text on stdout); the driver's source is generated
here from the same definition so every message is exercised.
"""

from __future__ import annotations

import random
import shutil
import subprocess

import pytest

from avr_program import PRELUDE, run_program
from conftest import ROOT
from wncs.errors import WncsError
from wncs.firmware import protocol as P

#: The runtime's folder: the protocol header includes its architecture selector (wncs_arch.h, arch/).
RUNTIME = ROOT / "firmware"

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-Wsign-conversion", "-Wshadow"]


def _driver_source() -> str:
    """C driver: ``parse`` (stdin bytes -> accepted messages + counters), ``decode``
    (hex frame per line -> message or "invalid"), ``encode`` (name + values per line -> hex)."""
    msgs = P.PROTOCOL.messages
    out = ['#include <stdio.h>', '#include <stdlib.h>', '#include <string.h>', '#include "wncs_protocol.h"', ""]
    # print a message
    out.append("static void print_msg(uint8_t id, const wncs_msg_t *u) {")
    out.append("    switch (id) {")
    for m in msgs:
        fmt = " ".join(["%lu"] * len(m.fields))
        args = ", ".join(f"(unsigned long)u->{m.name}.{f.name}" for f in m.fields)
        out.append(f'    case WNCS_MSG_{m.name.upper()}: printf("{m.name} {fmt}\\n", {args}); break;')
    out.append('    default: printf("?\\n");')
    out.append("    }")
    out.append("}")
    out.append("static int hexval(int c) { if (c >= '0' && c <= '9') return c - '0'; "
               "if (c >= 'a' && c <= 'f') return c - 'a' + 10; return -1; }")
    out.append("int main(int argc, char **argv) {")
    out.append("    char line[512];")
    out.append('    if (argc > 1 && strcmp(argv[1], "parse") == 0) {')
    out.append("        wncs_parser_t p; int c; wncs_parser_init(&p);")
    out.append("        while ((c = getchar()) != EOF) { uint8_t id = wncs_parser_feed(&p, (uint8_t)c); "
               "if (id) print_msg(id, &p.msg); }")
    cfmt = " ".join(f"{c}=%lu" for c in P.COUNTERS)
    cargs = ", ".join(f"(unsigned long)p.counters.{c}" for c in P.COUNTERS)
    out.append(f'        printf("counters {cfmt}\\n", {cargs});')
    out.append("        return 0;")
    out.append("    }")
    out.append('    if (argc > 1 && strcmp(argv[1], "decode") == 0) {')
    out.append("        while (fgets(line, sizeof line, stdin)) {")
    out.append("            uint8_t buf[64]; uint8_t n = 0; size_t i; wncs_msg_t u; int ok = 0;")
    out.append("            for (i = 0; line[i] && line[i + 1] && hexval(line[i]) >= 0 && n < 64; i += 2) "
               "buf[n++] = (uint8_t)(hexval(line[i]) * 16 + hexval(line[i + 1]));")
    for m in msgs:
        out.append(f"            if (!ok && wncs_decode_{m.name}(buf, n, &u.{m.name})) "
                   f"{{ print_msg(WNCS_MSG_{m.name.upper()}, &u); ok = 1; }}")
    out.append('            if (!ok) printf("invalid\\n");')
    out.append("        }")
    out.append("        return 0;")
    out.append("    }")
    out.append('    if (argc > 1 && strcmp(argv[1], "encode") == 0) {')
    out.append("        while (fgets(line, sizeof line, stdin)) {")
    out.append("            char name[32]; unsigned long v[8] = {0}; uint8_t buf[64]; uint8_t n = 0, i;")
    out.append('            if (sscanf(line, "%31s %lu %lu %lu %lu %lu %lu %lu %lu", name, &v[0], &v[1], &v[2], '
               '&v[3], &v[4], &v[5], &v[6], &v[7]) < 2) return 3;')
    for m in msgs:
        assigns = " ".join(f"x.{f.name} = ({f.ctype})v[{i}];" for i, f in enumerate(m.fields))
        out.append(f'            if (strcmp(name, "{m.name}") == 0) {{ wncs_{m.name}_t x; {assigns} '
                   f"n = wncs_encode_{m.name}(&x, buf); }}")
    out.append('            for (i = 0; i < n; i++) printf("%02x", buf[i]);')
    out.append('            printf("\\n");')
    out.append("        }")
    out.append("        return 0;")
    out.append("    }")
    out.append('    if (argc > 1 && strcmp(argv[1], "crc") == 0) {')
    out.append("        int c; uint16_t crc = 0xFFFFu;")
    out.append("        while ((c = getchar()) != EOF) crc = wncs_crc16_update(crc, (uint8_t)c);")
    out.append('        printf("%04x\\n", crc); return 0;')
    out.append("    }")
    out.append("    return 2;")
    out.append("}")
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def header_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("proto")
    P.write_c(d / "wncs_protocol.h")
    return d


@pytest.fixture(scope="module")
def driver(header_dir):
    if shutil.which("gcc") is None:
        pytest.skip("host gcc not installed")
    src = header_dir / "driver.c"
    src.write_text(_driver_source())
    exe = header_dir / "driver"
    # The driver itself uses stdio, so only the header is held to the strict flags (test below).
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-I", str(header_dir), "-I", str(RUNTIME),
                    str(src), "-o", str(exe)], check=True, capture_output=True, timeout=60)

    def run(mode: str, data: bytes) -> str:
        return subprocess.run([str(exe), mode], input=data, capture_output=True, check=True, timeout=30).stdout.decode()

    return run


def _py_lines(msgs, counters) -> list[str]:
    lines = [f"{m.name} " + " ".join(str(m[f.name]) for f in P.PROTOCOL.message(m.name).fields) for m in msgs]
    lines.append("counters " + " ".join(f"{c}={counters[c]}" for c in P.COUNTERS))
    return lines


def _random_values(rng, name):
    return {f.name: rng.randint(0, f.max) for f in P.PROTOCOL.message(name).fields}


# ----------------------------------------------------------------------------- the header


def test_header_banner_and_names(header_dir):
    text = (header_dir / "wncs_protocol.h").read_text()
    assert "generated by wncs from wncs/protocol.py, do not edit" in text.splitlines()[1]
    for name in ("wncs_parser_feed", "wncs_parser_init", "wncs_encode_sensor", "wncs_decode_control",
                 "WNCS_SENSOR_FRAME_LEN 10u", "WNCS_CONTROL_FRAME_LEN 8u", "WNCS_STATUS_STOPPED 0x01u",
                 "WNCS_SYNC 0xA5u", "WNCS_PROTOCOL_VERSION 2u"):
        assert name in text
    # no struct casts / memcpy of structs: packing is byte by byte
    assert "memcpy" not in text and "*)&" not in text


@pytest.mark.toolchain
@pytest.mark.parametrize("cc", [
    ["gcc"],
    ["avr-gcc", "-mmcu=atmega328p", "-Os"],
    ["arm-none-eabi-gcc", "-mcpu=cortex-m3", "-mthumb", "-Os"],
])
def test_header_compiles_strict(header_dir, cc, tmp_path):
    if shutil.which(cc[0]) is None:
        pytest.skip(f"{cc[0]} not installed")
    src = tmp_path / "use.c"
    src.write_text('#include "wncs_protocol.h"\n'
                   "uint8_t use(const uint8_t *in, uint8_t n, uint8_t *out);\n"
                   "uint8_t use(const uint8_t *in, uint8_t n, uint8_t *out) {\n"
                   "    static wncs_parser_t p; uint8_t i, id = 0u; wncs_control_t c; wncs_sensor_t s;\n"
                   "    wncs_parser_init(&p);\n"
                   "    for (i = 0u; i < n; i++) { id = wncs_parser_feed(&p, in[i]); }\n"
                   "    c.seq = p.msg.control.seq; c.answer = 1u; c.duty = 255u;\n"
                   "    s.sample = 1u; s.counts = 110u; s.echo = c.seq; s.hold_ms = 3u; s.status = WNCS_STATUS_BOOT;\n"
                   "    (void)wncs_decode_sensor(in, n, &s);\n"
                   "    return (uint8_t)(id + wncs_encode_control(&c, out) + wncs_encode_sensor(&s, out));\n"
                   "}\n")
    res = subprocess.run([*cc, *STRICT, "-O2", "-I", str(header_dir), "-I", str(RUNTIME), "-c", str(src), "-o", str(tmp_path / "use.o")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "use.o").stat().st_size > 0


# ----------------------------------------------------------------------------- codec agreement


def test_crc_check_value(driver):
    # CRC-16/CCITT-FALSE check value (catalogue of parametrised CRCs): 0x29B1 for "123456789"
    assert P.crc16(b"123456789") == 0x29B1
    assert driver("crc", b"123456789").strip() == "29b1"


def test_crc_state_after_header(header_dir):
    """WNCS_<M>_CRC_HDR, the C CRC's starting state, is the CRC-16 from 0xFFFF over HDR alone (an
    independent bitwise CRC here, not crc16): the frame's CRC from it over payload and extra is the
    CRC over HDR, payload and extra (the frames themselves are compared byte for byte below)."""
    def bitwise(data, crc=0xFFFF):
        for b in data:
            crc ^= b << 8
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
        return crc
    text = (header_dir / "wncs_protocol.h").read_text()
    for m in P.PROTOCOL.messages:
        state = P.PROTOCOL.crc_after_header(m)
        assert state == bitwise([m.header])
        assert f"#define WNCS_{m.name.upper()}_CRC_HDR 0x{state:04X}u" in text
        payload = bytes(range(1, m.payload_len + 1))
        extra = P.PROTOCOL.crc_extra(m)
        assert P.crc16(payload + bytes([extra]), state) == bitwise(bytes([m.header]) + payload + bytes([extra]))
    assert P.PROTOCOL.crc_after_header(P.PROTOCOL.message("sensor")) == bitwise([0x16])


def test_frame_layout_bytes():
    f = P.encode("sensor", sample=0x12, counts=0x3456, echo=0x78, hold_ms=0x9A, status=0x05)
    assert f[:8] == bytes([0xA5, 0x16, 0x12, 0x56, 0x34, 0x78, 0x9A, 0x05])  # little endian counts
    assert len(f) == 10
    c = P.encode("control", seq=7, answer=0x42, duty=0x01FF)
    assert c[:6] == bytes([0xA5, 0x24, 0x07, 0x42, 0xFF, 0x01]) and len(c) == 8
    crc = P.crc16(c[1:6] + bytes([P.PROTOCOL.crc_extra(P.PROTOCOL.message("control"))]))
    assert c[6:] == crc.to_bytes(2, "little")
    assert P.decode(f) == P.Message("sensor", dict(sample=0x12, counts=0x3456, echo=0x78, hold_ms=0x9A, status=0x05))


def test_python_encoded_decode_in_c_and_back(driver):
    rng = random.Random(1)
    cases = []
    for _ in range(300):
        name = rng.choice(["sensor", "control"])
        cases.append((name, _random_values(rng, name)))
    cases += [("sensor", {f.name: f.max for f in P.PROTOCOL.message("sensor").fields}),
              ("control", {"seq": 0, "answer": 0, "duty": 0})]
    py_frames = [P.encode(n, **v) for n, v in cases]
    expect = [f"{n} " + " ".join(str(v[f.name]) for f in P.PROTOCOL.message(n).fields) for n, v in cases]
    # Python -> C decode
    got = driver("decode", "".join(fr.hex() + "\n" for fr in py_frames).encode()).splitlines()
    assert got == expect
    # C encode -> same bytes, and Python decodes them
    lines = "".join(f"{n} " + " ".join(str(v[f.name]) for f in P.PROTOCOL.message(n).fields) + "\n" for n, v in cases)
    c_frames = [bytes.fromhex(h) for h in driver("encode", lines.encode()).split()]
    assert c_frames == py_frames
    assert [P.decode(fr) for fr in c_frames] == [P.Message(n, v) for n, v in cases]


def _frame(name, seq, rng):
    v = _random_values(rng, name)
    v[P.PROTOCOL.message(name).seq_field] = seq & 0xFF
    v = {k: x for k, x in v.items()}
    # keep payloads free of the sync byte so the scripted scenario's counts are exact
    for k in v:
        if k != P.PROTOCOL.message(name).seq_field:
            v[k] = v[k] & 0x7F7F
    return P.encode(name, **v)


def test_scripted_stream_exact_counters(driver):
    rng = random.Random(5)
    f1, f3, f2, f4, f5 = (_frame("sensor", s, rng) for s in (1, 3, 2, 4, 5))
    stream = b"\x00\x11" + f1 + f1 + f3 + f2 + f4[:5] + f5
    p = P.Parser()
    msgs = p.feed(stream)
    assert [m["sample"] for m in msgs] == [1, 3, 5]
    assert p.counters == {"frames": 3, "bad_header": 0, "bad_crc": 1, "resync": 2, "skipped": 7,
                          "duplicate": 1, "stale": 1}
    assert driver("parse", stream).splitlines() == _py_lines(msgs, p.counters)


def test_sequence_window_wraps_and_first_frame_accepted():
    rng = random.Random(2)
    p = P.Parser()
    seqs = [200, 250, 10, 137, 137, 9, 138, 10]   # 10 after 250: +16 mod 256 fresh; 9 after 137: stale
    got = [m["seq"] for s in seqs for m in p.feed(_frame("control", s, rng))]
    assert got == [200, 250, 10, 137, 138]
    assert p.counters["duplicate"] == 1 and p.counters["stale"] == 2   # 9 and 10 (after 138: -128 -> 128 stale)
    # the two directions keep separate windows
    assert [m.name for m in p.feed(_frame("sensor", 0, rng))] == ["sensor"]
    p.reset()
    assert [m["seq"] for m in p.feed(_frame("control", 5, rng))] == [5]
    # forget() clears one window only
    assert p.feed(_frame("control", 4, rng)) == [] and len(p.feed(_frame("sensor", 0, rng))) == 1
    p.forget("control")
    assert [m["seq"] for m in p.feed(_frame("control", 4, rng))] == [4]
    assert p.feed(_frame("sensor", 0, rng)) == []


def _mangled_stream(rng, nframes=400):
    frames = []
    s = c = 0
    for _ in range(nframes):
        if rng.random() < 0.5:
            s += 1
            frames.append(_frame_any("sensor", s, rng))
        else:
            c += 1
            frames.append(_frame_any("control", c, rng))
    out = bytearray()
    i = 0
    while i < len(frames):
        r = rng.random()
        f = bytearray(frames[i])
        if r < 0.08:                                   # garbage, sometimes with sync bytes inside
            out += bytes(rng.choice([rng.randrange(256), 0xA5]) for _ in range(rng.randint(1, 12)))
        elif r < 0.16:                                 # truncated frame
            f = f[:rng.randint(1, len(f) - 1)]
        elif r < 0.26:                                 # one flipped bit
            k = rng.randrange(len(f) * 8)
            f[k // 8] ^= 1 << (k % 8)
        elif r < 0.34:                                 # duplicated
            out += f
        elif r < 0.42 and i + 1 < len(frames):         # reordered with the next one
            out += frames[i + 1]
            i += 1
        elif r < 0.46:                                 # replay of an old frame (stale)
            out += frames[max(0, i - rng.randint(2, 20))]
        out += f
        i += 1
    return bytes(out)


def _frame_any(name, seq, rng):
    v = _random_values(rng, name)
    v[P.PROTOCOL.message(name).seq_field] = seq & 0xFF
    return P.encode(name, **v)


@pytest.mark.parametrize("seed", range(6))
def test_garbage_streams_same_in_python_and_c(driver, seed):
    rng = random.Random(100 + seed)
    stream = _mangled_stream(rng) + bytes(rng.randrange(256) for _ in range(3000))
    p = P.Parser()
    msgs = []
    # fed in random chunk sizes: the result must not depend on how bytes arrive
    i = 0
    while i < len(stream):
        n = rng.randint(1, 40)
        msgs += p.feed(stream[i:i + n])
        i += n
    assert driver("parse", stream).splitlines() == _py_lines(msgs, p.counters)
    c = p.counters
    # every rule was exercised by this stream (otherwise the comparison proves little)
    assert c["frames"] > 250 and c["bad_crc"] > 5 and c["duplicate"] > 5 and c["stale"] > 5
    assert c["resync"] > 5 and c["skipped"] > 3000
    # no accepted message is a corrupted one: every accepted frame re-encodes to a frame of the stream
    for m in msgs:
        assert P.encode(m.name, **m) in stream


def test_random_bytes_give_no_messages(driver):
    rng = random.Random(9)
    noise = bytes(rng.randrange(256) for _ in range(20000))
    p = P.Parser()
    # a random 10-byte window passes sync (1/256), header (2/256) and CRC (1/65536): expect 0 in 20 kB
    assert p.feed(noise) == []
    assert p.counters["skipped"] >= 20000 - P.PROTOCOL.max_frame_len
    assert driver("parse", noise).splitlines() == _py_lines([], p.counters)


# ----------------------------------------------------------------------------- error detection


@pytest.mark.parametrize("name", ["sensor", "control"])
def test_every_single_bit_flip_is_rejected(driver, name):
    rng = random.Random(3)
    frames = []
    for _ in range(4):
        fr = P.encode(name, **_random_values(rng, name))
        for k in range(len(fr) * 8):
            b = bytearray(fr)
            b[k // 8] ^= 1 << (k % 8)
            frames.append(bytes(b))
    for b in frames:
        with pytest.raises(WncsError):
            P.decode(b)
        assert P.Parser().feed(b) == []
    out = driver("decode", "".join(b.hex() + "\n" for b in frames).encode()).splitlines()
    assert out == ["invalid"] * len(frames)


@pytest.mark.parametrize("name", ["sensor", "control"])
def test_double_flips_and_byte_bursts_are_rejected(name):
    """CRC-16/CCITT has Hamming distance 4 at these lengths and catches bursts <= 16 bits."""
    fr = P.encode(name, **_random_values(random.Random(4), name))
    nbits = (len(fr) - 1) * 8   # HDR .. CRC (the sync byte is checked separately)
    for a in range(nbits):
        for b in range(a + 1, nbits):
            x = bytearray(fr)
            x[1 + a // 8] ^= 1 << (a % 8)
            x[1 + b // 8] ^= 1 << (b % 8)
            assert P.Parser().feed(bytes(x)) == []
    for pos in range(1, len(fr)):
        for v in range(1, 256):
            x = bytearray(fr)
            x[pos] ^= v
            assert P.Parser().feed(bytes(x)) == []


def test_frame_sizes_and_link_load():
    load = P.link_load(baud=115200, rate_hz=50)
    # 8N1: 10 bit times per byte; sensor = 1 sync + 1 hdr + 6 payload + 2 crc
    assert load["sensor"]["bytes"] == 10 and load["control"]["bytes"] == 8
    assert load["sensor"]["percent"] == pytest.approx(100 * 10 * 10 * 50 / 115200, rel=1e-12)  # 4.34 %
    assert load["control"]["percent"] == pytest.approx(100 * 8 * 10 * 50 / 115200, rel=1e-12)  # 3.47 %
    assert load["sensor"]["percent"] < 5.0
    # the thesis's 1-byte frames (eq. 3.1, 800 bit/s for both directions) vs ours: 9000 bit/s
    assert load["sensor"]["bits_per_s"] + load["control"]["bits_per_s"] == 9000


def test_encode_rejects_bad_fields():
    with pytest.raises(WncsError, match="duty=70000 is not an integer in 0..65535"):
        P.encode("control", seq=1, answer=0, duty=70000)
    with pytest.raises(WncsError, match="missing answer, duty"):
        P.encode("control", seq=1)
    with pytest.raises(WncsError, match="unknown speed"):
        P.encode("control", seq=1, answer=0, duty=2, speed=3)
    with pytest.raises(WncsError, match="unknown message 'ctrl'"):
        P.encode("ctrl", seq=1)
    with pytest.raises(WncsError, match="not an integer"):
        P.encode("control", seq=1.5, answer=0, duty=2)


def test_decode_rejects_bad_frames():
    f = P.encode("control", seq=1, answer=0, duty=2)
    with pytest.raises(WncsError, match="sync byte"):
        P.decode(b"\x00" + f[1:])
    with pytest.raises(WncsError, match="header 0x33"):
        P.decode(f[:1] + b"\x33" + f[2:])
    with pytest.raises(WncsError, match="has 7 bytes, expected 8"):
        P.decode(f[:-1])


def test_version_change_changes_crc_extra():
    other = P.Protocol(version=P.PROTOCOL.version + 1, sync=0xA5, messages=P.PROTOCOL.messages)
    m = P.PROTOCOL.message("control")
    assert other.crc_extra(m) != P.PROTOCOL.crc_extra(m)
    f = P.encode("control", protocol=other, seq=1, answer=0, duty=2)
    assert P.Parser().feed(f) == [] and len(f) == 8


def test_status_bits():
    assert P.PROTOCOL.bit("sensor", "status", "stopped") == 1
    assert P.PROTOCOL.bit("sensor", "status", "enc_overflow") == 2
    with pytest.raises(WncsError):
        P.PROTOCOL.bit("sensor", "status", "nope")


# ----------------------------------------------------------------------------- log lines


def test_log_headers():
    assert P.log_header("controller") == (
        "#wncs-log v2 role=controller fields=t_ms,sample,setpoint_crps,speed_crps,duty,rtt_ms,fb_crps,fault,"
        "step_max_us,overruns")
    assert P.log_header("echo-master") == "#wncs-log v2 role=echo-master fields=t_ms,sent,received,rtt_ms"
    for role, fields in P.LOG_ROLES.items():
        assert P.parse_log_header(P.log_header(role) + "\r\n") == (role, fields)
    assert P.parse_log_header("#wncs-log v1 role=ident fields=t_ms,sample,duty,counts") is None   # another version
    assert P.parse_log_header("#wncs-log v2 role=ident fields=t_ms,duty") is None
    with pytest.raises(WncsError, match="unknown log role"):
        P.log_header("sensor")


def test_parse_log_line_units():
    r = P.parse_log_line("1240,62,10000,9750,180,80,-125,0,1520,3\r\n", "controller")
    assert r == {"role": "controller", "t_s": 1.24, "sample": 62, "setpoint_rps": 100.0, "speed_rps": 97.5,
                 "duty": 180, "rtt_s": 0.08, "fb_rps": -1.25, "fault": 0, "step_max_s": 0.00152, "overruns": 3}
    assert P.parse_log_line("1240,62,10000,9750,180,80,-125,0,1520,3") == r      # 10 fields: only controller
    assert P.parse_log_line(b"20,1,255,44", "ident") == {"role": "ident", "t_s": 0.02, "sample": 1, "duty": 255,
                                                         "counts": 44}
    assert P.parse_log_line("20,1,255,44") is None                      # 4 fields: ident or echo-master
    assert P.parse_log_line("20,1,110,255,0,0,0,900,0", "plant")["counts"] == 110
    for bad in ["", "abc", "20,1,255", "20,1,255,44,5", "20,1,2x5,44", "20,-1,255,44", "20,,255,44",
                b"20,1,\xff5,44", "#wncs-log v2 role=ident fields=t_ms,sample,duty,counts", "20,1,255,12345678901"]:
        assert P.parse_log_line(bad, "ident") is None, bad


def test_log_stream_follows_header_and_counts():
    s = P.LogStream()
    lines = ["garbage", P.log_header("ident"), "0,0,0,0", "20,1,255", "40,2,255,12", "\x00\x01",
             P.log_header("plant"), "60,3,12,255,0,0,0,900,0", P.log_header("ident"), "80,4,255,30"]
    recs = [r for r in map(s.feed, lines) if r]
    assert [r["sample"] for r in recs] == [0, 2, 4]
    assert (s.role, s.records, s.garbage, s.headers, s.other_role) == ("ident", 3, 3, 3, 1)


# ----------------------------------------------------------------------------- the AVR CRC on the chip

_AVR_CRC_CASES = 240


def _crc_cases():
    """(crc_hdr, payload, extra) cases: every payload length 1..15 (16 times each), starting states, payload
    and extra bytes from an LCG (the same sequence as the AVR program below draws)."""
    x = 12345
    out = []

    def nxt():
        nonlocal x
        x = (x * 1103515245 + 12345) & 0xFFFFFFFF
        return (x >> 16) & 0xFF

    for i in range(_AVR_CRC_CASES):
        n = 1 + i % 15
        crc = nxt() | nxt() << 8
        payload = bytes(nxt() for _ in range(n))
        out.append((crc, payload, nxt()))
    return out


_AVR_CRC_PROGRAM = r"""
#include <stdint.h>
#include "wncs_protocol.h"
static uint32_t x = 12345u;
static uint8_t nxt(void) { x = x * 1103515245u + 12345u; return (uint8_t)(x >> 16); }
int main(void)
{
    uint16_t i;
    uart_init();
    for (i = 0u; i < %d; i++) {
        uint8_t buf[15], n = (uint8_t)(1u + i %% 15u), k, extra;
        uint16_t crc = nxt();
        crc = (uint16_t)(crc | (uint16_t)nxt() << 8);
        for (k = 0u; k < n; k++) buf[k] = nxt();
        extra = nxt();
        put16(wncs_frame_crc_of(buf, n, crc, extra));
    }
    for (;;) { }
}
""" % _AVR_CRC_CASES


@pytest.mark.toolchain
def test_avr_frame_crc_on_the_chip_is_the_crc(header_dir, tmp_path):
    """wncs_frame_crc_of as the AVR build has it (the AVR layer's assembler steps with the hardware multiplier,
    arch/avr/wncs_crc_avr.h, both exits: even and odd payload lengths) and as the portable C (-DWNCS_PORTABLE),
    each run in simavr, against the Python CRC (binascii) for 240 cases: exact (a CRC has no tolerance)."""
    from wncs.firmware.toolchain import toolchain_available
    from wncs.sim.simavr import simavr_available

    if not (toolchain_available("avr-gcc") and simavr_available()):
        pytest.skip("avr-gcc or simavr not installed (scripts/setup.sh)")
    assert "WNCS_ARCH_CRC_H" in (header_dir / "wncs_protocol.h").read_text()
    assert "__AVR_HAVE_MUL__" in (RUNTIME / "arch" / "avr" / "wncs_crc_avr.h").read_text()  # the ATmega328P's path
    want = [P.crc16(payload + bytes([extra]), crc) for crc, payload, extra in _crc_cases()]
    for extra_flags in ((), ("-DWNCS_PORTABLE",)):
        folder = tmp_path / ("portable" if extra_flags else "avr")
        folder.mkdir()
        out = run_program(folder, PRELUDE + _AVR_CRC_PROGRAM, 2 * _AVR_CRC_CASES, 3_900_000,
                          include_dirs=[header_dir, RUNTIME], flags=("-std=c99", "-Wall", "-Werror", *extra_flags))
        assert len(out) == 2 * _AVR_CRC_CASES  # every result came, no more
        got = [out[2 * i] | out[2 * i + 1] << 8 for i in range(_AVR_CRC_CASES)]
        assert got == want, extra_flags
