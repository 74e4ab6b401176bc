"""The AVR layer's assembly paths (firmware/arch/avr/wncs_fixed_avr.h) on the simulated chip (simavr).

Each path gives the integer of the portable C99 definition (the exact value rounded half away from zero and
clamped, the form the host build and the Python model ``wncs.firmware.fixedpoint`` compute) and counts one
saturation event per clamped result, checked against a Python reference on the operands where the paths'
branches change (the int16 and int32 limits, the rounding half-way points) and on random ones. The older paths
are checked by ``tests/sim/test_simavr.py::test_wncs_mul_diff_and_mul_on_the_avr_are_the_exact_products``.
"""
from __future__ import annotations

import numpy as np
import pytest

from avr_program import NEEDS_CHIP, case_loop, run_program, write_cases
from wncs.sim.simavr import build_uno_node

pytestmark = NEEDS_CHIP

PROGRAM = case_loop(["wncs_fixed.h"], r"""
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
""", after="""
  put16(wncs_sat_events_get());
""")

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
    write_cases(tmp_path, "uint32_t", [v & 0xFFFFFFFF for v in vals])
    out = list(run_program(tmp_path, PROGRAM, len(vals) * RECORD + 2, len(vals) * RECORD * 12 * 16 + 200_000,
                           include_dirs=[runtime], sources=[runtime / "wncs_fixed.c", runtime / "arch" / "avr" / "wncs_fixed_avr.c"]))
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


RTT_PROGRAM = case_loop(["wncs_rtt.h"], setup="""
  wncs_rtt_t r;
  wncs_rtt_init(&r, 20u, 511u);
""", body=r"""
    uint8_t op = pgm_read_byte(&CASES[i].op), id = pgm_read_byte(&CASES[i].id);
    uint32_t t = pgm_read_dword(&CASES[i].t);
    uint16_t hold = pgm_read_word(&CASES[i].hold), v = 0;
    if (op == 0u) { wncs_rtt_on_send(&r, id, t); }
    else if (op == 1u) { v = (uint16_t)wncs_rtt_on_recv(&r, id, t, hold); }
    else { v = wncs_rtt_sample(&r, t); }
    put16(v);
""")


class _Rtt:
    """The estimator's rules (wncs_rtt.h, thesis 4.2-4.3 and eq. 4.2) in Python integers: the reference."""

    def __init__(self, ts_ms, max_ms, ring=32):
        self.ts, self.max, self.ring = ts_ms, max_ms, ring
        self.sent = {}  # slot -> (id, t_send), outstanding only
        self.est, self.last, self.fresh, self.started = 0, 0, False, False

    def send(self, ident, t):
        self.sent[ident % self.ring] = (ident, t)

    def recv(self, ident, t, hold):
        got = self.sent.get(ident % self.ring)
        if got is None or got[0] != ident:
            return 0
        dt = (t - got[1]) % 2**32
        if dt >= 2**31 or dt < hold:
            return 0
        del self.sent[ident % self.ring]
        self.last, self.fresh = min(dt - hold, self.max), True
        return 1

    def sample(self):
        if self.fresh:
            self.est, self.fresh = self.last, False
        elif self.started:
            self.est = min(self.est + self.ts, self.max)
        self.started = True
        return self.est


def test_rtt_estimator_on_the_avr_follows_the_rules(runtime, tmp_path):
    """wncs_rtt.c as built for the Uno (the borrow of dt - hold as the "hold exceeds the round trip" test, the
    16-bit clamp, the local estimate) against the rules in Python integers, on 3,000 random operations: sends
    with the clock stepping over the 2^32 wrap, replies with holds around the round trip (hold = dt - 1, dt,
    dt + 1), round trips above 2^16 ms and 2^31 ms (a reply "before" its send), stale, unknown and repeated ids,
    and samples with and without a fresh measurement."""
    rng = np.random.default_rng(3)
    ref, ops, out_ref = _Rtt(20, 511), [], []
    t, seq = 2**32 - 40_000, 0
    for _ in range(3000):
        kind = int(rng.integers(0, 3))
        if kind == 0:
            t = (t + int(rng.choice([1, 7, 20, 300, 70_000]))) % 2**32
            seq = (seq + 1) & 0xFF
            ops.append((0, seq, t, 0))
            ref.send(seq, t)
            out_ref.append(0)
        elif kind == 1:
            ident = (seq - int(rng.choice([0, 0, 1, 2, 31, 32, 40]))) & 0xFF
            got = ref.sent.get(ident % 32)
            dt = int(rng.choice([0, 3, 45, 600, 70_000, 2**31 + 5]))
            tr = ((got[1] if got else t) + dt) % 2**32
            hold = max(0, min(0xFFFF, dt + int(rng.choice([-1, 0, 1, -20, 5])))) if rng.random() < 0.5 \
                else int(rng.integers(0, 30))
            ops.append((1, ident, tr, hold))
            out_ref.append(ref.recv(ident, tr, hold))
        else:
            ops.append((2, 0, t, 0))
            out_ref.append(ref.sample())
    write_cases(tmp_path, [("op", "uint8_t"), ("id", "uint8_t"), ("t", "uint32_t"), ("hold", "uint16_t")], ops)
    out = run_program(tmp_path, RTT_PROGRAM, len(ops) * 2, len(ops) * 2 * 12 * 16 + 400_000, include_dirs=[runtime],
                      sources=[runtime / "wncs_rtt.c", runtime / "wncs_fixed.c", runtime / "arch" / "avr" / "wncs_fixed_avr.c"])
    got = np.frombuffer(bytes(out), dtype="<u2").astype(np.int64)
    assert got.tolist() == out_ref
    assert sum(1 for (o, *_), v in zip(ops, out_ref) if o == 1 and v == 1) > 100  # accepted replies
    assert sum(1 for (o, *_), v in zip(ops, out_ref) if o == 1 and v == 0) > 100  # rejected ones
