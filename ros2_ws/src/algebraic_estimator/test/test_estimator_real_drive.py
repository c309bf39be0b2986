"""What a real drive needs from the estimator: an offset, asymmetric friction, model error.

An offset force, friction that differs between the directions, and a model that does not
explain the data to the encoder's noise.

Noise-free data are exact solutions of the model (``dc_motor_sim.DCMotor`` integrates each
sample exactly), so the identities hold to rounding and quadrature error.
"""

import math
from typing import Callable, List, Sequence, Tuple

from algebraic_estimator import AlgebraicEstimator, Estimate, UNKNOWN_STD
from algebraic_estimator.estimator import DirectionEstimates
from dc_motor_sim import DCMotor, MotorParameters
import numpy as np
import pytest

H = 1e-3
PAPER = MotorParameters()


def back_and_forth(t: float) -> float:
    """Return an exciting input that reverses the paper's motor every 0.3 s, V (within 9 V)."""
    sign = 1.0 if int(t / 0.3) % 2 == 0 else -1.0
    return sign * (6.0 + 3.0 * math.sin(30.0 * t))


def simulate(law: Callable[[float], float], samples: int, offset: float = 0.0,
             viscous: Tuple[float, float] = (PAPER.B, PAPER.B),
             lag: float = 0.0) -> List[Tuple[float, float, float]]:
    """Return (t, position, recorded voltage) of the paper's motor with a real drive's faults.

    ``offset`` c adds a constant force: the motor is driven by V - c / A, which is exact for
    theta'' + B theta' + mu sign(theta') + c = A V. ``viscous`` is B while moving forward
    and backward (switched at the sample after the velocity changes sign). ``lag`` is the time
    constant of a first-order lag between the recorded and the applied voltage, s: dynamics
    that the model does not have.
    """
    motor = DCMotor(PAPER)
    samples_out = [(0.0, 0.0, 0.0)]
    applied = 0.0
    for k in range(1, samples + 1):
        command = law((k - 1) * H)
        if lag > 0.0:
            applied += (command - applied) * (1.0 - math.exp(-H / lag))
        else:
            applied = command
        b_now = viscous[0] if motor.velocity >= 0.0 else viscous[1]
        if b_now != motor.params.B:
            motor.set_parameters(MotorParameters(A=PAPER.A, B=b_now, mu=PAPER.mu))
        driven = motor.step(applied - offset / PAPER.A, H)
        assert driven == applied - offset / PAPER.A, 'the amplifier saturated'
        samples_out.append((k * H, motor.position, command))
    return samples_out


def run(estimator: AlgebraicEstimator, data: List[Tuple[float, float, float]]) -> List:
    return [estimator.update(t, p, v) for t, p, v in data]


def test_offset_and_coulomb_friction_are_separated_once_both_directions_are_seen() -> None:
    offset = 6.0
    data = simulate(back_and_forth, 1500, offset=offset)
    with_offset = run(AlgebraicEstimator(sample_time=H, friction_offset=True), data)
    without = run(AlgebraicEstimator(sample_time=H), data)
    # Before the first reversal only mu + c is seen; it is reported as mu, with c = 0.
    first = with_offset[250]
    assert first.ready and first.c == 0.0
    assert first.mu == pytest.approx(PAPER.mu + offset, rel=1e-4)
    final = with_offset[-1]
    assert final.ready
    assert final.A == pytest.approx(PAPER.A, rel=1e-6)
    assert final.B == pytest.approx(PAPER.B, rel=1e-6)
    assert final.mu == pytest.approx(PAPER.mu, rel=1e-4)
    assert final.c == pytest.approx(offset, rel=1e-3)
    # Without the offset in the model, A and B are the same (each window eliminates its
    # constant friction) but mu is a compromise and c is never reported.
    assert all(e.c == 0.0 for e in without)
    assert without[-1].A == pytest.approx(PAPER.A, rel=1e-6)
    assert abs(without[-1].mu - PAPER.mu) > 0.5


