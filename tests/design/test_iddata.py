"""wncs.design.iddata: the identification CSV's pairing and units, read the way the node logs them.

The data are what the identification sketch logs: the motor (wncs.sim.motor.Motor: an exact zero-order
hold over each 20 ms tick, the shaft angle integrated, the encoder's whole slot edges counted) driven by
the random potentiometer, one row per tick holding the duty applied during the tick and the counts of
that tick (``same-tick``), under the ``#wncs-ident`` line that ``wncs capture`` writes.
"""

import numpy as np
import pytest

from conftest import assert_raises_one_line
from wncs.design.iddata import DEFAULT_PAIRING, ident_header, load_csv
from wncs.design.ident import plausibility, select_order, tfest
from wncs.errors import WncsError
from wncs.sim.motor import Motor
from wncs.sim.plant import random_potentiometer

TS = 0.02


def _sketch_rows(k_gain, tau, slots, n=2500, seed=0):
    """(duty, counts) per tick of the identification sketch on a first-order motor K/(tau s + 1)."""
    m = Motor((k_gain / tau,), (1.0, 1.0 / tau), ts=TS, slots=slots, seed=seed)
    m.reset()
    duty = random_potentiometer(n, TS, seed=seed)
    counts = []
    for d in duty:
        m.hold(d, TS)              # the duty of this tick ...
        counts.append(m.read_encoder())   # ... and the counts of the same tick
    return duty, np.array(counts)


def _write(path, duty, counts, head, column="counts", scale=1.0):
    lines = ([head] if head else []) + [f"time_ms,pwm,{column}"]
    lines += [f"{20 * (k + 1)},{int(d)},{c * scale:g}" for k, (d, c) in enumerate(zip(duty, counts))]
    path.write_text("\n".join(lines) + "\n")
    return path


# the range of the issue: time constants 30 ms to 1 s, 11 to 1000 slots, gains 0.05 to 5 rps/count
MOTORS = [(0.4, 0.15, 100), (1.07, 0.04, 11), (1.07, 0.03, 60), (1.07, 1.0, 1000), (0.05, 0.5, 11), (5.0, 0.06, 500)]


@pytest.mark.parametrize("k_gain, tau, slots", MOTORS, ids=[f"K{k}-tau{int(t * 1000)}ms-{s}slots" for k, t, s in MOTORS])
def test_a_same_tick_capture_identifies_the_motor(tmp_path, k_gain, tau, slots):
    """K and tau within 1 % (the goal is 5 %; noise-free whole counts give 0.2 % at worst, the 11-slot
    0.5 s motor), the first order chosen, from the counts and the slots the capture line gives."""
    duty, counts = _sketch_rows(k_gain, tau, slots)
    data = load_csv(_write(tmp_path / "ident.csv", duty, counts, ident_header("same-tick", slots)))
    assert data.pairing == "same-tick" and "line 1" in data.pairing_reason and data.warnings == []
    assert data.units["output"] == "rps" and len(data) == len(duty) - 1
    models = [tfest(data, order=o) for o in (1, 2)]
    chosen, _ = select_order(models)
    assert chosen.order == 1
    assert models[0].gain == pytest.approx(k_gain, rel=0.01)
    assert models[0].time_constant == pytest.approx(tau, rel=0.01)
    assert plausibility(models[0], data) == []


def test_the_wrong_pairing_halves_a_fast_motor(tmp_path):
    """The same 40 ms, 11-slot capture read as next-tick (what a file without the line means): tau comes
    out near 20 ms, a sample short. This is what the line prevents."""
    duty, counts = _sketch_rows(1.07, 0.04, 11)
    p = _write(tmp_path / "bare.csv", duty, counts, None)
    data = load_csv(p, slots=11)
    assert data.pairing == DEFAULT_PAIRING == "next-tick" and data.pairing_reason == "assumed"
    assert len(data.warnings) == 1 and "#wncs-ident" in data.warnings[0] and "--pairing" in data.warnings[0]
    assert tfest(data, order=1).time_constant == pytest.approx(0.0205, abs=0.002)
    same = load_csv(p, slots=11, pairing="same-tick")
    assert same.warnings == [] and same.pairing_reason == "given (--pairing)"
    assert tfest(same, order=1).time_constant == pytest.approx(0.04, rel=0.01)


def test_the_sketchs_own_log_is_same_tick_counts(tmp_path):
    """The raw ``#wncs-log ... role=ident`` stream (t_ms, sample, duty, counts) reads as same-tick counts."""
    duty, counts = _sketch_rows(1.07, 0.257, 20, n=300)
    lines = ["#wncs-log v2 role=ident fields=t_ms,sample,duty,counts"]
    lines += [f"{20 * (k + 1)},{k & 0xFF},{int(d)},{c}" for k, (d, c) in enumerate(zip(duty, counts))]
    p = tmp_path / "log.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(WncsError, match="'counts' is encoder counts per sample: give --slots N"):
        load_csv(p)
    data = load_csv(p, slots=20)
    assert data.pairing == "same-tick" and "identification sketch" in data.pairing_reason
    np.testing.assert_allclose(data.y[:3], counts[:3] / 20 / TS)   # 2.5 rps per count
    np.testing.assert_array_equal(data.u[:3], duty[1:4])            # counts of tick k with the duty of k + 1


@pytest.mark.parametrize("column, scale, unit", [("omega_rad_s", 2 * np.pi, "rad/s"), ("speed_rpm", 60.0, "rpm"),
                                                 ("speed_crps", 100.0, "rps"), ("rps", 1.0, "rps")])
