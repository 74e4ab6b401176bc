"""The motor's own faults in the host emulator: the generated nodes stop the motor, latch, and restart bumplessly.

A cut encoder wire, an encoder stuck high or low and a blocked rotor give no edge; noise on the line
gives too many (wncs.sim.sensorfault). The plant's interlock (firmware/wncs_guard.c) must write PWM 0
within STOP_BUDGET_S (500 ms) of the fault, every time, and keep it there until the node is reset; it
must never trip on a healthy motor (steps, a low speed, a dead zone, encoder jitter, frame loss, an
outage). Motors: the thesis's and invented ones (30 ms to 1 s, second order, dead time, 11 to 1000
slots), each designed by the pipeline from its own model.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from wncs.design.config import load_config
from wncs.design.guard import STOP_BUDGET_S, guard_of_design
from wncs.design.pipeline import build_design, thesis_design
from wncs.errors import WncsError
from wncs.sim.cosim import SimConfig, simulate
from wncs.sim.nodebuild import host_compiler_available
from wncs.sim.sensorfault import parse_fault, stop_time

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host C compiler")


def _design(num, den, slots, theta=0.0):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "wncs.toml"
        p.write_text(f"[sensor]\nslots = {slots}\n")
        plant = {"num": num, "den": den, "units": {"input": "pwm", "output": "rps"}, "input_delay": theta}
        return build_design(load_config(p), plant, "p.json")


MOTORS = {
    "thesis": lambda: thesis_design(),
    "fast-30ms": lambda: _design([0.8 / 0.03], [1, 1 / 0.03], 20),
    "slow-1s-11-slots": lambda: _design([0.3], [1, 1.0], 11),
    "second-order-dead-time": lambda: _design([0.5 / (0.6 * 0.04)], [1, 1 / 0.6 + 1 / 0.04, 1 / (0.6 * 0.04)], 60,
                                              0.04),
    "1000-slots": lambda: _design([0.4 / 0.15], [1, 1 / 0.15], 1000, 0.04),
}
_CACHE: dict = {}


def motor(name):
    if name not in _CACHE:
        _CACHE[name] = MOTORS[name]()
    return _CACHE[name]


def _run(d, fault=None, **kw):
    kw.setdefault("controller", "adaptive-smith")
    kw.setdefault("network", "relay")
    kw.setdefault("duration", 12.0)
    return simulate(SimConfig(design=d, motor_fault=fault, **kw))


# ----------------------------------------------------------------------------- stops

@pytest.mark.parametrize("board", ["uno", "due"])
@pytest.mark.parametrize("controller, network", [("adaptive-smith", "relay"), ("pi", "p2p+loss=0.2"), ("wired", "p2p")])
@pytest.mark.parametrize("fault, code", [("cut@7", "stall"), ("stuck-high@7.013", "stall"), ("stuck-low@9.5", "stall"),
                                         ("stall@10.0", "stall"), ("emi@7:50000", "overspeed")])
def test_thesis_motor_fault_stops_the_motor_within_500_ms(board, controller, network, fault, code):
    """At 7 s the motor runs at 150 rps, at 9.5 s it is decelerating to 60 rps, at 10 s the setpoint steps
    down (the PI's duty drops to 0 with the fault: the count pauses, it does not restart)."""
    r = _run(motor("thesis"), fault, board=board, controller=controller, network=network)
    stop = r.meta["motor_fault"]["stop_s"]
    assert stop <= STOP_BUDGET_S, f"PWM 0 {stop * 1000:.0f} ms after {fault}"
    assert r.counters["fault"] == code
    # latched: PWM 0 from the stop to the end of the run (stop_time checks no later duty was written)
    t_fault = parse_fault(fault).start_s
    assert r.counters["fault_samples"] >= (12.0 - t_fault - STOP_BUDGET_S) / 0.02 - 2


@pytest.mark.parametrize("name", [m for m in MOTORS if m != "thesis"])
@pytest.mark.parametrize("fault", ["cut@7", "stall@10", "emi@7:200000"])
def test_invented_motors_stop_within_500_ms(name, fault):
    d = motor(name)
    g = guard_of_design(d)
    assert g.within_budget, g.summary()
    r = _run(d, fault, board="due")
    assert r.meta["motor_fault"]["stop_s"] <= STOP_BUDGET_S, (name, fault, r.meta["motor_fault"], g.summary())
    assert r.counters["fault"] == ("overspeed" if fault.startswith("emi") else "stall")


def test_noise_the_glitch_filter_keeps_below_the_motors_top_speed_trips_nothing():
    """A noise rate the filter passes at less than the overspeed limit (a few hundred edges per second on
    the thesis motor's 4,000 at top speed) is the controller's to live with, not a fault."""
    r = _run(motor("thesis"), "emi@7:300", board="uno")
    assert r.counters["fault"] == "none" and r.counters["fault_samples"] == 0


# ----------------------------------------------------------------------------- no false trips

HEALTHY = [
    ("steps, relay", dict(controller="adaptive-smith", network="relay")),
    ("steps, 20 % loss, dead zone, jitter", dict(controller="adaptive-smith", network="p2p+loss=0.2", deadzone=8.0,
                                               motor_noise=0.1)),
    ("1 s outage", dict(controller="smith", network="p2p+blackout=7:1:hold")),
    ("low speed", dict(controller="pi", network="p2p", setpoint=[[0.0, 0.0], [1.0, 5.0], [6.0, 0.0], [8.0, 8.0]])),
    ("wired, dead zone", dict(controller="wired", network="p2p", deadzone=8.0, motor_noise=0.1)),
]


@pytest.mark.parametrize("name", list(MOTORS))
@pytest.mark.parametrize("case, kw", HEALTHY, ids=[h[0] for h in HEALTHY])
def test_a_healthy_motor_never_trips(name, case, kw):
    d = motor(name)
    kw = dict(kw)
    if "setpoint" in kw:   # the low speeds as fractions of this motor's range
        top = max(r for _, r in d["setpoint"]["profile"])
        kw["setpoint"] = [[t, r / 150.0 * top] for t, r in kw["setpoint"]]
    r = _run(d, board="uno", **kw)
    assert r.counters["fault_samples"] == 0 and r.counters["fault"] == "none", (name, case)


# ----------------------------------------------------------------------------- reset

def _iae(t, r, y, t0, t1):
    m = (t >= t0) & (t < t1)
    return float(np.trapezoid(np.abs(r[m] - y[m]), t[m]))


@pytest.mark.parametrize("controller", ["adaptive-smith", "pi", "wired"])
def test_after_a_reset_the_loop_restarts_from_rest(controller):
    """The wire mended at 9 s, the motor node reset at 10 s: the loop starts as a fresh one does, with no
    wound-up integral and no predictor state behind it (the controller sees the plant's BOOT frames and
    restarts from rest). The controller's setpoint there is 60 rps; the wired board's profile starts
    again with the board. Compared with a run that starts at rest, over the 1.9 s before the next
    setpoint step: the peak speed within two encoder counts (no kick), the IAE within 25 % (the first
    answer must answer a sample of the new boot: the restart may begin one or two samples later, 60 rps x
    40 ms = 2.4 rps s of the fresh run's 12), and the speed within two counts of the setpoint after 1 s."""
    d = motor("thesis")
    a = _run(d, "cut@7-9", controller=controller, network="p2p", duration=14.0, plant_reset_s=10.0)
    assert a.meta["motor_fault"]["stop_s"] <= STOP_BUDGET_S and a.counters["fault"] == "stall"
    fresh = None if controller == "wired" else [[0.0, 60.0]]
    b = _run(d, None, controller=controller, network="p2p", duration=2.0, setpoint=fresh)
    ma, mb = (a.t >= 10.0) & (a.t < 11.9), b.t < 1.9
    assert _iae(a.t, a.r, a.y, 10.0, 11.9) == pytest.approx(_iae(b.t, b.r, b.y, 0.0, 1.9), rel=0.25)
    assert a.y[ma].max() <= b.y[mb].max() + 5.0
    late = (a.t > 11.0) & (a.t < 11.9)
    assert np.all(np.abs(a.y[late] - a.r[late]) <= 5.0)


def test_stop_time_reads_the_pwm_writes():
    w = [(1.0, 100), (2.0, 120), (2.3, 0), (2.5, 0)]
    assert stop_time(w, 2.0) == pytest.approx(0.3)
    assert stop_time(w + [(2.7, 50)], 2.0) == math.inf
    assert stop_time(w + [(3.0, 50), (3.2, 0)], 2.0, until_s=2.9) == pytest.approx(0.3)


@pytest.mark.parametrize("spec, msg", [("bogus@1", "KIND one of"), ("cut", "KIND one of"), ("cut@x", "numbers"),
                                       ("cut@-1", "numbers"), ("cut@2-1", "after START_S"), ("emi@1", "RATE"),
                                       ("cut@1:5", "only emi")])
def test_bad_fault_specs_are_one_line(spec, msg):
    with pytest.raises(WncsError, match=msg):
        parse_fault(spec)


def test_the_faults_command_sweeps_the_motor_faults(run_cli):
    """`wncs faults --axes sensor`: each fault kind at each start time, the fault latched and the worst stop."""
    res = run_cli("faults", "--axes", "sensor", "--board", "uno", "--seeds", "1", "--duration", "14", "--json")
    assert res.rc == 0, res.stderr
    import json

    got = {p["kind"]: p for p in json.loads(res.stdout)["sensor"]}
    assert set(got) == {"cut", "stuck-high", "stuck-low", "stall", "emi"}
    for kind, p in got.items():
        assert p["fault"] == ("overspeed" if kind == "emi" else "stall") and p["runs"] == 4
        assert p["worst_stop_s"] <= STOP_BUDGET_S
    bad = run_cli("faults", "--axes", "sensor", "--duration", "10")
    assert bad.rc == 2 and "--duration must be >= 14" in bad.stderr and "Traceback" not in bad.stderr
