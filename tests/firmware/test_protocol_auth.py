"""The authenticated link's protocol (v3): the generated C header against the Python codec.

Frames are encoded with random values, keys and bound fields in C and in Python and must be the same
bytes; a stream of genuine frames, forged ones (a good CRC, a wrong tag), corrupted and replayed ones
goes through the C parser with a receiver check (the tag, and a window on the index) and through the
Python parser with the same check: the same messages and the same counters.
"""

from __future__ import annotations

import random
import subprocess

import pytest

from conftest import ROOT
from wncs.errors import WncsError
from wncs.firmware import linkauth as L
from wncs.firmware import protocol as P

PA = P.PROTOCOL_AUTH
RUNTIME = ROOT / "firmware"

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "wncs_protocol.h"

static wncs_auth_key_t key;
static uint32_t last_index; static int have_index;

static uint32_t le32(const uint8_t *p) { return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24); }

/* the receiver's check of the test: sensor frames' tags and a window 1..127 on their index; control
   frames' tags bound to session 7 and index 9 */
static uint8_t check(void *ctx, uint8_t id, const uint8_t *f)
{
    (void)ctx;
    if (id == WNCS_MSG_SENSOR) {
        uint32_t index, d;
        if (!wncs_tag_ok_sensor(f, &key)) return WNCS_AUTH_FORGED;
        index = le32(&f[WNCS_SENSOR_OFF_INDEX]);
        if (have_index) {
            d = index - last_index;
            if (d == 0u) return WNCS_AUTH_DUPLICATE;
            if (d > 127u) return WNCS_AUTH_STALE;
        }
        have_index = 1; last_index = index;
        return WNCS_AUTH_OK;
    }
    return wncs_tag_ok_control(f, &key, 7u, 9u) ? (uint8_t)WNCS_AUTH_OK : (uint8_t)WNCS_AUTH_FORGED;
}