def test_the_column_name_gives_the_unit(tmp_path, column, scale, unit):
    duty, counts = _sketch_rows(1.07, 0.257, 20, n=300)
    p = _write(tmp_path / "u.csv", duty, counts / 20 / TS, ident_header("same-tick"), column, scale)
    data = load_csv(p)
    assert data.units["output"] == unit and column in data.output_unit_reason
    k = tfest(data, order=1).in_units("rps").gain
    assert k == pytest.approx(1.07, rel=0.01)   # the same motor in rps, whatever the file's unit


@pytest.mark.parametrize("head, column, kwargs, needles", [
    (ident_header("same-tick"), "omega_rad_s", {"output_units": "rpm"},
     ["--output-units rpm contradicts the output column 'omega_rad_s'", "rad/s"]),
    (ident_header("same-tick"), "counts", {"output_units": "rps"}, ["contradicts", "counts"]),
    (ident_header("same-tick", 20), "counts", {"slots": 11}, ["--slots 11 contradicts line 1", "slots=20"]),
    (ident_header("same-tick"), "rps", {"slots": 20}, ["--slots 20", "is a speed (rps)", "drop --slots"]),
    (ident_header("next-tick"), "rps", {"pairing": "same-tick"}, ["--pairing same-tick contradicts line 1",
                                                                  "pairing=next-tick"]),
    ("#wncs-ident v2 pairing=same-tick", "rps", {}, ["#wncs-ident of version v2", "reads v1"]),
    ("#wncs-ident v1 pairing=sometimes", "rps", {}, ["pairing=sometimes is not one of same-tick, next-tick"]),
    ("#wncs-ident v1 slots=0", "counts", {}, ["slots=0 is not a whole number of slots >= 1"]),
], ids=["units-vs-name", "units-vs-counts", "slots-vs-line", "slots-on-speed", "pairing-vs-line", "version",
        "bad-pairing", "bad-slots"])
def test_contradictions_are_one_line_naming_both(tmp_path, head, column, kwargs, needles):
    duty, counts = _sketch_rows(1.07, 0.257, 20, n=40)
    p = _write(tmp_path / "c.csv", duty, counts, head, column)
    assert_raises_one_line(lambda: load_csv(p, **kwargs), *needles)


def test_implausible_models_are_named(tmp_path):
    """rad/s data read as rps at 2345x (K = 2509 rps/count: 640,000 rps at full duty) is warned about; so
    is a motor whose time constant the record cannot show."""
    duty, counts = _sketch_rows(1.07, 0.257, 20, n=600)
    data = load_csv(_write(tmp_path / "big.csv", duty, counts / 20 / TS, ident_header("same-tick"), "rps", 2345.0))
    w = plausibility(tfest(data, order=1), data)
    assert len(w) == 1 and "rps/count" in w[0] and "outside 0.05-5000 rps" in w[0] and "--output-units" in w[0]
    duty, counts = _sketch_rows(1.07, 8.0, 1000, n=300)   # tau 8 s, a 6 s record
    data = load_csv(_write(tmp_path / "slow.csv", duty, counts, ident_header("same-tick", 1000)))
    w = plausibility(tfest(data, order=1), data)
    assert any("more than a third of the" in x for x in w), w


def _sketch_rows_fine(num, den, slots, dead_ms, n=2500, seed=0):
    """The identification sketch on a motor with a dead time, simulated in 1 ms holds: the duty reaches
    the motor dead_ms late, the counts of each 20 ms tick logged with that tick's duty."""
    m = Motor(num, den, ts=TS, slots=slots, seed=seed)
    m.reset()
    duty = random_potentiometer(n, TS, seed=seed)
    fine = np.repeat(duty, 20)
    fine = np.r_[np.full(dead_ms, duty[0]), fine][:fine.size]
    counts = []
    for k in range(n):
        for j in range(20):
            m.hold(fine[20 * k + j], 0.001)
        counts.append(m.read_encoder())
    return duty, np.array(counts)


# (num, den, slots, dead time ms, true order): first and second order, dead time a whole and a fractional
# number of samples, and none
DEAD = [((1.07 / 0.15,), (1.0, 1 / 0.15), 100, 40, 1), ((1.07 / 0.04,), (1.0, 1 / 0.04), 11, 30, 1),
        ((1.07 / 0.024,), (1.0, 1 / 0.6 + 1 / 0.04, 1 / 0.024), 60, 40, 2), ((4.159,), (1.0, 3.888), 20, 0, 1)]


@pytest.mark.parametrize("num, den, slots, dead_ms, order", DEAD,
                         ids=["1st-150ms-40dead", "1st-40ms-30dead", "2nd-600-40ms-40dead", "thesis-no-dead"])
def test_the_defaults_find_the_order_and_the_dead_time(tmp_path, num, den, slots, dead_ms, order):
    """wncs identify's defaults (the delay estimated, the order by BIC) on a same-tick capture: the true
    order, the dead time within 1 ms (the goal is one 20 ms sample; noise-free whole counts reach 0.1 ms),
    K within 1 %. The thesis's rule of 2.4.10 takes the first order with a 78 ms delay for the second-order
    motor (fits 99.42 and 99.51 %: within its 2 points)."""
    duty, counts = _sketch_rows_fine(num, den, slots, dead_ms)
    data = load_csv(_write(tmp_path / "ident.csv", duty, counts, ident_header("same-tick", slots)))
    models = [tfest(data, order=o, input_delay=True) for o in (1, 2)]
    chosen, table = select_order(models)
    assert chosen.order == order, table
    assert chosen.input_delay == pytest.approx(dead_ms / 1000, abs=0.001)
    assert chosen.gain == pytest.approx(num[0] / den[-1], rel=0.01)
    assert abs(chosen.input_delay - dead_ms / 1000) <= 3 * chosen.uncertainty["input_delay"] + 2e-4
    if order == 2:
        assert select_order(models, rule="thesis")[0].order == 1
