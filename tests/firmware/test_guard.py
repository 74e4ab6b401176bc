"""The motor interlock: its limits (wncs.design.guard) against an independent computation, and the C
firmware/wncs_guard.c against its MicroPython twin firmware/mpy/wncs_guard.py, integer for integer.

The limits are derived from the model; here they are checked against scipy's root finder on the
closed-form angle of a first-order motor, ``theta(t) = K d (t - tau (1 - e^(-t/tau)))`` (no dead time;
the dead time is a shift), for the thesis motor and for motors from 30 ms to 1 s with 11 to 1000 slots.
"""

from __future__ import annotations

import ctypes
import math
import random
import subprocess
import types

import pytest
from scipy.optimize import brentq

from conftest import ROOT
from wncs.design.guard import (MIN_DUTY_FRACTION, OVERSPEED_FACTOR, STOP_BUDGET_S, TIME_MARGIN, derive_guard,
                               first_edge_time, guard_of_design)
from wncs.design.pipeline import thesis_design
from wncs.errors import WncsError
from wncs.firmware import variants
from wncs.firmware.protocol import render_c
from wncs.registry import MODEL_FULL_SCALE, MotorFault
from wncs.sim.mpyref import load_runtime

FW = ROOT / "firmware"

#: (K rps per count, tau s, slots, dead time s): the thesis motor and invented ones
MOTORS = [(4.159 / 3.888, 1 / 3.888, 20, 0.0), (0.8, 0.03, 20, 0.0), (0.3, 1.0, 11, 0.0), (0.4, 0.15, 100, 0.04),
          (0.4, 0.15, 1000, 0.04), (0.08, 1.0, 11, 0.0), (0.8, 0.04, 11, 0.02)]


def _t_first_closed_form(k, tau, slots, theta, d):
    f = lambda t: k * d * (t - tau * (1 - math.exp(-t / tau))) - 1.0 / slots  # noqa: E731
    return theta + brentq(f, 1e-9, 100.0, xtol=1e-12)


@pytest.mark.parametrize("k, tau, slots, theta", MOTORS)
def test_first_edge_time_matches_the_closed_form(k, tau, slots, theta):
    """The step response's angle reaches one slot pitch when the closed form says, within the 1 ms grid
    the derivation integrates on (the limits are whole samples of 20 ms, so 1 ms is 5 % of one)."""
    for d in (12.0, 25.5, 100.0, 255.0):
        got = first_edge_time([k / tau], [1.0, 1.0 / tau], theta, slots, d)
        assert got == pytest.approx(_t_first_closed_form(k, tau, slots, theta, d), abs=1e-3)


@pytest.mark.parametrize("k, tau, slots, theta", MOTORS)
def test_limits_follow_from_the_model(k, tau, slots, theta):
    ts = 0.02
    g = derive_guard([k / tau], [1.0, 1.0 / tau], theta, slots, ts, [10.0, 40.0])
    assert g.duty_min >= MIN_DUTY_FRACTION * MODEL_FULL_SCALE - 1e-9
    t1 = _t_first_closed_form(k, tau, slots, theta, g.duty_min)
    # still_s: the margin times the closed-form time to the first edge, rounded up to samples
    assert g.still_s == pytest.approx(max(2 * ts, math.ceil(TIME_MARGIN * t1 / ts - 1e-6) * ts), abs=1e-9)
    assert g.stop_s == pytest.approx(g.still_s + 2 * ts)
    top = k * MODEL_FULL_SCALE
    assert g.top_rps == pytest.approx(top)
    assert g.over_counts == math.floor(OVERSPEED_FACTOR * top * slots * ts) + 2
    # the glitch filter passes the motor's own edges with a factor 2 to spare
    assert g.edge_min_s == pytest.approx(0.5 / (top * slots))
    if g.duty_min > MIN_DUTY_FRACTION * MODEL_FULL_SCALE + 0.1:
        # raised above the floor only as far as the stop budget needs (0.1 count: the report's resolution)
        assert g.within_budget
        lower = g.duty_min - 0.2
        t_lower = _t_first_closed_form(k, tau, slots, theta, lower)
        assert math.ceil(TIME_MARGIN * t_lower / ts - 1e-6) * ts + 2 * ts > STOP_BUDGET_S


def test_the_thesis_motor_stops_within_the_budget():
    g = guard_of_design(thesis_design())
    assert g.within_budget and g.stop_s <= STOP_BUDGET_S
    assert g.duty_min == pytest.approx(25.5) and g.still_s == pytest.approx(0.08)
    assert "motor interlock" in g.summary()


def test_a_motor_too_slow_for_its_encoder_says_so():
    g = derive_guard([2.0 / 255], [1.0, 1.0], 0.0, 11, 0.02, [1.0])  # 2 rps at full duty, 11 slots
    assert not g.within_budget and "above the 500 ms goal" in g.summary()


@pytest.mark.parametrize("num, den, msg", [([-1.0], [1.0, 1.0], "gain"), ([1.0], [1.0, 0.0], "pole at s = 0")])
def test_a_model_that_does_not_turn_forward_is_refused(num, den, msg):
    with pytest.raises(WncsError, match=msg):
        derive_guard(num, den, 0.0, 20, 0.02, [10.0])


# ----------------------------------------------------------------------------- C and MicroPython, bit for bit