def test_direction_estimates_equal_the_symmetric_model_on_a_symmetric_motor() -> None:
    estimator = AlgebraicEstimator(sample_time=H)
    assert estimator.direction_estimates() is None
    data = simulate(back_and_forth, 1000)
    run(estimator, data[:250])
    assert estimator.direction_estimates() is None  # one direction only so far
    run(estimator, data[250:])
    directions = estimator.direction_estimates()
    assert isinstance(directions, DirectionEstimates)
    np.testing.assert_allclose(
        [directions.A, directions.B_pos, directions.B_neg, directions.mu_pos,
         directions.mu_neg], [PAPER.A, PAPER.B, PAPER.B, PAPER.mu, PAPER.mu], rtol=1e-5)


def test_direction_estimates_recover_asymmetric_viscous_friction() -> None:
    viscous = (12.0, 18.0)
    data = simulate(back_and_forth, 1500, viscous=viscous)
    # misfit_policy 'scale': under 'reject' the second direction is a changed motor.
    estimator = AlgebraicEstimator(sample_time=H, misfit_policy='scale')
    run(estimator, data)
    directions = estimator.direction_estimates()
    assert directions is not None
    np.testing.assert_allclose(
        [directions.A, directions.B_pos, directions.B_neg, directions.mu_pos,
         directions.mu_neg], [PAPER.A, *viscous, PAPER.mu, PAPER.mu], rtol=1e-4)


@pytest.mark.parametrize('policy', ['auto', 'scale'])
def test_model_error_is_identified_where_the_reject_policy_refuses(policy: str) -> None:
    # A 0.5 ms lag between command and voltage: invisible to the model, and far above the
    # zero noise, so that the 'reject' policy restarts window after window.
    data = simulate(back_and_forth, 1500, lag=0.0005)
    reject = AlgebraicEstimator(sample_time=H, misfit_policy='reject')
    estimator = AlgebraicEstimator(sample_time=H, misfit_policy=policy, ready_rel_std=0.01)
    run(reject, data)
    estimates = run(estimator, data)
    final = estimates[-1]
    assert reject.counters['model_violations'] > 10
    assert all(not estimate.model_mismatch for estimate in run(
        AlgebraicEstimator(sample_time=H, misfit_policy='reject'), data))
    # 'auto' takes the second violation in a row for the model's, and stops rejecting.
    assert estimator.counters['model_violations'] == (2 if policy == 'auto' else 0)
    assert final.ready and final.model_mismatch
    assert 'model mismatch' in final.status and final.model_mismatch in final.status
    if policy == 'auto':  # the model is presumed to fit until the windows say otherwise
        assert not any(estimate.model_mismatch for estimate in estimates
                       if estimate.identification_time == 0.0)
    # The lag biases the estimates (by under 2 % here); the deviation is that of the windows'
    # scatter, no longer the zero noise's: far above the 1e-9 of the encoder noise alone.
    for value, truth, std in ((final.A, PAPER.A, final.A_std), (final.B, PAPER.B, final.B_std)):
        assert abs(value / truth - 1.0) < 0.02
        assert 1e-4 * truth < std


@pytest.mark.parametrize('policy', ['reject', 'scale'])
def test_noise_free_data_are_identified_exactly_under_either_policy(policy: str) -> None:
    data = simulate(back_and_forth, 700)
    final = run(AlgebraicEstimator(sample_time=H, misfit_policy=policy), data)[-1]
    assert final.ready
    np.testing.assert_allclose([final.A, final.B, final.mu], [PAPER.A, PAPER.B, PAPER.mu],
                               rtol=1e-5)


#: Before ready, a published deviation covers the error within this many of it (issue 13).
COVER = 3.0


def before_ready(estimates: Sequence[Estimate]) -> List[Estimate]:
    """Return the estimates before the first ready one that publish deviations of A and B."""
    out = []
    for estimate in estimates:
        if estimate.ready:
            break
        if estimate.A_std < UNKNOWN_STD and estimate.B_std < UNKNOWN_STD:
            out.append(estimate)
    return out


