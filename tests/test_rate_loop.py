"""The closed loop of the pure cores at another sample rate, with the period from the stamps.

The loop of ``tests/test_safety_loop.py`` (motor, estimator, controller in lock step) at
200 Hz, the estimator and the controller at their defaults: the estimator's ``sample_time``
is unset, so that the period comes from the samples' stamps (``StampedEstimator``).
"""

import math

from adaptive_pd import AdaptivePD
from algebraic_estimator import StampedEstimator
from algebraic_estimator.sample_period import PERIOD_INTERVALS
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np

H = 0.005  # s, a 200 Hz driver
PAPER = MotorParameters()


def test_a_200_hz_loop_with_the_defaults_identifies_switches_and_tracks() -> None:
    motor, sensor = DCMotor(PAPER), Encoder(EncoderParameters())
    estimator, controller = StampedEstimator(), AdaptivePD()
    applied, errors, switched_at = 0.0, [], math.nan
    for k in range(int(round(3.0 / H)) + 1):
        t = k * H
        measured = sensor.measure(motor.position, t)
        voltage = controller.update(t, measured, estimator.update(t, measured, applied))
        if controller.state.switched and math.isnan(switched_at):
            switched_at = t
        errors.append(controller.state.reference_position - motor.position)
        applied = motor.step(voltage, H)
    assert estimator.period.period == H and estimator.problem == ''
    assert estimator.counters['gaps'] == 0
    assert controller.fault is None and switched_at < 1.0
    # Tracking over the last 0.5 s as at 1 kHz on exact data (tests/test_safety_loop.py).
    assert math.sqrt(float(np.mean(np.square(errors[-int(0.5 / H):])))) < 1e-4


def test_a_contradicting_sample_time_is_reported_within_a_second_of_stamps() -> None:
    """sample_time 1 ms on a 200 Hz driver: the problem is known on the tenth sample."""
    motor = DCMotor(PAPER)
    estimator, controller = StampedEstimator(sample_time=0.001), AdaptivePD()
    applied, k = 0.0, 0
    while not estimator.problem:
        t = k * H
        estimate = estimator.update(t, motor.position, applied)
        voltage = controller.update(t, motor.position, estimate)
        applied = motor.step(voltage, H)
        k += 1
    assert k == PERIOD_INTERVALS + 1  # samples: 45 ms of stamps
    assert 'sample_time = 0.001 s' in estimator.problem
