"""The largest failsafe a design may ask for still stops the motor, on every target.

``link.missed_frames_stop`` is a uint8 of the design ABI whose range (1..254) keeps the plant's
saturating 8-bit missed-sample counter able to exceed it: 255 would let a counter that stops at 255
never pass it (the failsafe off). A design at the top of the range runs in the emulator with the plant
node of each target: the host-compiled C at the Uno's 16-bit and the Due's 32-bit word, and the
generated MicroPython plant in the MicroPython VM. A blackout of the link from 2 s to 10 s must stop
the motor 254 samples (5.08 s) after the last control frame, not earlier, and keep it stopped.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

import goldens as golden
from wncs import abi
from wncs.firmware import protocol
from wncs.sim import scenarios
from wncs.sim.emulator import simulate

STOPPED = protocol.PROTOCOL.bit("sensor", "status", "stopped")
BLACKOUT = (2.0, 8.0)


@pytest.fixture(scope="module")
def design():
    d = copy.deepcopy(golden.thesis_design())
    d["link"]["missed_frames_stop"] = abi.param("missed_frames_stop").hi
    return d


def test_the_range_ends_below_the_counter_saturation():
    p = abi.param("missed_frames_stop")
    assert (p.ctype, p.lo, p.hi) == ("uint8_t", 1, 254)


@pytest.mark.parametrize("board", ["uno", "due", "pico"])
def test_the_largest_failsafe_stops_the_motor(design, board):
    n_stop = design["link"]["missed_frames_stop"]
    start, length = BLACKOUT
    cfg = scenarios.sim_config("pi-80", design, board=board, duration=12.0,
                               network=f"p2p+blackout={start}:{length}:drop", seed=1)
    res = simulate(cfg)
    ts = design["ts"]
    acts = np.asarray(res.meta["actuation_t"])
    last = acts[acts < start + length].max()               # the last control frame the plant applied
    assert abs(last - start) < 0.1, (board, last)           # sent before the blackout, in flight at most 0.1 s
    tt, duty = res.trace_t, res.trace_duty
    off = (tt > last) & (duty == 0)
    assert off.any() and res.counters["motor_stops"] >= 1, f"{board}: the plant never stopped the motor"
    t_stop = tt[np.argmax(off)]
    # the plant stops after n_stop samples without a frame: its watchdog counts whole ticks, so between
    # n_stop and n_stop + 1 sample periods after the last frame (+ one tick of phase)
    held = (t_stop - last) / ts
    assert n_stop <= held <= n_stop + 2, f"{board}: stopped {held:.2f} samples after the last frame"
    assert np.all(duty[(tt > last) & (tt < t_stop)] > 0)   # held until then
    assert np.all(duty[(tt >= t_stop) & (tt < start + length)] == 0)   # and stopped for the rest of the blackout
