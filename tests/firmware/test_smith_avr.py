"""The Smith predictor's AVR-only arithmetic (firmware/wncs_smith.h) on simavr's ATmega328P.

``wncs_smith_y_fb`` (y_fb = sat(y + yh - yd) with the V flag of two 16-bit operations), ``wncs_smith_duty_sig``
(sat(duty 2^F) by compares of the duty) and ``wncs_smith_add_x_2f`` (acc + x 2^F by bytes) have AVR paths that the host build never runs; the differential test
(tests/sim/test_simavr.py) reaches their saturation branches rarely if at all. Here every boundary is run on the
simulated chip against the exact integers, and the saturation events are counted (one per clamped result).
Built with avr-gcc -Os against a generated project's runtime (lib/wncs: its wncs_consts.h, F = 5).
"""

from __future__ import annotations

import numpy as np
import pytest

from avr_program import NEEDS_CHIP, case_loop, run_program, write_cases
from wncs.sim.simavr import build_uno_node

pytestmark = NEEDS_CHIP

SMITH_AVR = case_loop(["wncs_smith.h"], r"""
    int16_t y = (int16_t)pgm_read_word(&CASES[i][0]), yh = (int16_t)pgm_read_word(&CASES[i][1]);
    int16_t yd = (int16_t)pgm_read_word(&CASES[i][2]);
    uint16_t f = (uint16_t)wncs_smith_y_fb(y, yh, yd), u = (uint16_t)wncs_smith_duty_sig(y, WNCS_K_SIG_FRAC);
    int32_t acc = (int32_t)(((uint32_t)(uint16_t)yh << 16) | (uint16_t)yd);
    uint32_t p[3];
    p[0] = (uint32_t)wncs_smith_add_x_2f(acc, y, 8u);
    p[1] = (uint32_t)wncs_smith_add_x_2f(acc, y, 14u);
    p[2] = (uint32_t)wncs_smith_add_x_2f(acc, y, 15u);
    put16(f); put16(u);
    for (uint8_t j = 0; j < 3u; j++) { put32(p[j]); }
""", after="""
  put16(wncs_sat_events_get());
""")


@pytest.fixture(scope="module")
def ctrl_project():
    from wncs.design.pipeline import load_design

    return build_uno_node(load_design(None), "controller", "adaptive-smith", "dfr")[0]


def test_smith_y_fb_duty_sig_and_add_x_2f_on_the_avr_are_the_exact_values(ctrl_project, tmp_path):
    """On the chip, for the int16 extremes, the values around the overflow of each 16-bit operation and random
    operands: wncs_smith_y_fb(y, yh, yd) = clamp(y + yh - yd) (both of its overflow cases: yh - yd beyond int16,
    and y + (yh - yd) beyond it), wncs_smith_duty_sig(duty, 5) = clamp(duty 32) (around 1023/1024 and
    -1024/-1025, the limits of the shift), each clamped result one saturation event, and
    wncs_smith_add_x_2f(acc, x, F) = acc + x 2^F modulo 2^32 for F = 8, 14, 15 (the byte form's range; the
    carries across every byte). Exact: no tolerance."""
    frac = int(next(line.split()[2].rstrip("u") for line in
                    (ctrl_project / "lib" / "wncs" / "wncs_consts.h").read_text().splitlines()
                    if line.startswith("#define WNCS_K_SIG_FRAC ")))
    lim = 32767 >> frac
    edge = [-32768, -32767, -16384, -lim - 2, -lim - 1, -lim, -1, 0, 1, lim, lim + 1, 16383, 16384, 32767]
    rng = np.random.default_rng(5)
    cases = [(y, a, b) for y in edge for a in edge for b in (-32768, -16384, -1, 0, 1, 16384, 32767)]
    cases += [tuple(int(v) for v in rng.integers(-32768, 32768, 3)) for _ in range(300)]
    write_cases(tmp_path, "int16_t", cases)
    lib = ctrl_project / "lib" / "wncs"
    out = list(run_program(tmp_path, SMITH_AVR, 16 * len(cases) + 2, len(cases) * 16 * 12 * 16 + 100_000,
                           include_dirs=[lib, ctrl_project / "include"], sources=[lib / "wncs_fixed.c", lib / "arch" / "avr" / "wncs_fixed_avr.c"]))
    assert len(out) == 16 * len(cases) + 2
    raw = np.frombuffer(bytes(out[:-2]), dtype=np.uint8).reshape(-1, 16)
    got = raw[:, :4].copy().view("<i2").reshape(-1, 2).astype(np.int64)
    sat = lambda x: max(-32768, min(32767, x))  # noqa: E731
    want = np.array([(sat(y + a - b), sat(y * (1 << frac))) for y, a, b in cases])
    assert np.array_equal(got, want)
    # wncs_smith_add_x_2f: acc + x 2^F modulo 2^32 (a plain sum), acc = (yh << 16 | yd), for F = 8, 14, 15
    got = raw[:, 4:].copy().view("<u4").reshape(-1, 3).astype(np.int64)
    want = np.array([[((((a & 0xFFFF) << 16) | (b & 0xFFFF)) + y * (1 << f)) % (1 << 32) for f in (8, 14, 15)]
                     for y, a, b in cases])
    assert np.array_equal(got, want)
    # both overflow branches of y_fb and both limits of the duty were reached
    assert any(not -32768 <= a - b <= 32767 for y, a, b in cases)
    assert any(-32768 <= a - b <= 32767 and sat(y + a - b) != y + a - b for y, a, b in cases)
    assert {lim, lim + 1, -lim - 1, -lim - 2} <= {y for y, a, b in cases}
    events = sum(int(sat(y + a - b) != y + a - b) + int(sat(y << frac) != y << frac) for y, a, b in cases)
    assert events > 100 and int(np.frombuffer(bytes(out[-2:]), dtype="<u2")[0]) == min(events, 0xFFFF)
