"""Tests of the pure estimator core against exact, noise-free data and known statistics."""

import math
from typing import Callable, List, Tuple

from algebraic_estimator import (
    AlgebraicEstimator,
    design_filters,
    EstimatorSettings,
    NumericalDifferentiator,
    ParameterIdentifier,
    UNKNOWN_STD,
)
from algebraic_estimator.hybrid import hybrid_step
from algebraic_estimator.numerical import backward_difference_weights
from algebraic_estimator.states import model_free_states
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters
import numpy as np
from numpy.testing import assert_allclose
import pytest

H = 1e-3
PAPER = MotorParameters()
OTHER = MotorParameters(A=12.0, B=3.0, mu=4.0)
FAST = MotorParameters(A=250.0, B=40.0, mu=80.0)


def exciting(t: float) -> float:
    """Return the open-loop input of docs/background.md: 5 + 2 sin(20 t) V."""
    return 5.0 + 2.0 * math.sin(20.0 * t)


def rails(t: float) -> float:
    """Return a rail-to-rail square wave keeping the motor turning one way (kinks in theta'')."""
    return 10.0 if int(t / 0.003) % 2 == 0 else -3.0


def simulate(params: MotorParameters, law: Callable[[float], float], samples: int,
             noise: float = 0.0, seed: int = 0,
             counts: int = 0) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return times, measured positions, applied voltages and true velocities.

    The applied voltage of a sample is the one held over the interval ending at it (0 for the
    first).
    """
    motor = DCMotor(params)
    encoder = Encoder(EncoderParameters(counts_per_revolution=counts, noise_std=noise,
                                        seed=seed))
    times, pos, volt, vel = [0.0], [encoder.measure(0.0)], [0.0], [0.0]
    for k in range(1, samples + 1):
        applied = motor.step(law((k - 1) * H), H)
        times.append(k * H)
        pos.append(encoder.measure(motor.position))
        volt.append(applied)
        vel.append(motor.velocity)
    return np.array(times), np.array(pos), np.array(volt), np.array(vel)


def run_estimator(estimator: AlgebraicEstimator, data: Tuple[np.ndarray, ...]) -> List:
    times, pos, volt, _ = data
    return [estimator.update(float(t), float(p), float(v)) for t, p, v in zip(times, pos, volt)]


# -- the identity, proved on exact data -------------------------------------------------

def iterated(values: np.ndarray, dt: float, times: int = 1) -> np.ndarray:
    for _ in range(times):
        values = np.concatenate(([0.0], np.cumsum((values[1:] + values[:-1]) / 2.0 * dt)))
    return values


def test_paper_eq_23_has_a_sign_error_and_row_2_holds() -> None:
    """Eqs. (19), (20) and (23) on exact data: q1 needs +t^3 theta, not the printed -t^3."""
    dt = 1e-5
    t = np.arange(20001) * dt
    motor = DCMotor(PAPER)
    theta = np.zeros_like(t)
    volt = 5.0 + 2.0 * np.sin(20.0 * t)
    for k in range(t.size - 1):
        motor.step(volt[k], dt)
        theta[k + 1] = motor.position
    p11 = (-iterated(t ** 3 * theta, dt) + 6 * iterated(t ** 2 * theta, dt, 2)
           - 6 * iterated(t * theta, dt, 3))
    p12 = iterated(t ** 3 * volt, dt, 2) - 3 * iterated(t ** 2 * volt, dt, 3)
    tail = -9 * iterated(t ** 2 * theta, dt) + 18 * iterated(t * theta, dt, 2) \
        - 6 * iterated(theta, dt, 3)
    lhs = p11[-1] * PAPER.B + p12[-1] * PAPER.A
    printed = -t[-1] ** 3 * theta[-1] + tail[-1]
    corrected = t[-1] ** 3 * theta[-1] + tail[-1]
    assert abs(lhs - corrected) < 1e-4 * abs(lhs)
    assert abs(lhs - printed) > 10.0 * abs(lhs)
    # Row 2 is the integral of row 1 (eqs. 24, 25, 28): it holds as printed.
    q2 = (iterated(t ** 3 * theta, dt) - 9 * iterated(t ** 2 * theta, dt, 2)
          + 18 * iterated(t * theta, dt, 3) - 6 * iterated(theta, dt, 4))
    lhs2 = iterated(p11, dt)[-1] * PAPER.B + iterated(p12, dt)[-1] * PAPER.A
    assert abs(lhs2 - q2[-1]) < 1e-4 * abs(q2[-1])


@pytest.mark.parametrize('params', [PAPER, OTHER, FAST], ids=['paper', 'slow', 'fast'])
@pytest.mark.parametrize('law', [exciting, rails], ids=['sine', 'rails'])
def test_identifier_recovers_a_b_and_friction_exactly(params: MotorParameters,
                                                      law: Callable[[float], float]) -> None:
    times, pos, volt, _ = simulate(params, law, 300)
    ident = ParameterIdentifier(H)
    ident.restart(float(pos[0]))
    b_guess = 1.0
    for k in range(1, times.size):
        ident.add(float(pos[k]), float(volt[k]))
        if k in (20, 100, 300):
            sol = ident.solve(b_guess, iterations=3)
            assert sol is not None
            b_guess = sol.B
            # The quadrature keeps kinks of relative size (B h)^2 in theta'''' (1.6e-3 for
            # the fast motor): a window of 20 samples is exact to about that times 0.2.
            assert_allclose([sol.A, sol.B, sol.gamma], [params.A, params.B, params.mu],
                            rtol=1e-3)
    assert_allclose([sol.A, sol.B], [params.A, params.B], rtol=1e-6)


def test_identifier_state_does_not_grow() -> None:
    """Constant cost per sample: the identifier keeps fixed-size moments and buffers."""
    ident = ParameterIdentifier(H)
    ident.restart(0.0)
    sizes = None
    for k in range(3000):
        ident.add(0.001 * k * k * H, 1.0 + math.sin(k * H))
        if k == 100:
            sizes = {key: np.size(val) if not hasattr(val, '__len__') else len(val)
                     for key, val in vars(ident).items()
                     if key.startswith(('_m_', '_c', '_theta_buf'))}
    final = {key: np.size(val) if not hasattr(val, '__len__') else len(val)
             for key, val in vars(ident).items() if key.startswith(('_m_', '_c', '_theta_buf'))}
    assert sizes == final


def test_constant_voltage_does_not_identify_a() -> None:
    """With V constant the A column of every row vanishes (docs/background.md section 5)."""
    est = AlgebraicEstimator(sample_time=H)
    results = run_estimator(est, simulate(PAPER, lambda t: 6.0, 1000))
    assert not any(e.ready for e in results)


# -- the state estimates --------------------------------------------------------------

@pytest.mark.parametrize('params', [PAPER, OTHER], ids=['paper', 'slow'])
def test_window_filters_are_exact_for_the_model(params: MotorParameters) -> None:
    times, pos, volt, vel = simulate(params, rails, 80)
    n = 40
    filters = design_filters(params.A, params.B, H, n)
    theta = pos[-(n + 1):]
    rel = theta - theta[-1]
    window_v = volt[-n:]
    velocity = filters.velocity[0] @ rel + filters.velocity[1] @ window_v
    acceleration = filters.acceleration[0] @ rel + filters.acceleration[1] @ window_v
    gamma = filters.gamma[0] @ rel + filters.gamma[1] @ window_v
    true_acc = params.A * volt[-1] - params.B * vel[-1] - params.mu
    assert_allclose([velocity, acceleration, gamma], [vel[-1], true_acc, params.mu],
                    rtol=1e-8, atol=1e-8)


def test_model_free_states_do_not_need_a_or_b() -> None:
    times, pos, volt, vel = simulate(PAPER, rails, 30)
    velocity, _, gain = model_free_states(pos[-21:], volt[-20:], H)
    assert 0.0 < gain < 1e4
    # Exact for any A; what B does beyond Omega3 is of order (B tau)^2 / 12 = 7e-3 over the
    # 20 ms window, and the fit leaves a tenth of it.
    assert abs(velocity - vel[-1]) < 2e-3 * abs(vel[-1])


def plain_model_free_states(theta: np.ndarray, volt: np.ndarray,
                            h: float) -> Tuple[float, float, float]:
    """model_free_states' fit written out: the basis column by column and numpy's pinv."""
    n = volt.size
    om1 = np.concatenate(([0.0], np.cumsum(volt) * h))
    om2, om3 = np.zeros(n + 1), np.zeros(n + 1)
    for k in range(1, n + 1):
        om2[k] = om2[k - 1] + om1[k - 1] * h + volt[k - 1] * h * h / 2.0
        om3[k] = (om3[k - 1] + om2[k - 1] * h + om1[k - 1] * h * h / 2.0
                  + volt[k - 1] * h ** 3 / 6.0)
    tau = np.arange(n + 1) * h
    span = n * h
    basis = np.column_stack((np.ones(n + 1), tau / span, (tau / span) ** 2, (tau / span) ** 3,
                             om2, om3))
    scale = np.maximum(np.abs(basis).max(axis=0), 1e-300)
    inverse = np.linalg.pinv(basis / scale, 1e-9) / scale[:, None]
    vel_row = np.array([0.0, 1.0 / span, 2.0 / span, 3.0 / span, om1[-1], om2[-1]])
    acc_row = np.array([0.0, 0.0, 2.0 / span ** 2, 6.0 / span ** 2, volt[-1], om1[-1]])
    rel = theta - theta[-1]
    return (float(vel_row @ inverse @ rel), float(acc_row @ (inverse @ rel)),
            float(np.linalg.norm(vel_row @ inverse)))


@pytest.mark.parametrize('voltage', ['varying', 'constant', 'zero'])
@pytest.mark.parametrize('n', [6, 20, 40])
def test_model_free_states_are_the_plain_fit(n: int, voltage: str) -> None:
    # The same operations in plain floats and cached columns: the same estimates, to the
    # rounding of a product's order (1e-12 relative). A constant voltage makes Omega2 and
    # Omega3 multiples of tau^2 and tau^3, so the pseudo-inverse's cut-off decides the rank.
    rng = np.random.default_rng(n)
    theta = np.cumsum(rng.normal(size=n + 1)) * 1e-2 + 3.0
    volt = {'varying': rng.normal(size=n) * 5.0, 'constant': np.full(n, 2.5),
            'zero': np.zeros(n)}[voltage]
    assert_allclose(model_free_states(theta, volt, H), plain_model_free_states(theta, volt, H),
                    rtol=1e-12, atol=0.0)


@pytest.mark.parametrize('derivative', [1, 2])
def test_backward_differences_are_exact_for_quintics(derivative: int) -> None:
    weights = backward_difference_weights(derivative, 5)
    offsets = -np.arange(weights.size) * H
    coeffs = np.array([0.3, -2.0, 5.0, 1.5, -4.0, 2.5])
    poly = np.polynomial.polynomial
    values = poly.polyval(offsets, coeffs)
    expected = poly.polyval(0.0, poly.polyder(coeffs, derivative))
    assert_allclose(weights @ values / H ** derivative, expected, rtol=1e-6)


def test_numerical_differentiator_velocity() -> None:
    diff = NumericalDifferentiator(H)
    for k in range(10):
        diff.push(2.0 * k * H + 3.0 * (k * H) ** 2)
    velocity, acceleration = diff.estimate()
    assert_allclose([velocity, acceleration], [2.0 + 6.0 * 9 * H, 6.0], rtol=1e-6)


# -- the estimator as a whole ---------------------------------------------------------

@pytest.mark.parametrize('params', [PAPER, OTHER, FAST], ids=['paper', 'slow', 'fast'])
def test_noise_free_open_loop_identifies_and_tracks_velocity(params: MotorParameters) -> None:
    data = simulate(params, exciting, 400)
    results = run_estimator(AlgebraicEstimator(sample_time=H), data)
    at_20ms = results[20]
    assert_allclose([at_20ms.A, at_20ms.B], [params.A, params.B], rtol=0.01)
    ready = [e for e in results if e.ready]
    assert ready, 'never ready on exact, exciting data'
    final = results[-1]
    assert_allclose([final.A, final.B, final.mu], [params.A, params.B, params.mu], rtol=1e-4)
    vel_err = np.array([e.velocity for e in ready]) - data[3][-len(ready):]
    assert math.sqrt(np.mean(vel_err ** 2)) < 1e-4


@pytest.mark.parametrize('seed', range(4))
def test_never_ready_while_more_than_2_percent_off(seed: int) -> None:
    data = simulate(PAPER, exciting, 600, noise=1e-3, seed=seed)
    results = run_estimator(AlgebraicEstimator(sample_time=H), data)
    ready = [e for e in results if e.ready]
    assert ready, 'never ready in 0.6 s at the paper noise'
    for e in ready:
        assert abs(e.A / PAPER.A - 1.0) < 0.02 and abs(e.B / PAPER.B - 1.0) < 0.02
    # Once ready, the published values stay within 1 %.
    for e in ready:
        assert abs(e.A / PAPER.A - 1.0) < 0.01 and abs(e.B / PAPER.B - 1.0) < 0.01


def test_reversal_closes_the_window_and_stays_right() -> None:
    def law(t: float) -> float:
        return 8.0 + 3.0 * math.sin(30 * t) if t < 0.3 else -8.0 - 3.0 * math.sin(30 * t)

    data = simulate(PAPER, law, 700)
    est = AlgebraicEstimator(sample_time=H)
    results = run_estimator(est, data)
    assert est.counters['windows'] >= 1
    assert all(e.ready for e in results[100:])
    assert_allclose([results[-1].A, results[-1].B], [PAPER.A, PAPER.B], rtol=1e-3)


def move_then_stop(t: float) -> float:
    """Return the exciting input for 0.4 s, then 0 V: the motor stops and stays stuck."""
    return exciting(t) if t < 0.4 else 0.0


@pytest.mark.parametrize('noise', [0.0, 1e-3], ids=['exact', 'paper-noise'])
def test_position_is_the_sample_in_motion_and_the_mean_at_rest(noise: float) -> None:
    data = simulate(PAPER, move_then_stop, 1500, noise=noise, seed=5)
    times, measured, _, velocity = data
    truth = simulate(PAPER, move_then_stop, 1500)[1]
    results = run_estimator(AlgebraicEstimator(sample_time=H), data)
    assert results[450].ready
    at_rest = np.array([e.velocity == 0.0 for e in results])
    # In motion (and before identification) the position is the sample, with the noise
    # (unknown for the first samples, until the noise monitor has its first figure).
    for k in np.flatnonzero(~at_rest):
        assert results[k].position == measured[k]
        if results[k].position_std != UNKNOWN_STD:
            assert results[k].position_std == results[k].noise_std
        else:
            assert k < 50
    # The motor stops about 60 ms after the voltage drops and is stuck from then on.
    rest = np.flatnonzero(at_rest & (times > 0.6))
    assert rest.size > 800 and np.all(velocity[rest] == 0.0)
    window = 50  # samples: state_window 0.05 s
    final = results[-1]
    assert final.velocity_std == 0.0
    assert final.position_std == pytest.approx(final.noise_std / math.sqrt(window), rel=1e-12)
    assert final.position == pytest.approx(np.mean(measured[-window:]), rel=1e-15)
    errors = np.array([results[k].position for k in rest]) - truth[rest]
    if noise == 0.0:
        # Exact data: the mean of the samples of a stuck motor is its position.
        assert np.max(np.abs(errors)) < 1e-14
    else:
        # The error of a mean of 50 samples is noise / sqrt(50) = 1.4e-4 rad; the run has
        # about 18 independent windows, so its RMS lies within a factor 2 of that.
        rms = math.sqrt(np.mean(errors ** 2))
        assert 0.5 * noise / math.sqrt(window) < rms < 2.0 * noise / math.sqrt(window)


@pytest.mark.parametrize(('noise', 'counts'), [(0.0, 2000), (1e-3, 0), (0.0, 0)],
                         ids=['encoder', 'paper-noise', 'exact'])
def test_the_noise_behind_an_encoder_does_not_vanish_at_rest(noise: float, counts: int) -> None:
    """At rest behind an encoder the counts stand still and the fourth differences are 0.

    Their median then says no noise at all, and the deviations predicted from it made a
    window of creeping counts look exact (a closed loop latched A 2.8 % off with a
    predicted 3e-7). The positions lie on the lattice of counts, and its q / sqrt(12) is the
    least noise there is. Gaussian noise or continuous exact data are on no lattice.
    """
    data = simulate(PAPER, move_then_stop, 1500, noise=noise, seed=3, counts=counts)
    estimator = AlgebraicEstimator(sample_time=H)
    results = run_estimator(estimator, data)
    assert results[-1].velocity == 0.0  # at rest for the last 0.8 s
    if counts:
        count = 2.0 * math.pi / (counts * EncoderParameters().gear_ratio)
        assert estimator.noise_std() == pytest.approx(count / math.sqrt(12.0), rel=1e-9)
    elif noise:
        assert estimator.noise_std() == pytest.approx(noise, rel=0.15)
    else:
        assert estimator.noise_std() == estimator.settings.noise_floor


def stop_then_start(level: float) -> Callable[[float], float]:
    """Return the exciting input for 0.4 s, 0 V to 0.9 s (the motor sticks), then ``level``."""
    def law(t: float) -> float:
        return exciting(t) if t < 0.4 else (0.0 if t < 0.9 else level)
    return law


def test_a_start_from_rest_is_the_models_response_from_zero_velocity() -> None:
    # A V = 1.2 mu: the motor breaks away at 0.9 s with a net 0.2 mu of drive.
    law = stop_then_start(1.2 * PAPER.mu / PAPER.A)
    data = simulate(PAPER, law, 1100)
    times, _, _, velocity = data
    results = run_estimator(AlgebraicEstimator(sample_time=H), data)
    start = int(np.flatnonzero((times > 0.9) & (velocity != 0.0))[0])
    assert np.all(velocity[start - 100:start] == 0.0)
    estimated = np.array([e.velocity for e in results])
    # The first state_window samples of the motion, where the window filters would straddle
    # the stop and the start: the model from rest, with the identified A, B, mu (exact to
    # about 1e-8 relative here, hence 1e-7 rad/s of drift over the 50 ms).
    assert_allclose(estimated[start:start + 50], velocity[start:start + 50], rtol=0, atol=1e-6)
    # Then the window filters, wholly in the motion: exact.
    assert_allclose(estimated[start + 50:], velocity[start + 50:], rtol=0, atol=1e-7)
    # And the start, a step from rest with static friction, identifies nothing new: the
    # window's origin is after the start (else A' = (A V - mu) / V, no friction, fits too).
    assert all(e.ready and abs(e.A / PAPER.A - 1.0) < 1e-6 for e in results[450:])


@pytest.mark.parametrize(('amplitude', 'turns_at_rest'), [(3.0, 0), (1.0, 3)],
                         ids=['3V-stops-after-the-turn', '1V-turns-at-rest'])
def test_exact_data_through_rests_where_the_voltage_changes_sign(amplitude: float,
                                                                 turns_at_rest: int) -> None:
    """V = a sin(pi t) on the paper's motor: it stops, rests, and breaks away the other way.

    With 3 V the motor stops 4 ms after the voltage turned, with 1 V it stops before and the
    voltage changes sign during the rest. Each stop and start would put the window filters'
    window across a change of the friction (mu sign(theta') in motion, the drive at rest);
    the hybrid model carries the velocity there instead. On exact data the identification
    is exact to about 1e-9 relative, and the model's drift over one filter window, (mu + A
    |V|) 1e-9 x 50 ms, is far below the 1e-6 rad/s asserted at every sample after it.
    """
    data = simulate(PAPER, lambda t: amplitude * math.sin(math.pi * t), 4000)
    _, _, volt, velocity = data
    results = run_estimator(AlgebraicEstimator(sample_time=H), data)
    ready = int(np.flatnonzero([e.ready for e in results])[0])
    resting = velocity == 0.0
    stops = np.flatnonzero(resting[1:] & ~resting[:-1]) + 1
    assert np.count_nonzero(stops > ready) >= 3
    # Samples at rest whose held voltage has the other sign than the one before.
    turns = resting[1:] & (volt[1:] * volt[:-1] < 0.0)
    assert np.count_nonzero(turns[ready:]) >= turns_at_rest
    estimated = np.array([e.velocity for e in results])
    assert_allclose(estimated[ready:], velocity[ready:], rtol=0.0, atol=1e-6)
    assert all(e.ready for e in results[ready:])


def test_a_slow_start_under_noise_has_the_sign_of_the_motion() -> None:
    # A V = 1.05 mu: the motor crawls away at 1.7 rad/s^2; the filters' noise is 0.03 rad/s.
    law = stop_then_start(1.05 * PAPER.mu / PAPER.A)
    data = simulate(PAPER, law, 1100, noise=1e-3, seed=2)
    times, _, _, velocity = data
    results = run_estimator(AlgebraicEstimator(sample_time=H), data)
    start = int(np.flatnonzero((times > 0.9) & (velocity != 0.0))[0])
    launch = results[start:start + 50]
    assert all(e.velocity > 0.0 for e in launch)
    errors = np.array([e.velocity for e in launch]) - velocity[start:start + 50]
    # Off by the identified mu's error times the time since the start (mu within 0.1 % here:
    # 0.035 rad/s^2 over 50 ms), far below the 0.03 rad/s noise of the filters.
    assert np.max(np.abs(errors)) < 5e-3
    assert all(e.velocity_std < 0.01 for e in launch)


@pytest.mark.parametrize(('velocity', 'voltage'), [
    (0.0, 0.8), (0.5, 0.7), (0.5, 0.2), (-0.3, -0.2), (0.02, 0.0), (-0.02, 0.3)],
    ids=['start', 'accelerate', 'coast', 'coast-backwards', 'stop', 'stop-backwards'])
def test_one_step_from_rest_matches_the_simulator(velocity: float, voltage: float) -> None:
    """The estimator's exact interval of the model is the simulator's, bit for bit, sticking too.

    Both step with ``dc_motor_common.hybrid_motion.held_step``: the estimator's model of the
    plant is the plant the simulator runs.
    """
    motor = DCMotor(PAPER, position=0.0, velocity=velocity)
    motor.step(voltage, H)
    end, step = hybrid_step(velocity, PAPER.A * voltage, PAPER.mu, PAPER.B, H)
    assert (end, step) == (motor.velocity, motor.position)


def test_bad_samples_are_rejected_and_counted() -> None:
    est = AlgebraicEstimator(sample_time=H)
    est.update(0.0, 0.0, 0.0)
    good = est.update(H, 1e-5, 5.0)
    assert good.accepted
    # A position missing two samples later cannot be bridged (there is a gap before it).
    for bad in ((3 * H, math.nan, 5.0), (2 * H, 0.0, math.inf), (math.nan, 0.0, 0.0)):
        rejected = est.update(*bad)
        assert not rejected.accepted and rejected.velocity == good.velocity
    assert est.counters['rejected_non_finite'] == 3
    assert not est.update(H, 1e-5, 5.0).accepted
    assert est.counters['rejected_duplicate'] == 1
    est.update(2 * H, 2e-5, 5.0)
    assert not est.update(1.5 * H, 2e-5, 5.0).accepted
    assert est.counters['rejected_out_of_order'] == 1
    assert 'not after' in est.last_rejection


def test_a_missing_position_is_bridged_and_the_velocity_goes_on() -> None:
    times, pos, volt, vel = simulate(PAPER, exciting, 400)
    est = AlgebraicEstimator(sample_time=H)
    results = []
    for k in range(times.size):
        position = math.nan if k == 300 else float(pos[k])
        results.append(est.update(float(times[k]), position, float(volt[k])))
    assert est.counters['bridged'] == 1 and est.counters['gaps'] == 0
    assert all(e.accepted and e.ready for e in results[300:])
    # The prediction over one sample is exact to the curvature it ignores (h^2 jerk / 6).
    errors = [abs(e.velocity - v) for e, v in zip(results[300:], vel[300:])]
    assert max(errors) < 1e-3 * max(abs(vel[300:]))


def test_time_going_back_restarts_identification() -> None:
    data = simulate(PAPER, exciting, 200)
    est = AlgebraicEstimator(sample_time=H)
    results = run_estimator(est, data)
    assert results[-1].ready
    restarted = est.update(0.0, 0.0, 0.0)
    assert not restarted.ready
    assert est.counters['time_reversals'] == 1


def test_reset_and_keyword_construction() -> None:
    est = AlgebraicEstimator(sample_time=H, A0=2.0, B0=3.0)
    run_estimator(est, simulate(PAPER, exciting, 200))
    est.reset()
    first = est.update(0.0, 0.0, 0.0)
    assert (first.A, first.B, first.ready) == (2.0, 3.0, False)


def test_every_published_number_is_finite_under_garbage() -> None:
    rng = np.random.default_rng(3)
    est = AlgebraicEstimator(sample_time=H)
    for k in range(400):
        sample = (k * H, float(rng.normal(0.0, 1e3)), float(rng.uniform(-1e6, 1e6)))
        e = est.update(*sample)
        assert all(math.isfinite(v) for v in (e.A, e.B, e.mu, e.velocity, e.acceleration,
                                              e.A_std, e.B_std, e.velocity_std, e.noise_std))


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('sample_time', -1e-3, 'sample_time must be >= 0'),
    ('A0', 0.0, 'A0 must be non-zero'),
    ('state_method', 'spline', 'state_method must be one of'),
    ('ready_rel_std', -1.0, 'ready_rel_std must be > 0'),
    ('sign_window', 0, 'sign_window must be an integer >= 1'),
    ('B0', math.nan, 'B0 must be finite'),
], ids=['sample_time', 'A0', 'method', 'ready', 'sign', 'B0'])
def test_settings_are_validated(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        EstimatorSettings(**{field: value})


def test_numerical_method_is_much_noisier() -> None:
    data = simulate(PAPER, exciting, 500, noise=1e-3, seed=1)
    algebraic = run_estimator(AlgebraicEstimator(sample_time=H), data)
    numerical = run_estimator(AlgebraicEstimator(sample_time=H, state_method='numerical'),
                              data)
    true_v = data[3][300:]
    err_a = np.sqrt(np.mean((np.array([e.velocity for e in algebraic[300:]]) - true_v) ** 2))
    err_n = np.sqrt(np.mean((np.array([e.velocity for e in numerical[300:]]) - true_v) ** 2))
    assert err_a * 10.0 < err_n


@pytest.mark.parametrize('lost', [0.01, 0.1], ids=['1%', '10%'])
def test_lost_samples_restart_the_windows_and_never_give_garbage(lost: float) -> None:
    """Samples lost at random (a depth-1 subscription under load): each run of them is a gap.

    The windows restart after it, the sensor noise estimate goes on, and every estimate stays
    within six of its predicted deviations of the truth (the worst is about 4 of them): the
    gapped samples are never integrated as if consecutive. With 1 % lost the estimator is
    ready with A within 2 %.
    """
    times, pos, volt, vel = simulate(PAPER, exciting, 2000, noise=1e-3, seed=1)
    keep = np.random.default_rng(2).random(times.size) > lost
    keep[0] = True
    est = AlgebraicEstimator(sample_time=H)
    results = run_estimator(est, (times[keep], pos[keep], volt[keep], vel[keep]))
    runs = int(np.count_nonzero(np.diff(keep.astype(int)) == -1))
    assert est.counters['gaps'] == runs > 0
    for estimate, velocity in zip(results, vel[keep]):
        assert abs(estimate.velocity - velocity) <= 6.0 * estimate.velocity_std, estimate.t
        assert abs(estimate.A - PAPER.A) <= 6.0 * estimate.A_std, estimate.t
    if lost == 0.01:
        assert results[-1].ready
        assert results[-1].A == pytest.approx(PAPER.A, rel=0.02)
