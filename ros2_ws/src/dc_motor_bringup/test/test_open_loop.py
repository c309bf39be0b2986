"""Tests of the pure parts of the open-loop demo (dc_motor_bringup.open_loop)."""

import math

from dc_motor_bringup.open_loop import constant_voltage_response, paper_voltage
from dc_motor_sim import DCMotor, MotorParameters
import numpy.testing as npt
import pytest


@pytest.mark.parametrize(('params', 'voltage_v'), [
    (MotorParameters(), 3.0),
    (MotorParameters(), -4.0),
    (MotorParameters(), 25.0),
    (MotorParameters(), 0.5),
    (MotorParameters(B=0.0), 2.0),
], ids=['forward', 'backward', 'saturated', 'stuck-below-friction', 'no-viscous-friction'])
def test_closed_form_matches_the_exactly_integrated_core(params: MotorParameters,
                                                         voltage_v: float) -> None:
    motor = DCMotor(params, position=0.25)
    for _ in range(1000):
        motor.step(voltage_v, 0.001)
    position, velocity = constant_voltage_response(params, voltage_v, 1.0, position_rad=0.25)
    # The core integrates each held step exactly; only rounding over 1000 steps separates them.
    npt.assert_allclose([motor.position, motor.velocity], [position, velocity],
                        rtol=1e-11, atol=1e-12)


def test_stuck_motor_does_not_move() -> None:
    assert constant_voltage_response(MotorParameters(), 0.5, 1.0) == (0.0, 0.0)


def test_paper_voltage() -> None:
    assert paper_voltage(0.0) == 5.0
    assert paper_voltage(math.pi / 40.0) == pytest.approx(7.0)
