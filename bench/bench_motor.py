#!/usr/bin/env python3
"""Cost of one motor step: the closed-form modal Motor against a matrix-exponential state-space step.

The co-simulation advances the motor to every event (ticks, frame arrivals) at arbitrary float
times, so every step has a new ``dt``. ``wncs.sim.motor.Motor.advance`` is closed form in the
modal coordinates; the reference is the textbook step ``z <- expm(M dt) z`` of the augmented
(speed state, angle) system that the old ``plant.Motor`` computed once per distinct ``dt``.
Both give the same state to 1e-9 (tests/sim/test_motor.py). Best of 5 runs of 20000 random steps,
for the thesis's first-order motor and a second-order one (eq. 2.22).

    python bench/bench_motor.py
"""

import sys
from pathlib import Path

import numpy as np

from timing import best
from wncs.sim.motor import Motor

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from motor_reference import ExpmMotor  # noqa: E402  (the reference lives with the tests)


def main() -> int:
    steps = 20000
    rng = np.random.default_rng(0)
    dts = rng.uniform(1e-4, 0.02, steps).tolist()
    duties = rng.uniform(0, 255, steps).tolist()
    for label, num, den in (("1st order (eq. 2.23)", [4.159], [1.0, 3.888]),
                            ("2nd order (eq. 2.22)", [50.0], [1.0, 12.0, 20.0])):
        m = Motor(num, den)

        def modal():
            for u, dt in zip(duties, dts):
                m.set_duty(u)
                m.advance(dt)

        ref = ExpmMotor(num, den)

        def expm():
            for u, dt in zip(duties, dts):
                ref.step(u, dt)

        tm, te = best(modal) / steps, best(expm) / steps
        print(f"{label}: modal Motor {tm * 1e6:.2f} us/step, expm state space {te * 1e6:.1f} us/step, "
              f"ratio {te / tm:.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
