"""The output-error stage: the exact hybrid step, its sensitivities, and the filter on data.

Noise-free data are exact solutions of the model (``dc_motor_sim.DCMotor`` integrates each
held interval exactly, stiction included), so the filter's model is the plant to rounding.
"""

import math
from typing import List, Tuple

from algebraic_estimator import AlgebraicEstimator, UNKNOWN_STD
from algebraic_estimator.held_step import exact_step, propagators
from algebraic_estimator.output_error import OutputErrorFilter, OutputErrorStage, OutputErrorState
from dc_motor_sim import DCMotor, MotorParameters
import numpy as np
from numpy.testing import assert_allclose
import pytest

H = 1e-3
PAPER = MotorParameters()


def reversing(t: float) -> float:
    """Return a voltage that reverses the paper's motor and stops it at rest, V."""
    if t % 0.5 >= 0.35:
        return 0.0  # no drive: the motor stops (within 0.12 s) and sticks
    return (3.0 if int(t / 0.5) % 2 == 0 else -3.0) + math.sin(20.0 * t)


def record(samples: int, noise: float = 0.0, seed: int = 0,
           params: MotorParameters = PAPER, late: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """Return positions (rad, with Gaussian noise) and the voltage before each sample (V).

    ``late``: the motor feels each voltage one sample after the one it is reported for (a
    plant off the model).
    """
    rng = np.random.default_rng(seed)
    motor = DCMotor(params)
    positions, voltages, held = [motor.position], [0.0], 0.0
    for k in range(1, samples):
        voltage = reversing(k * H)
        motor.step(held if late else voltage, H)
        held = voltage
        voltages.append(voltage)
        positions.append(motor.position)
    return np.array(positions) + noise * rng.standard_normal(samples), np.array(voltages)


def run_stage(positions: np.ndarray, voltages: np.ndarray, start: Tuple[float, float, float],
              noise: float, started: int = 0) -> OutputErrorStage:
    """Return the stage after the record, started at sample ``started`` with 10 % priors."""
    prior = (0.1 * start[0], 0.1 * start[1], 0.1 * start[0] * 10.0)
    stage = OutputErrorStage(H)
    for k, (position, voltage) in enumerate(zip(positions, voltages)):
        stage.push(float(position), float(voltage))
        if k == started:
            assert stage.start(start, prior, noise)
        stage.advance(noise)
    return stage


def fit(stage: OutputErrorStage, noise: float) -> OutputErrorState:
    """Return the stage's converged fit of the whole record (passes run on to the end)."""
    state = stage.advance(noise)
    for _ in range(10000):
        if state is not None and stage.converged and stage.backlog == 0:
            break
        state = stage.advance(noise)
    assert state is not None and stage.converged and stage.backlog == 0
    return state


@pytest.mark.parametrize('viscous', [0.0, 1e-3, 15.15, 600.0, -2.0],
                         ids=['B=0', 'series', 'paper', 'closed-form', 'negative'])
def test_propagators_agree_with_their_definitions(viscous: float) -> None:
    decay, phi1, phi2, dphi1, dphi2 = propagators(viscous, H)
    assert decay == pytest.approx(math.exp(-viscous * H), rel=1e-15)
    if viscous == 0.0:
        assert (phi1, phi2) == pytest.approx((H, H * H / 2.0), rel=1e-15)
        assert (dphi1, dphi2) == pytest.approx((-H * H / 2.0, -H ** 3 / 6.0), rel=1e-15)
        return
    assert phi1 == pytest.approx(-math.expm1(-viscous * H) / viscous, rel=1e-12)
    assert phi2 == pytest.approx((H - phi1) / viscous, rel=1e-6)
    # The B-slopes against central differences of the closed forms in extended steps.
    step = 1e-4 * max(abs(viscous), 1.0)
    above, below = propagators(viscous + step, H), propagators(viscous - step, H)
    assert dphi1 == pytest.approx((above[1] - below[1]) / (2.0 * step), rel=1e-6)
    assert dphi2 == pytest.approx((above[2] - below[2]) / (2.0 * step), rel=1e-6)


def step_cases() -> List[Tuple[float, float]]:
    """(velocity rad/s, voltage V) that exercise each branch of the paper's motor's step."""
    return [(0.0, 0.3), (0.0, 2.0), (0.0, -2.0), (1.0, 2.0), (1.0, -8.0), (0.02, 0.1),
            (0.02, -3.0), (-0.02, 3.0), (-1.5, 0.0)]


@pytest.mark.parametrize('velocity,voltage', step_cases(),
                         ids=['stuck', 'breakaway', 'breakaway back', 'moving', 'braking',
                              'stops and sticks', 'stops and reverses', 'reverses forward',
                              'coasting back'])
def test_exact_step_is_the_plant_and_its_jacobian_its_slopes(velocity: float,
                                                             voltage: float) -> None:
    motor = DCMotor(PAPER, position=0.3, velocity=velocity)
    motor.step(voltage, H)
    state = np.array([0.3, velocity, PAPER.A, PAPER.B, PAPER.mu])
    end_x, end_v, jx, jv = exact_step(0.3, velocity, voltage, PAPER.A, PAPER.B, PAPER.mu, H)
    assert end_x == pytest.approx(motor.position, abs=1e-15)
    assert end_v == pytest.approx(motor.velocity, abs=1e-14)
    # Central differences, the velocity not perturbed where it is 0 (a kink: the motion's
    # direction there is the drive's, not the velocity's).
    steps = (1e-6, 1e-7 if velocity != 0.0 else 0.0, 1e-4, 1e-4, 1e-4)
    for index, step in enumerate(steps):
        if step == 0.0:
            continue
        delta = np.zeros(5)
        delta[index] = step
        up = exact_step(*(state + delta)[:2], voltage, *(state + delta)[2:], H)
        down = exact_step(*(state - delta)[:2], voltage, *(state - delta)[2:], H)
        assert jx[index] == pytest.approx((up[0] - down[0]) / (2.0 * step), rel=1e-5,
                                          abs=1e-12)
        assert jv[index] == pytest.approx((up[1] - down[1]) / (2.0 * step), rel=1e-5,
                                          abs=1e-9)


def test_the_record_has_reversals_and_stops() -> None:
    """The premise of the tests below: the record reverses and sticks at rest."""
    motor = DCMotor(PAPER)
    rests, reversals, direction = 0, 0, 0.0
    for k in range(1, 1500):
        motor.step(reversing(k * H), H)
        if motor.velocity == 0.0:
            rests += 1
        elif direction and math.copysign(1.0, motor.velocity) != direction:
            reversals += 1
        direction = math.copysign(1.0, motor.velocity) if motor.velocity else direction
    assert rests >= 20 and reversals >= 2


def test_exact_data_give_the_exact_parameters_at_the_exact_linearization() -> None:
    positions, voltages = record(1500)
    truth = (PAPER.A, PAPER.B, PAPER.mu)
    # The noise the fit assumes is the estimator's floor on exact data (MISFIT_FLOOR).
    stage = run_stage(positions, voltages, truth, 1e-8)
    state = fit(stage, 1e-8)
    assert stage.passes == 1
    assert_allclose([state.A, state.B, state.mu], truth, rtol=1e-9)
    assert state.position == pytest.approx(float(positions[-1]), abs=1e-9)
    assert state.velocity == 0.0  # the record ends at rest, and so does the model


def test_exact_data_from_five_percent_off_within_the_linearization_error() -> None:
    """Passes converge; the fit then moves up to 0.33 % from its last linearization.

    RELINEARIZE of the 10 % priors: a second-order error of about 1e-5 of the values.
    """
    positions, voltages = record(1500)
    start = (1.05 * PAPER.A, 0.95 * PAPER.B, 1.05 * PAPER.mu)
    stage = run_stage(positions, voltages, start, 1e-8)
    state = fit(stage, 1e-8)
    assert stage.passes >= 2 and not stage.failed
    assert_allclose([state.A, state.B, state.mu], [PAPER.A, PAPER.B, PAPER.mu], rtol=1e-4)


def test_exact_data_the_fit_stays_within_its_own_deviations() -> None:
    """On exact data the deviations shrink by 1e8 from the prior's and stay positive.

    The noise is the estimator's floor on exact data (MISFIT_FLOOR, 1e-8 rad), so each
    deviation falls more than 1e7 below its prior's (30 % priors: 18, 4.5, 10 in their
    units), a variance 1e14 and more below, at the end of what a covariance update by
    subtraction resolves in double precision. The deviations
    must stay positive, and the fit within two of them of the truth: the data carry only
    rounding (1e-15 rad), so a fit that is further off than its deviations is the
    arithmetic's error, not the data's.
    """
    positions, voltages = record(1500)
    truth = np.array([PAPER.A, PAPER.B, PAPER.mu])
    stage = OutputErrorStage(H)
    prior_std = (0.3 * PAPER.A, 0.3 * PAPER.B, 0.3 * PAPER.mu)
    for k, (position, voltage) in enumerate(zip(positions, voltages)):
        stage.push(float(position), float(voltage))
        if k == 0:
            assert stage.start(tuple(1.01 * truth), prior_std, 1e-8)
        stage.advance(1e-8)
    state = fit(stage, 1e-8)
    deviations = np.array([state.A_std, state.B_std, state.mu_std])
    assert np.all(deviations > 0.0)
    assert np.all(deviations < 1e-7 * np.array(prior_std))
    errors = np.abs(np.array([state.A, state.B, state.mu]) - truth)
    assert np.all(errors <= 2.0 * deviations)


def test_noisy_data_errors_agree_with_the_predicted_deviations() -> None:
    """Over seeds the errors of A, B, mu divided by their deviations have about unit spread.

    The filter's covariance approximates the inverse Fisher information; if it is calibrated,
    the normalized errors of 12 seeds x 3 parameters are about N(0, 1): their root mean
    square within 0.6-1.5 (the 99 % range of a chi-square with 36 degrees of freedom is
    0.69-1.35 for the root mean square; the errors of one seed's parameters are correlated,
    hence the wider band), and at least 30 of 36 within two deviations.
    """
    noise = 1e-3
    normalized = []
    for seed in range(12):
        positions, voltages = record(800, noise, seed)
        start = (1.03 * PAPER.A, 0.97 * PAPER.B, 1.03 * PAPER.mu)
        state = fit(run_stage(positions, voltages, start, noise, started=100), noise)
        normalized += [(state.A - PAPER.A) / state.A_std, (state.B - PAPER.B) / state.B_std,
                       (state.mu - PAPER.mu) / state.mu_std]
        assert 0.7 < state.innovation_chi2 < 1.3
    z = np.array(normalized)
    assert 0.6 < math.sqrt(float(np.mean(z * z))) < 1.5
    assert np.count_nonzero(np.abs(z) <= 2.0) >= 30


def test_a_pass_catches_up_with_the_record_at_three_samples_a_sample() -> None:
    positions, voltages = record(400)
    stage = OutputErrorStage(H, catch_up=4)
    caught_up_at = None
    for k, (position, voltage) in enumerate(zip(positions, voltages)):
        stage.push(float(position), float(voltage))
        if k == 100:
            # At the exact values the first pass is linearized at its result: it converges.
            assert stage.start((PAPER.A, PAPER.B, PAPER.mu), (6.0, 1.5, 60.0), 1e-8)
            assert stage.backlog == 100
        state = stage.advance(1e-8)
        if k >= 100 and state is None:
            # Four samples at the start, then three more each sample than come in.
            assert stage.backlog == 96 - 3 * (k - 100)
        if state is not None and caught_up_at is None:
            caught_up_at = k
    # 96 samples behind, gaining 3 a sample: caught up 32 samples later.
    assert caught_up_at == 132 and stage.passes == 1
    assert state is not None and state.samples == 399
    assert state.t == pytest.approx(399 * H, rel=1e-12)
    # The same record through one pass directly gives the same numbers.
    direct = OutputErrorFilter(H, float(positions[0]), (PAPER.A, PAPER.B, PAPER.mu),
                               (PAPER.A, PAPER.B, PAPER.mu), (6.0, 1.5, 60.0), 1e-8)
    for position, voltage in zip(positions[1:], voltages[1:]):
        direct.step(float(voltage), float(position), 1e-8)
    assert direct.state() == state


def test_one_pass_is_the_batch_least_squares_solution() -> None:
    """Recursive least squares is the batch solution of the linearized problem with the prior."""
    positions, voltages = record(300, 1e-3, seed=3)
    nominal = (1.02 * PAPER.A, 0.99 * PAPER.B, 1.01 * PAPER.mu)
    prior_std = (6.0, 1.5, 60.0)
    one = OutputErrorFilter(H, float(positions[0]), nominal, nominal, prior_std, 1e-3)
    rows, residuals = [[1.0, 0.0, 0.0, 0.0]], [0.0]
    x, v = float(positions[0]), 0.0
    sensitivity = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    for position, voltage in zip(positions[1:], voltages[1:]):
        one.step(float(voltage), float(position), 1e-3)
        x, v, jx, jv = exact_step(x, v, float(voltage), *nominal, H)
        jacobian = np.array([jx, jv])
        sensitivity = jacobian[:, :2] @ sensitivity
        sensitivity[:, 1:] += jacobian[:, 2:]
        rows.append(list(sensitivity[0]))
        residuals.append(float(position) - x)
    design = np.array(rows) / 1e-3
    prior = np.diag([0.0, *(1.0 / np.square(prior_std))])
    information = design.T @ design + prior
    correction = np.linalg.solve(information, design.T @ np.array(residuals) / 1e-3)
    state = one.state()
    assert_allclose([state.A, state.B, state.mu], np.array(nominal) + correction[1:],
                    rtol=1e-9)
    covariance = np.linalg.inv(information)
    assert_allclose([state.A_std, state.B_std, state.mu_std],
                    np.sqrt(np.diag(covariance))[1:], rtol=1e-6)
    # The spread: the sandwich of the closed blocks' scores, at the fit of the sample the last
    # block closed at (the origin is the prior's row, not a block's; 299 samples make 11
    # blocks of 25, closed at sample 275, and the last 24 samples are in the open block).
    block = round(OutputErrorFilter.BLOCK_TIME / H)
    assert state.blocks == 299 // block == 11
    closed = 1 + state.blocks * block
    weighted = np.array(residuals[:closed]) / 1e-3
    information = design[:closed].T @ design[:closed] + prior
    covariance = np.linalg.inv(information)
    correction = covariance @ design[:closed].T @ weighted
    scores = np.zeros((4, 4))
    for j in range(state.blocks):
        part = slice(1 + j * block, 1 + (j + 1) * block)
        score = design[part].T @ (weighted[part] - design[part] @ correction)
        scores += np.outer(score, score)
    sandwich = covariance @ scores @ covariance
    assert_allclose([state.A_spread_std, state.B_spread_std, state.mu_spread_std],
                    np.sqrt(np.diag(sandwich))[1:], rtol=1e-6)


def test_the_spread_of_the_blocks_rejects_a_command_a_sample_late() -> None:
    """On the model the blocks spread as predicted; a late command pulls them apart.

    With the command a sample late the model's response is the motor's a sample early, a
    residual of about h theta' that follows the motion; the fit absorbs most of it into a
    biased A and B (about 2 % and 2.5 %; B 43 of its predicted deviations off) and leaves a
    mean squared innovation of about 3. The blocks' spread of A, B and mu is then 3.3-3.7
    times the prediction scaled by that, beyond the bound of the test (1.3 for 31 blocks),
    and the fit has no deviations to be judged by. On the model the spread is 0.6-0.9 of the
    prediction on each seed.
    """
    noise = 1e-3
    start = (1.03 * PAPER.A, 0.97 * PAPER.B, 1.03 * PAPER.mu)
    for seed in range(4):
        for late in (False, True):
            positions, voltages = record(800, noise, seed, late=late)
            state = fit(run_stage(positions, voltages, start, noise, started=100), noise)
            a_std, b_std = OutputErrorStage.deviations(state)
            inflation = math.sqrt(max(state.innovation_chi2, 1.0))
            ratio = state.B_spread_std / (inflation * state.B_std)
            if late:
                assert abs(state.B / PAPER.B - 1.0) > 10.0 * state.B_std / PAPER.B
                assert ratio > 2.0 and a_std == b_std == math.inf
            else:
                assert ratio < 1.2
                assert (a_std, b_std) == (inflation * state.A_std, inflation * state.B_std)


def test_the_stage_needs_a_measured_origin() -> None:
    stage = OutputErrorStage(H)
    assert not stage.start((1.0, 1.0, 0.0), (0.1, 0.1, 0.1), 1e-3)  # no origin yet
    stage.push(None, 0.0)
    assert not stage.start((1.0, 1.0, 0.0), (0.1, 0.1, 0.1), 1e-3)
    with pytest.raises(ValueError, match='catch_up'):
        OutputErrorStage(H, catch_up=1)


def run_estimator(positions: np.ndarray, voltages: np.ndarray, **settings: object
                  ) -> List[object]:
    estimator = AlgebraicEstimator(sample_time=H, **settings)
    return [estimator.update(k * H, float(p), float(v))
            for k, (p, v) in enumerate(zip(positions, voltages))]


def test_the_estimator_with_the_stage_reports_the_exact_parameters() -> None:
    positions, voltages = record(600)
    estimates = run_estimator(positions, voltages, output_error=True)
    last = estimates[-1]
    assert last.ready
    assert_allclose([last.A, last.B, last.mu], [PAPER.A, PAPER.B, PAPER.mu], rtol=1e-6)


def test_the_stage_is_ready_earlier_than_the_windows_on_noisy_data_and_right() -> None:
    """Through reversals and stops the stage's fit keeps what the windows lose at each one.

    The record stops, sticks at rest and reverses every 0.5 s. With the
    stage's readiness (1 % at two deviations) the errors are within 1 % on each seed.
    """
    for seed in range(3):
        positions, voltages = record(1500, 1e-3, seed)
        with_stage = run_estimator(positions, voltages, output_error=True)
        without = run_estimator(positions, voltages, output_error=False)
        ready = next(e for e in with_stage if e.ready)
        ready_without = next((e for e in without if e.ready), None)
        assert ready_without is None or ready.t < ready_without.t
        assert abs(ready.A / PAPER.A - 1.0) < 0.01 and abs(ready.B / PAPER.B - 1.0) < 0.01


def test_before_ready_the_estimate_reports_the_stage_fit_where_it_is_more_precise() -> None:
    """Before ready the estimate is the most precise one there is, the stage's or the windows'.

    The windows' running solution is the same with and without the stage until the first
    ready estimate; where the stage's converged fit has the smaller relative variance of A
    and B it is reported instead, without the readiness, and with deviations that cover its
    error where the windows' cover theirs: the windows' plus a third of the difference
    (``_covering_fit_deviations``), unknown with the windows'. With 1e-2 rad of noise the
    stage's first fit comes 0.9 s before it is ready.
    """
    for seed in range(2):
        positions, voltages = record(1500, 1e-2, seed)
        with_stage = run_estimator(positions, voltages, output_error=True)
        without = run_estimator(positions, voltages, output_error=False)
        unready = [(e, w) for e, w in zip(with_stage, without) if not (e.ready or w.ready)]
        fits = [(e, w) for e, w in unready if 'output-error fit' in e.status]
        assert fits
        for e, w in fits:
            for fit, windows, fit_std, windows_std in ((e.A, w.A, e.A_std, w.A_std),
                                                       (e.B, w.B, e.B_std, w.B_std)):
                if windows_std >= UNKNOWN_STD:
                    assert fit_std == UNKNOWN_STD
                else:
                    assert fit_std >= (windows_std + abs(fit - windows) / 3.0) * (1 - 1e-12)
        for e, w in unready:
            if 'output-error fit' not in e.status:
                assert (e.A, e.B, e.mu, e.A_std, e.B_std) == (w.A, w.B, w.mu, w.A_std, w.B_std)


def test_the_stage_is_on_by_default_and_not_used_with_an_offset_or_scaled_misfit() -> None:
    assert AlgebraicEstimator(sample_time=H).settings.uses_output_error
    assert not AlgebraicEstimator(sample_time=H, output_error=False).settings.uses_output_error
    for settings in ({'friction_offset': True}, {'misfit_policy': 'scale'}):
        estimator = AlgebraicEstimator(sample_time=H, output_error=True, **settings)
        assert not estimator.settings.uses_output_error
    with pytest.raises(ValueError, match='output_error must be a bool'):
        AlgebraicEstimator(sample_time=H, output_error=1)
