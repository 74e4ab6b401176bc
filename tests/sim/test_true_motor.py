"""A design's figures are true of the motor, not only of the identified model.

Each invented motor (first and second order, dead time, 11 .. 1000 slots, encoder edge noise) is
logged as the identification sketch logs it (the duty of each 20 ms tick and the whole encoder counts
of the same tick, under the capture's ``#wncs-ident`` line), identified with ``wncs identify``,
designed with ``wncs design`` on the defaults plus the slot count, and the generated wired firmware
is run in the emulator against the *true* motor (``SimConfig.motor``), not the identified one. The
design's step figures hold there within the issue's tolerances (3 points of overshoot, 10 % of the
settling time): the identification's error (K and tau within 1 % on these records) moves them by
less than that.
"""

from __future__ import annotations

import json

import pytest

from wncs import cli
from wncs.design.iddata import ident_header
from wncs.sim.emulator import host_compiler_available
from wncs.sim.motor import DeadTimeMotor, Motor
from wncs.sim.plant import random_potentiometer
from wncs.sim.runner import emulated_step

pytestmark = pytest.mark.skipif(not host_compiler_available(), reason="needs the host gcc/g++")

TS = 0.02
#: name -> (num, den, dead time s, slots, edge noise in slot pitches)
MOTORS = {
    "tau80-dead25-48slots-noisy": ([0.6 / 0.08], [1.0, 12.5], 0.025, 48, 0.05),
    "second-order-600-40-dead40-60slots": ([0.4 / (0.6 * 0.04)], [1.0, 1 / 0.6 + 1 / 0.04, 1 / (0.6 * 0.04)], 0.04, 60, 0.0),
    "tau40-11slots": ([1.07 / 0.04], [1.0, 25.0], 0.0, 11, 0.0),
    "tau1s-1000slots-noisy": ([0.3], [1.0, 1.0], 0.01, 1000, 0.05),
}


def _capture(path, num, den, theta, slots, noise, n=2500, seed=3):
    m = Motor(num, den, ts=TS, slots=slots, noise_std=noise, seed=seed)
    m.reset()
    plant = DeadTimeMotor(m, theta) if theta else m
    duty = random_potentiometer(n, TS, seed=seed)
    rows = [ident_header("same-tick", slots), "time_ms,pwm,counts"]
    for k, d in enumerate(duty):
        plant.set_duty(float(d))
        plant.advance(TS)
        rows.append(f"{20 * (k + 1)},{int(d)},{m.read_encoder()}")
    path.write_text("\n".join(rows) + "\n")


@pytest.mark.parametrize("name", list(MOTORS))
def test_the_design_of_an_identified_motor_holds_on_the_motor(name, tmp_path, capsys):
    num, den, theta, slots, noise = MOTORS[name]
    _capture(tmp_path / "ident.csv", num, den, theta, slots, noise)
    (tmp_path / "wncs.toml").write_text(f"[sensor]\nslots = {slots}\n")
    assert cli.main(["identify", str(tmp_path / "ident.csv"), "-o", str(tmp_path / "plant.json")]) == 0
    assert cli.main(["design", "--config", str(tmp_path / "wncs.toml"), "--plant", str(tmp_path / "plant.json"),
                     "-o", str(tmp_path / "design.json")]) == 0
    capsys.readouterr()
    d = json.loads((tmp_path / "design.json").read_text())
    a = d["controller"]["achieved"]
    assert a["settled"] and "worst_case" in a
    m = emulated_step(d, motor=(num, den, theta), motor_noise=noise, build_dir=str(tmp_path / "build"))
    assert abs(m.overshoot_pct - a["overshoot_percent"]) <= 3.0
    assert abs(m.settling_time - a["settling_time_s"]) <= 0.10 * a["settling_time_s"]
