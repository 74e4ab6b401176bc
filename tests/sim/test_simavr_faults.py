"""The Uno's own firmware under the motor's faults: both nodes on simavr in the closed loop
(wncs.sim.simavr.simulate_simavr), the encoder's edges raised on the plant's INT0 pin, so that its
interrupt, its glitch filter, its interlock and its PWM pin (OC1A) are the real ones.

On the thesis motor at 150 rps (the profile's second level) a fault from 5.5 s:
``cut`` / ``stuck-low`` (the pin sees no rising edge), ``stall`` (the rotor blocked) and ``emi`` (noise
edges at 50,000 per second beside the motor's: the filter, 91 us on this design, passes at most 219 a
sample, above the overspeed limit of 165). The PWM must be 0 within 500 ms, latched, with the fault's
status bit; the same figures as the host emulator's within two samples (the tick's phase and the
edges' timing are the chip's here).
"""

from __future__ import annotations

import pytest

from wncs.design.guard import STOP_BUDGET_S
from wncs.design.pipeline import thesis_design
from wncs.firmware.toolchain import toolchain_available
from wncs.sim.cosim import SimConfig, simulate
from wncs.sim.simavr import simavr_available, simulate_simavr

pytestmark = pytest.mark.skipif(not (simavr_available() and toolchain_available("avr-gcc")),
                                reason="needs simavr (libsimavr-dev) and avr-gcc with the Arduino core")


@pytest.mark.parametrize("fault, code", [("cut@5.5", "stall"), ("stuck-low@5.5", "stall"), ("stall@5.5", "stall"),
                                         ("emi@5.5:50000", "overspeed")])
def test_the_uno_firmware_stops_the_motor_on_a_sensor_fault(fault, code):
    cfg = SimConfig(design=thesis_design(), board="uno", controller="pi", network="p2p", duration=7.0,
                    motor_fault=fault)
    a = simulate_simavr(cfg)
    stop = a.meta["motor_fault"]["stop_s"]
    assert stop <= STOP_BUDGET_S, stop
    assert a.counters["fault"] == code and a.counters["fault_samples"] >= (7.0 - 5.5 - STOP_BUDGET_S) / 0.02 - 2
    assert a.counters["simavr"]["plant"]["resets"] == 0
    b = simulate(cfg)
    assert b.counters["fault"] == code
    assert abs(stop - b.meta["motor_fault"]["stop_s"]) <= 0.04 + 1e-9
