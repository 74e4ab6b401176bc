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
