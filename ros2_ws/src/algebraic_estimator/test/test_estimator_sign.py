"""A motor wired the other way round (A < 0) is identified and certified like a right one."""

import math
from typing import List, Tuple

from algebraic_estimator import AlgebraicEstimator, Estimate
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np
from numpy.testing import assert_allclose
import pytest

H = 1e-3
PAPER = MotorParameters()


def exciting(t: float) -> float:
    """Return the open-loop input 5 + 2 sin(20 t) V."""
    return 5.0 + 2.0 * math.sin(20.0 * t)


def run(wiring: float, samples: int, noise: float = 0.0, seed: int = 0,
        counts: int = 0) -> Tuple[List[Estimate], np.ndarray]:
    """Feed the motor ``wiring`` times the command and the estimator the command itself.

    That is what the estimator sees of a motor wired the other way round (wiring = -1): the
    commanded voltage and a motion opposite to it, a plant with gain -A. Returns the
    estimates and the true velocities (opposite to the command's direction for wiring -1).
    """
    motor = DCMotor(PAPER)
    encoder = Encoder(EncoderParameters(noise_std=noise, seed=seed,
                                        counts_per_revolution=counts))
    estimator = AlgebraicEstimator(sample_time=H)
    estimates = [estimator.update(0.0, encoder.measure(0.0), 0.0)]
    velocities = [0.0]
    for k in range(1, samples + 1):
        command = exciting((k - 1) * H)
        applied = wiring * motor.step(wiring * command, H)
        estimates.append(estimator.update(k * H, encoder.measure(motor.position), applied))
        velocities.append(motor.velocity)
    return estimates, np.array(velocities)


@pytest.mark.parametrize('wiring', [1.0, -1.0], ids=['right', 'reversed'])
def test_exact_data_identify_and_certify_either_sign(wiring: float) -> None:
    estimates, velocities = run(wiring, 400)
    ready = [index for index, estimate in enumerate(estimates) if estimate.ready]
    assert ready, 'never ready on exact, exciting data'
    final = estimates[-1]
    assert_allclose([final.A, final.B, final.mu], [wiring * PAPER.A, PAPER.B, PAPER.mu],
                    rtol=1e-4)
    error = np.array([estimates[k].velocity for k in ready]) - velocities[ready]
    assert math.sqrt(float(np.mean(error ** 2))) < 1e-4


@pytest.mark.parametrize('seed', range(3))
def test_noisy_data_certify_a_negative_a_within_two_percent(seed: int) -> None:
    right, _ = run(1.0, 600, noise=1e-3, seed=seed)
    reversed_, _ = run(-1.0, 600, noise=1e-3, seed=seed)
    ready = [estimate for estimate in reversed_ if estimate.ready]
    assert ready, 'never ready in 0.6 s at the paper noise'
    for estimate in ready:
        assert abs(estimate.A / -PAPER.A - 1.0) < 0.02
        assert abs(estimate.B / PAPER.B - 1.0) < 0.02
    # The same noise on the mirrored motion: ready as early as with the right wiring, since
    # the readiness is judged on relative deviations against |A|.
    first_right = next(e.t for e in right if e.ready)
    assert abs(ready[0].t - first_right) <= 0.05


def test_behind_an_encoder_a_negative_a_is_certified() -> None:
    estimates, _ = run(-1.0, 600, counts=2000)
    final = estimates[-1]
    assert final.ready
    assert_allclose([final.A, final.B], [-PAPER.A, PAPER.B], rtol=0.01)
