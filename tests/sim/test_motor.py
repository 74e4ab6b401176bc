"""wncs.sim.motor.Motor (closed-form modal ZOH) against an independent state-space reference.

The reference is the textbook discretisation (tests/motor_reference.py: state space, the shaft
angle appended, expm of the augmented matrix over each step). Both are
exact; they differ only by float round-off (speeds up to ~300 rps, angles up to ~50 rev over a
run), hence the 1e-9 tolerance, which is ~1e4 times the round-off seen and far below one encoder
slot (0.05 rev) or the 2.5 rps encoder resolution.
"""

import numpy as np
import pytest

from wncs.errors import WncsError
from wncs.sim.motor import Motor

from motor_reference import ExpmMotor


@pytest.mark.parametrize("num, den", [
    ([4.159], [1.0, 3.888]),                # thesis eq. 2.23
    ([50.0], [1.0, 12.0, 20.0]),            # two real poles
    ([400.0, 40.0], [1.0, 4.0, 400.0]),     # lightly damped complex pair with a zero
    ([1.0, 30.0, 100.0], [1.0, 30.0, 100.0]),  # biproper: direct feedthrough D = 1
])
def test_motor_equals_the_expm_state_space_reference(num, den):
    rng = np.random.default_rng(1)
    fast, ref = Motor(num, den), ExpmMotor(num, den)
    counts = 0
    theta_ref = 0.0
    for _ in range(300):
        duty = float(rng.uniform(0, 255))
        dt = float(rng.choice([rng.uniform(1e-7, 1e-5), rng.uniform(1e-4, 0.03), 0.02]))
        fast.set_duty(duty)
        fast.advance(dt)
        ref.step(duty, dt)
        assert fast.speed == pytest.approx(ref.speed, abs=1e-9)
        theta_ref = ref.z[ref.n]
        assert fast.angle + counts / fast.slots == pytest.approx(theta_ref, abs=1e-9)
        counts += fast.read_encoder()
    assert counts == int(np.floor(theta_ref * fast.slots + 1e-9)) and counts > 50


def test_two_half_steps_equal_one_step():
    a, b = Motor([50.0], [1.0, 12.0, 20.0]), Motor([50.0], [1.0, 12.0, 20.0])
    for d in (0, 80, 255, 10):
        a.set_duty(d)
        b.set_duty(d)
        a.advance(0.013)
        b.advance(0.0065)
        b.advance(0.0065)
        assert a.speed == pytest.approx(b.speed, abs=1e-12)
        assert a.angle == pytest.approx(b.angle, abs=1e-12)


def test_set_duty_keeps_fractions_hold_rounds():
    m = Motor([4.159], [1.0, 3.888], deadzone=3.0)
    m.set_duty(100.4)
    assert m.duty == 100.4
    m.set_duty(2.9)
    assert m.duty == 0.0
    m.hold(100.5, 0.0)
    assert m.duty == 101.0
    m.set_duty(1e6)
    assert m.duty == 255.0


def test_repeated_poles_are_rejected_with_a_fix():
    with pytest.raises(WncsError, match="repeated poles"):
        Motor([1.0], [1.0, 2.0, 1.0])
