"""The AVR assembly paths of wncs_fixed.h added in issue 10 round 5, on the simulated chip (simavr).

Each path gives the integer of the portable C99 definition (the exact value rounded half away from zero and
clamped, the form the host build and the Python model ``wncs.firmware.fixedpoint`` compute) and counts one
saturation event per clamped result, checked against a Python reference on the operands where the paths'
branches change (the int16 and int32 limits, the rounding half-way points) and on random ones. The older paths
are checked by ``tests/test_simavr.py::test_wncs_mul_diff_and_mul_on_the_avr_are_the_exact_products``.
"""
from __future__ import annotations

import subprocess

import numpy as np
import pytest

from wncs.firmware.toolchain import toolchain_available
from wncs.sim.simavr import AvrChip, build_harness, build_uno_node, simavr_available

pytestmark = pytest.mark.skipif(not (simavr_available() and toolchain_available("avr-gcc")),
                                reason="needs libsimavr-dev, libelf-dev, pkg-config and avr-gcc (scripts/setup.sh)")

PROGRAM = r"""
#include <avr/io.h>
#include <avr/pgmspace.h>
#include "wncs_fixed.h"
#include "cases.h"
static void put(uint8_t b) { while (!(UCSR0A & _BV(UDRE0))) { } UDR0 = b; }
static void put16(uint16_t v) { put((uint8_t)v); put((uint8_t)(v >> 8)); }
static void put32(uint32_t v) { put16((uint16_t)v); put16((uint16_t)(v >> 16)); }
int main(void)
{
  uint16_t i;
  UCSR0A = _BV(U2X0); UBRR0H = 0; UBRR0L = 1; UCSR0B = _BV(TXEN0); UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
  for (i = 0; i < N_CASES; i++) {
    int32_t v = (int32_t)pgm_read_dword(&CASES[i]);
    int16_t x = (int16_t)(uint16_t)(uint32_t)v;
    put16((uint16_t)wncs_sig_from_acc(v, 15u));                           /* the assembly block (n = 14, 15) */
    put16((uint16_t)wncs_sig_from_acc(v, 14u));
    put16((uint16_t)wncs_sig_from_acc(v, 13u));                           /* the 16-bit-halves form */
    put16((uint16_t)wncs_sig_from_acc(v, 9u));
    put32((uint32_t)wncs_mul((wncs_coef_t)16384, x));                     /* 2^14: the shifted word */
    put32((uint32_t)wncs_mul((wncs_coef_t)512, x));                       /* 2^9: 7 steps */
    put32((uint32_t)wncs_mul((wncs_coef_t)256, x));                       /* 2^8: a byte move */
    put32((uint32_t)wncs_mul((wncs_coef_t)(-32767 - 1), x));             /* -2^15: the multiply */
  }
  put16(wncs_sat_events_get());
  for (;;) { }
}
"""

RECORD = 4 * 2 + 4 * 4
SHIFTS = (15, 14, 13, 9)  # wncs_sig_from_acc's n, in the program's order


def _rnd(v: int, n: int) -> int:
    """v / 2^n rounded half away from zero (wncs_acc_rshift_round)."""
    return (1 if v >= 0 else -1) * ((abs(v) + (1 << (n - 1))) >> n)


def _sat16(v: int) -> int:
    return max(-32768, min(32767, v))


@pytest.fixture(scope="module")
def runtime():
    """A generated controller's runtime (lib/wncs: the runtime with its generated headers)."""
    from wncs.design.pipeline import load_design

    proj, _ = build_uno_node(load_design(None), "controller", "adaptive-smith", "dfr")
    return proj / "lib" / "wncs"


def test_avr_paths_give_the_c99_integers_and_count_each_saturation(runtime, tmp_path):
    """wncs_sig_from_acc(v, n) for n = 15, 14 (the single assembly block: rounding add, floor shift and
    saturation by flags) and 13, 9 (the 16-bit-halves form) equal sat16(round_half_away(v / 2^n)) on every operand, across the int16 limits of the result
    (v = (32767.5 +- 1/2^15) 2^15 and its negative, the half-way points +-2^14 (n + 1 ulp), int32's extremes)
    and on random 32-bit operands; wncs_mul by a constant power of two is the exact product; and the events
    counted are exactly the clamped results (the +m operand orders the count like the C increment)."""
    edges = [0, 1, -1, 2, -2, (1 << 14) - 1, 1 << 14, (1 << 14) + 1, -(1 << 14) + 1, -(1 << 14), -(1 << 14) - 1,
             (1 << 13) - 1, 1 << 13, -(1 << 13), -(1 << 13) - 1, 2**31 - 1, -2**31, 2**31 - (1 << 14),
             -2**31 + (1 << 14)]
    for n in SHIFTS:
        top = 32767 * (1 << n) + (1 << (n - 1))  # the first v that rounds to 32768 (saturates)
        bot = -32768 * (1 << n) - (1 << (n - 1))  # the first v that rounds to -32769
        edges += [top - 2, top - 1, top, top + 1, bot - 1, bot, bot + 1, bot + 2]
    rng = np.random.default_rng(5)
    vals = edges + [int(v) for v in rng.integers(-2**31, 2**31, 300)] \
        + [int(v) for v in rng.integers(-2**30 - 2**16, 2**30 + 2**16, 300)]
    (tmp_path / "cases.h").write_text(
        f"#define N_CASES {len(vals)}u\nstatic const uint32_t CASES[] PROGMEM = {{\n"
        + ",\n".join(f"0x{v & 0xFFFFFFFF:08x}UL" for v in vals) + "};\n")
    (tmp_path / "t.c").write_text(PROGRAM)
    elf = tmp_path / "t.elf"
    subprocess.run(["avr-gcc", "-mmcu=atmega328p", "-Os", "-std=gnu11", f"-I{tmp_path}", f"-I{runtime}",
                    "-o", str(elf), str(tmp_path / "t.c"), str(runtime / "wncs_fixed.c")], check=True)
    out = []
    with AvrChip(elf, build_harness()) as chip:
        for part in range(1, 5):  # the harness keeps up to 8,191 TX bytes: take them in parts
            chip.run_until(part * (len(vals) * RECORD * 12 * 16 + 200_000) // 4)
            out += [int(x) for x in chip.take_tx()[1]]
    assert len(out) == len(vals) * RECORD + 2
    raw = np.frombuffer(bytes(out[:-2]), dtype=np.uint8).reshape(-1, RECORD)
    sig = raw[:, :8].copy().view("<i2").reshape(-1, 4).astype(np.int64)
    want = np.array([tuple(_sat16(_rnd(v, n)) for n in SHIFTS) for v in vals])
    assert np.array_equal(sig, want)
    x = [int(np.int16(np.uint16(v & 0xFFFF))) for v in vals]
    prods = raw[:, 8:].copy().view("<i4").reshape(-1, 4).astype(np.int64)
    assert np.array_equal(prods, np.array([(16384 * a, 512 * a, 256 * a, -32768 * a) for a in x]))
    events = sum(int(_rnd(v, n) != _sat16(_rnd(v, n))) for v in vals for n in SHIFTS)
    assert events > 100
    assert int(np.frombuffer(bytes(out[-2:]), dtype="<u2")[0]) == events