def covered(estimate: Estimate) -> bool:
    return (abs(estimate.A - PAPER.A) <= COVER * estimate.A_std
            and abs(estimate.B - PAPER.B) <= COVER * estimate.B_std)


def noisy(data: List[Tuple[float, float, float]], std: float,
          seed: int) -> List[Tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    return [(t, p + std * float(rng.standard_normal()), v) for t, p, v in data]


def test_a_lag_the_rows_show_is_reported_as_a_model_mismatch_before_ready() -> None:
    # A 0.5 ms lag, exact samples: the identification's rows disagree with the model by far
    # more than the noise floor, so the deviations of the noise alone claim 1e-6 of A where
    # the estimates are 1e-3 off; the windows' misfit says so.
    data = simulate(back_and_forth, 600, lag=5e-4)
    estimates = run(AlgebraicEstimator(sample_time=H), data)
    published = before_ready(estimates)
    assert len(published) > 20
    mismatched = [e for e in published if e.model_mismatch]
    assert mismatched, 'the misfit of the windows shows the lag'
    for estimate in mismatched:
        assert estimate.status.startswith('model mismatch: ')
        assert estimate.model_mismatch in estimate.status
    assert all(covered(e) or e.model_mismatch for e in published)
    # Readiness is the current window's own test (section 6); before ready only is the
    # mismatch its own state: the ready estimate reports it no more.
    ready = next(e for e in estimates if e.ready)
    assert ready.status == 'ready' and not ready.model_mismatch


@pytest.mark.parametrize('std, seed', [(0.0, 0), (1e-3, 1), (1e-3, 2), (1e-3, 3)],
                         ids=['exact', 'noise-1', 'noise-2', 'noise-3'])
def test_on_the_paper_model_the_deviations_cover_and_no_mismatch_is_reported(
        std: float, seed: int) -> None:
    data = noisy(simulate(back_and_forth, 1500), std, seed)
    assert not any(e.model_mismatch for e in run(AlgebraicEstimator(sample_time=H), data))
    # With the defaults the estimator is ready within its first window, before a second
    # one gives a deviation to test: readiness held back until 0.7 s of windows (three of
    # the 0.3 s strokes), the output-error stage off.
    estimates = run(AlgebraicEstimator(sample_time=H, min_identification_time=0.7,
                                       output_error=False), data)
    published = before_ready(estimates)
    assert len(published) > 300
    # Under the model the pooled misfit is chi-square with many degrees of freedom per
    # degree, mean 1: beyond CHI2_READY (9) it is not reached by chance.
    assert not any(e.model_mismatch for e in estimates)
    assert all(e.status.startswith('identifying') for e in published)
    # Calibrated Gaussian deviations leave 0.27 % of each beyond three; the samples of one
    # window are strongly correlated, so allow one window's worth (issue 13's 5 %).
    assert sum(not covered(e) for e in published) <= 0.05 * len(published)


def test_the_deviations_before_ready_are_at_least_the_noise_ones() -> None:
    # The misfit scale is at least 1 and the between-window covariance positive
    # semi-definite: the reported deviations never undercut the noise's prediction.
    data = noisy(simulate(back_and_forth, 400, lag=2e-4), 1e-4, 4)
    # An estimate reports the identification of the samples before it (finish).
    estimator = AlgebraicEstimator(sample_time=H)
    sol, noise = None, math.inf
    for t, position, voltage in data:
        estimate = estimator.update(t, position, voltage)
        if not (estimate.ready or sol is None or estimate.A_std >= UNKNOWN_STD):
            assert estimate.A_std >= noise * np.sqrt(sol.cov_unit[0, 0]) * (1.0 - 1e-12)
            assert estimate.B_std >= noise * np.sqrt(sol.cov_unit[1, 1]) * (1.0 - 1e-12)
        estimator.finish()
        sol, noise = estimator._solution, estimator.noise_std()