int main(int argc, char **argv)
{
    static char line[1 << 20];
    (void)argc; (void)argv;
    while (fgets(line, sizeof line, stdin)) {
        char *tok = strtok(line, " \n");
        if (!tok) continue;
        if (!strcmp(tok, "key")) {
            int i;
            for (i = 0; i < 4; i++) key.kk2[i] = (uint32_t)strtoul(strtok(NULL, " \n"), NULL, 10);
            key.k2_0 = (uint32_t)strtoul(strtok(NULL, " \n"), NULL, 10);
        } else if (!strcmp(tok, "sensor")) {
            wncs_sensor_t m; uint8_t out[WNCS_SENSOR_FRAME_LEN]; uint8_t n, i;
            m.sample = (uint8_t)atoi(strtok(NULL, " ")); m.counts = (uint16_t)atoi(strtok(NULL, " "));
            m.echo = (uint8_t)atoi(strtok(NULL, " ")); m.hold_ms = (uint8_t)atoi(strtok(NULL, " "));
            m.status = (uint8_t)atoi(strtok(NULL, " "));
            m.session = (uint32_t)strtoul(strtok(NULL, " "), NULL, 10); m.index = (uint32_t)strtoul(strtok(NULL, " \n"), NULL, 10);
            n = wncs_encode_sensor(&m, &key, out);
            for (i = 0; i < n; i++) printf("%02x", out[i]);
            printf("\n");
        } else if (!strcmp(tok, "control")) {
            wncs_control_t m; uint8_t out[WNCS_CONTROL_FRAME_LEN]; uint8_t n, i; uint32_t s, x;
            m.seq = (uint8_t)atoi(strtok(NULL, " ")); m.answer = (uint8_t)atoi(strtok(NULL, " "));
            m.duty = (uint16_t)atoi(strtok(NULL, " "));
            s = (uint32_t)strtoul(strtok(NULL, " "), NULL, 10); x = (uint32_t)strtoul(strtok(NULL, " \n"), NULL, 10);
            n = wncs_encode_control(&m, &key, s, x, out);
            for (i = 0; i < n; i++) printf("%02x", out[i]);
            printf("\n");
        } else if (!strcmp(tok, "parse")) {
            wncs_parser_t p; char *hex = strtok(NULL, " \n"); size_t k, len = strlen(hex);
            wncs_parser_init(&p);
            wncs_parser_set_auth(&p, check, 0);
            have_index = 0;
            for (k = 0; k + 1 < len; k += 2) {
                unsigned v; sscanf(hex + k, "%2x", &v);
                uint8_t id = wncs_parser_feed(&p, (uint8_t)v);
                if (id == WNCS_MSG_SENSOR) printf("sensor %lu\n", (unsigned long)p.msg.sensor.index);
                if (id == WNCS_MSG_CONTROL) printf("control %u\n", (unsigned)p.msg.control.seq);
            }
            printf("counters %lu %lu %lu %lu %lu %lu %lu %lu\n", (unsigned long)p.counters.frames,
                   (unsigned long)p.counters.bad_header, (unsigned long)p.counters.bad_crc,
                   (unsigned long)p.counters.resync, (unsigned long)p.counters.skipped,
                   (unsigned long)p.counters.duplicate, (unsigned long)p.counters.stale,
                   (unsigned long)p.counters.forged);
        }
        fflush(stdout);
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    d = tmp_path_factory.mktemp("proto3")
    (d / "wncs_protocol.h").write_text(P.render_c(PA))
    (d / "drv.c").write_text(DRIVER)
    exe = d / "drv"
    subprocess.run(["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
                    "-Wno-sign-conversion", "-I", str(d), "-I", str(RUNTIME), str(d / "drv.c"),
                    str(RUNTIME / "wncs_auth.c"), "-o", str(exe)], check=True)

    def run(lines: list[str]) -> list[str]:
        return subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True,
                              check=True).stdout.splitlines()

    return run


def _key_line(key: bytes) -> str:
    kk2, k2_0 = L.firmware_key(key)
    return "key " + " ".join(str(w) for w in (*kk2, k2_0))


def test_the_v3_layout():
    s, c = PA.message("sensor"), PA.message("control")
    assert (s.header, s.payload_len, s.frame_len, c.header, c.payload_len, c.frame_len) == (0x1E, 14, 22, 0x24, 4, 12)
    assert PA.mac_len(s) == 15 and PA.mac_len(c) == 13
    assert PA.counters[-1] == "forged" and P.PROTOCOL.counters == P.COUNTERS
    # v2 and v3 frames reject each other: the sensor headers differ, the control CRC-extra bytes too
    assert PA.crc_extra(c) != P.PROTOCOL.crc_extra(P.PROTOCOL.message("control"))


def test_c_and_python_encode_the_same_tagged_frames(driver):
    rng = random.Random(3)
    lines, want = [], []
    for _ in range(40):
        key = rng.randbytes(16)
        lines.append(_key_line(key))
        sv = dict(sample=rng.randrange(256), counts=rng.randrange(65536), echo=rng.randrange(256),
                  hold_ms=rng.randrange(256), status=rng.randrange(32), session=rng.randrange(2**32),
                  index=rng.randrange(2**32))
        lines.append("sensor " + " ".join(str(sv[k]) for k in ("sample", "counts", "echo", "hold_ms", "status",
                                                                "session", "index")))
        want.append(P.encode("sensor", PA, key=key, **sv).hex())
        cv = dict(seq=rng.randrange(256), answer=rng.randrange(256), duty=rng.randrange(4096))
        b = dict(session=rng.randrange(2**32), index=rng.randrange(2**32))
        lines.append(f"control {cv['seq']} {cv['answer']} {cv['duty']} {b['session']} {b['index']}")
        frame = P.encode("control", PA, key=key, binds=b, **cv)
        want.append(frame.hex())
        assert P.tag_ok(frame, key, PA, b) and not P.tag_ok(frame, key, PA, {**b, "index": b["index"] ^ 1})
        assert P.decode(frame, PA) == P.Message("control", cv)
    assert driver(lines) == want


def _py_parse(stream: bytes, key: bytes) -> list[str]:
    state = {"last": None}

    def check(m, f):
        if m.name == "sensor":
            if not P.tag_ok(f, key, PA):
                return P.AUTH_FORGED
            index = int.from_bytes(f[2 + m.offset("index"):6 + m.offset("index")], "little")
            if state["last"] is not None:
                d = (index - state["last"]) & 0xFFFFFFFF
                if d == 0:
                    return P.AUTH_DUPLICATE
                if d > 127:
                    return P.AUTH_STALE
            state["last"] = index
            return P.AUTH_OK
        return P.AUTH_OK if P.tag_ok(f, key, PA, {"session": 7, "index": 9}) else P.AUTH_FORGED

    p = P.Parser(PA, auth=check)
    out = []
    for b in stream:
        msg = p.feed_byte(b)
        if msg is not None:
            out.append(f"sensor {msg['index']}" if msg.name == "sensor" else f"control {msg['seq']}")
    out.append("counters " + " ".join(str(p.counters[c]) for c in PA.counters))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_forged_replayed_and_garbled_streams_parse_the_same_in_c_and_python(driver, seed):
    rng = random.Random(seed)
    key = rng.randbytes(16)
    stream = bytearray()
    index = rng.randrange(2**32)
    for _ in range(300):
        r = rng.random()
        sv = dict(sample=index & 0xFF, counts=rng.randrange(65536), echo=0, hold_ms=3, status=0, session=5,
                  index=index)
        if r < 0.5:
            stream += P.encode("sensor", PA, key=key, **sv)                   # genuine
            index = (index + rng.choice((1, 1, 1, 2, 100))) & 0xFFFFFFFF       # mostly next, sometimes 100 ahead
        elif r < 0.6:
            stream += P.encode("sensor", PA, key=rng.randbytes(16), **sv)      # forged: another key
        elif r < 0.7:
            stream += P.encode("sensor", PA, key=key, **{**sv, "index": (index - 5) & 0xFFFFFFFF})  # replayed
        elif r < 0.8:
            f = bytearray(P.encode("control", PA, key=key, binds={"session": 7, "index": 9}, seq=rng.randrange(256),
                                   answer=1, duty=100))
            stream += f
        elif r < 0.9:
            f = bytearray(P.encode("sensor", PA, key=key, **sv))
            f[rng.randrange(2, len(f))] ^= 1 << rng.randrange(8)             # a bit error: the CRC catches it
            stream += f
        else:
            stream += rng.randbytes(rng.randrange(1, 9))                         # garbage
    got = driver([_key_line(key), "parse " + bytes(stream).hex()])
    assert got == _py_parse(bytes(stream), key)
    counts = dict(zip(PA.counters, map(int, got[-1].split()[1:])))
    assert counts["forged"] > 10 and counts["stale"] > 10 and counts["frames"] > 100


def test_a_tagged_protocol_needs_the_key():
    with pytest.raises(WncsError, match="give the pair's key"):
        P.encode("sensor", PA, sample=0, counts=0, echo=0, hold_ms=0, status=0, session=0, index=0)
    with pytest.raises(WncsError, match="binds session"):
        P.encode("control", PA, key=L.TEST_KEY, seq=0, answer=0, duty=0)
    # without a receiver check every frame is refused as forged (fail closed)
    p = P.Parser(PA)
    assert p.feed(P.encode("control", PA, key=L.TEST_KEY, binds={"session": 1, "index": 2}, seq=1, answer=0,
                           duty=0)) == []
    assert p.counters["forged"] == 1
