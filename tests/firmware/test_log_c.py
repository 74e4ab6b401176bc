"""firmware/wncs_log.c: the controller's deferred log line is exactly what Print would have printed."""

from __future__ import annotations

import random
import shutil
import subprocess

import pytest

from conftest import ROOT
from wncs.firmware import variants

FW = ROOT / "firmware"

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "wncs_log.h"
/* stdin: lines "n v1 .. vn" ; "h n v..." queues with a header; "d" tries a line while busy */
int main(void)
{
    wncs_log_t l;
    char op[4];
    wncs_log_init(&l);
    while (scanf("%3s", op) == 1) {
        int32_t v[WNCS_LOG_MAX_FIELDS];
        long x;
        unsigned n, i;
        int c;
        if (op[0] == 'd') {
            int32_t one = 7;
            printf("%u", (unsigned)wncs_log_line(&l, 0, &one, 1u)); /* l is idle here: accepted */
            printf("%u", (unsigned)wncs_log_line(&l, 0, &one, 1u)); /* busy: dropped */
            printf(" dropped=%u idle=%u\n", (unsigned)l.dropped, (unsigned)wncs_log_idle(&l));
            while ((c = wncs_log_next(&l)) >= 0) { putchar(c == '\r' ? '|' : c); }
            continue;
        }
        if (scanf("%u", &n) != 1) return 2;
        for (i = 0; i < n; i++) { if (scanf("%ld", &x) != 1) return 2; v[i] = (int32_t)x; }
        if (!wncs_log_line(&l, op[0] == 'h' ? "#hdr a,b" : 0, v, (uint8_t)n)) return 3;
        while ((c = wncs_log_next(&l)) >= 0) { putchar(c == '\r' ? '|' : c); }
        if (wncs_log_next(&l) != -1 || !wncs_log_idle(&l)) return 4;
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    d = tmp_path_factory.mktemp("log")
    (d / "drv.c").write_text(DRIVER)
    variants.write_c(d / variants.HEADER)  # the registry's header, which wncs_fixed.h includes
    exe = d / "drv"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-DWNCS_WORD_BITS=16", "-I", str(FW),
                    "-I", str(d),
                    str(d / "drv.c"), str(FW / "wncs_log.c"), str(FW / "wncs_fixed.c"), "-o", str(exe)], check=True)
    return exe


def test_lines_match_print(driver):
    rng = random.Random(3)
    edge = [0, 1, -1, 9, 10, -10, 99, 100, 2**31 - 1, -2**31, 10**9, -10**9, 999999999, 4294967, -65536]
    lines = [edge[i:i + 7] for i in range(0, len(edge), 7)]
    lines += [[rng.randint(-2**31, 2**31 - 1) for _ in range(rng.randint(1, 8))] for _ in range(300)]
    lines += [[rng.randint(-999, 99999) for _ in range(7)] for _ in range(300)]
    text = "".join(f"{'h' if i == 0 else 'l'} {len(v)} {' '.join(map(str, v))}\n" for i, v in enumerate(lines))
    out = subprocess.run([str(driver)], input=text, capture_output=True, text=True, check=True).stdout
    want = "#hdr a,b|\n" + "".join(",".join(map(str, v)) + "|\n" for v in lines)
    assert out == want


def test_a_line_while_busy_is_dropped_and_counted(driver):
    out = subprocess.run([str(driver)], input="d\n", capture_output=True, text=True, check=True).stdout
    assert out == "10 dropped=1 idle=0\n7|\n"


class _Port:
    """The board's log_write: takes at most ``room`` bytes per call (0: a host that stopped reading)."""

    def __init__(self, room):
        self.room = room
        self.out = bytearray()
        self.calls = 0

    def log_write(self, buf, off, n):
        self.calls += 1
        k = min(n, self.room)
        self.out += buf[off:off + k]
        return k


def test_the_micropython_log_writes_the_c_text_and_drops_as_it_does(driver):
    """wncs_log.Log (firmware/mpy) is wncs_log.c's twin: the same text for the same lines (header line, signed
    32-bit values), whatever the port takes per call (1, 7 or 200 bytes: a line goes out over several
    loop() passes), and a line stored while the previous one is unsent is dropped and counted."""
    from wncs.sim.mpyref import load_runtime

    rt = load_runtime(16)
    rng = random.Random(4)
    edge = [0, 1, -1, 9, 10, -10, 99, 100, 2**31 - 1, -2**31, 10**9, -10**9, 999999999, 4294967, -65536]
    lines = [edge[i:i + 7] for i in range(0, len(edge), 7)]
    lines += [[rng.randint(-2**31, 2**31 - 1) for _ in range(rng.randint(1, 8))] for _ in range(200)]
    text = "".join(f"{'h' if i == 0 else 'l'} {len(v)} {' '.join(map(str, v))}\n" for i, v in enumerate(lines))
    want = subprocess.run([str(driver)], input=text, capture_output=True, text=True, check=True).stdout
    for room in (1, 7, 200):
        port = _Port(room)
        log = rt.wncs_log.Log(port, "#hdr a,b")
        for i, v in enumerate(lines):
            log.v[:len(v)] = __import__("array").array("i", v)
            assert log.line(i == 0, len(v)) == 1
            while log.pump():
                pass
        assert port.out.decode("ascii").replace("\r", "|") == want and log.dropped == 0
    port = _Port(0)   # nobody reading: the first line stays pending, the next ones are dropped and counted
    log = rt.wncs_log.Log(port, "#hdr a,b")
    log.v[0] = 7
    assert log.line(0, 1) == 1 and log.pump() == 1
    assert [log.line(0, 1) for _ in range(3)] == [0, 0, 0] and log.dropped == 3 and port.out == b""
    port.room = 64   # reading again: the pending line goes out whole, then the next is taken
    assert log.pump() == 0 and bytes(port.out) == b"7\r\n" and log.line(0, 1) == 1