_HARNESS = r"""
#include "wncs_guard.h"
static wncs_guard_t g;
static wncs_guard_config_t c;
void h_init(uint16_t duty, uint16_t still, uint16_t over, uint8_t n) {
    c.duty_q12 = duty; c.still_ms = still; c.over_counts = over; c.over_samples = n; wncs_guard_init(&g);
}
uint8_t h_tick(uint16_t ts, uint16_t duty, uint16_t counts) { return wncs_guard_tick(&g, &c, ts, duty, counts); }
uint16_t h_still(void) { return g.still_ms; }
uint8_t h_status(uint8_t f) { return wncs_fault_status(f); }
uint8_t h_fault(uint8_t s) { return wncs_status_fault(s); }
"""


@pytest.fixture(scope="module")
def guard_c(tmp_path_factory):
    d = tmp_path_factory.mktemp("guard")
    (d / "wncs_protocol.h").write_text(render_c())
    variants.write_c(d / variants.HEADER)
    (d / "h.c").write_text(_HARNESS)
    lib = d / "libguard.so"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC", f"-I{d}", f"-I{FW}",
                    str(d / "h.c"), str(FW / "wncs_guard.c"), "-o", str(lib)], check=True)
    dll = ctypes.CDLL(str(lib))
    u8, u16 = ctypes.c_uint8, ctypes.c_uint16
    dll.h_init.argtypes = [u16, u16, u16, u8]
    dll.h_tick.argtypes, dll.h_tick.restype = [u16, u16, u16], u8
    dll.h_still.restype = u16
    dll.h_status.argtypes, dll.h_status.restype = [u8], u8
    dll.h_fault.argtypes, dll.h_fault.restype = [u8], u8
    return dll


def _design(duty, still, over, n, ts=20):
    return types.SimpleNamespace(GUARD_DUTY_Q12=duty, GUARD_STILL_MS=still, GUARD_OVER_COUNTS=over,
                                 GUARD_OVER_SAMPLES=n, TS_MS=ts)


@pytest.mark.parametrize("seed", range(6))
def test_c_and_micropython_latch_the_same_fault_at_the_same_tick(guard_c, seed):
    """Random runs of duties and counts, with stretches of no edges and of noise: the same fault code and
    the same stall count after every tick (16-bit profile: the MicroPython boards' and the Uno's)."""
    rng = random.Random(seed)
    rt = load_runtime(16)
    cfg = (rng.randrange(200, 1500), rng.choice([40, 80, 120, 460]), rng.randrange(20, 300), rng.randrange(1, 5))
    guard_c.h_init(*cfg)
    g = rt.wncs_guard.Guard(_design(*cfg))
    latched = 0
    for k in range(3000):
        phase = (k // 40) % 4
        duty = rng.randrange(0, 4096) if phase else rng.randrange(0, 300)
        counts = 0 if phase == 1 else (rng.randrange(0, 65536) if phase == 3 and rng.random() < 0.5
                                       else rng.randrange(0, 60))
        a = guard_c.h_tick(20, duty, counts)
        b = g.tick(duty, counts)
        assert a == b and guard_c.h_still() == g.still_ms, k
        latched |= a
    assert latched, "the run never latched a fault: it would prove nothing"


def test_a_stall_latches_after_exactly_still_ms_and_stays(guard_c):
    guard_c.h_init(1000, 80, 200, 3)
    assert guard_c.h_tick(20, 2000, 30) == MotorFault.NONE.code
    for _ in range(3):
        assert guard_c.h_tick(20, 2000, 0) == MotorFault.NONE.code   # 20, 40, 60 ms
    assert guard_c.h_tick(20, 2000, 0) == MotorFault.STALL.code      # 80 ms
    assert guard_c.h_tick(20, 0, 50) == MotorFault.STALL.code        # latched: an edge does not clear it


def test_a_low_duty_pauses_and_an_edge_restarts_the_stall_count(guard_c):
    guard_c.h_init(1000, 80, 200, 3)
    guard_c.h_tick(20, 2000, 0)              # the duty at the last tick was 0: not driven yet
    guard_c.h_tick(20, 2000, 0)              # 20 ms
    guard_c.h_tick(20, 500, 0)               # below the duty: paused
    assert guard_c.h_still() == 20
    guard_c.h_tick(20, 2000, 0)              # (the last tick's duty was low: paused)
    guard_c.h_tick(20, 2000, 0)
    assert guard_c.h_still() == 40
    guard_c.h_tick(20, 2000, 1)              # an edge
    assert guard_c.h_still() == 0 and guard_c.h_tick(20, 2000, 0) == MotorFault.NONE.code


def test_overspeed_needs_its_samples_in_a_row(guard_c):
    guard_c.h_init(1000, 80, 200, 3)
    for counts in (201, 201, 150, 201, 201):
        assert guard_c.h_tick(20, 0, counts) == MotorFault.NONE.code
    assert guard_c.h_tick(20, 0, 65535) == MotorFault.OVERSPEED.code


def test_status_bits_round_trip(guard_c):
    rt = load_runtime(16)
    for m in MotorFault:
        bit = guard_c.h_status(m.code)
        assert bit == rt.wncs_guard.fault_status(m.code)
        assert guard_c.h_fault(bit | 0x01) == m.code == rt.wncs_guard.status_fault(bit | 0x01)
    assert guard_c.h_fault(0x1F) == MotorFault.NONE.code
