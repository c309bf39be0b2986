"""A motor that changes in mid-run: the estimator notices, says not ready, re-identifies."""

import math

from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np
import pytest

H = 1e-3
BEFORE = MotorParameters()
AFTER = MotorParameters(A=80.0, B=20.0, mu=30.0)
CHANGE_AT = 1.5


@pytest.mark.parametrize(('noise', 'detect_within'), [(0.0, 0.2), (1e-3, 0.6)],
                         ids=['noise-free', 'paper-noise'])
def test_load_change_is_detected_and_reidentified(noise: float, detect_within: float) -> None:
    motor = DCMotor(BEFORE)
    encoder = Encoder(EncoderParameters(noise_std=noise, seed=1))
    est = AlgebraicEstimator(sample_time=H)
    applied = 0.0
    rows = []
    for k in range(3001):
        t = k * H
        if k == int(round(CHANGE_AT / H)):
            motor.set_parameters(AFTER)
        e = est.update(t, encoder.measure(motor.position), applied)
        rows.append((t, e.A, e.B, e.mu, float(e.ready)))
        applied = motor.step(5.0 + 2.0 * math.sin(20.0 * t), H)
    log = np.array(rows)
    t, ready = log[:, 0], log[:, 4] > 0
    falls = t[1:][ready[:-1] & ~ready[1:]]
    assert falls.size == 1 and CHANGE_AT < falls[0] <= CHANGE_AT + detect_within
    assert est.counters['parameter_changes'] == 1
    before = ready & (t < CHANGE_AT)
    after = ready & (t > falls[0])
    assert before.any() and after.any()
    for mask, truth in ((before, BEFORE), (after, AFTER)):
        assert np.all(np.abs(log[mask, 1] / truth.A - 1.0) < 0.01)
        assert np.all(np.abs(log[mask, 2] / truth.B - 1.0) < 0.01)
