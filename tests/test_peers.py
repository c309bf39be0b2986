"""The estimator's peers (scripts/peers.py) are exact where their discretization says so.

Each identification peer recovers A and B of the paper's motor from exact open-loop data to
the tolerance its own discretization predicts (derived in each test), which shows that the
benchmark compares the algebraic estimator with careful implementations, not strawmen.
"""

import importlib
import math
from pathlib import Path
import sys
from typing import Callable, Tuple

from algebraic_estimator.numerical import NumericalDifferentiator
from dc_motor_sim import DCMotor, MotorParameters
import numpy as np
from numpy.testing import assert_allclose
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
peers = importlib.import_module('peers')
peer_kalman = importlib.import_module('peer_kalman')

PAPER = MotorParameters()
H = 1e-3
#: Angular frequency of the open-loop input 5 + 2 sin(20 t) V, rad/s.
OMEGA = 20.0


def paper_input(t: float) -> float:
    return 5.0 + 2.0 * math.sin(OMEGA * t)


def stepped_input(t: float) -> float:
    """Return the paper input plus a 4 V square wave of 10 Hz: jumps of the held voltage."""
    return paper_input(t) + 2.0 * math.copysign(1.0, math.sin(2.0 * math.pi * 10.0 * t))


def exact_run(duration: float, h: float = H, law: Callable[[float], float] = paper_input,
              params: MotorParameters = PAPER) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return exact samples (position rad, held voltage V, velocity rad/s) from rest."""
    motor = DCMotor(params)
    n = int(round(duration / h))
    position, voltage, velocity = np.zeros(n + 1), np.zeros(n + 1), np.zeros(n + 1)
    for k in range(1, n + 1):
        voltage[k] = motor.step(law((k - 1) * h), h)
        position[k], velocity[k] = motor.position, motor.velocity
    return position, voltage, velocity


def relative(track: object, k: int = -1) -> Tuple[float, float, float]:
    return (abs(track.A[k] / PAPER.A - 1.0), abs(track.B[k] / PAPER.B - 1.0),  # type: ignore
            abs(track.mu[k] / PAPER.mu - 1.0))  # type: ignore


# -- differentiators ---------------------------------------------------------------------


def test_backward_differences_are_the_estimators_numerical_mode() -> None:
    rng = np.random.default_rng(3)
    position = np.cumsum(rng.normal(size=60)) * 1e-2
    velocity, acceleration = peers.backward_differences(position, H)
    reference = NumericalDifferentiator(H)
    for k, theta in enumerate(position):
        reference.push(float(theta))
        expected = reference.estimate()
        if expected is None:
            assert math.isnan(acceleration[k])
            continue
        assert_allclose([velocity[k], acceleration[k]], expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize('order', [2, 3, 4, 5], ids=lambda o: f'degree{o}')
def test_savitzky_golay_is_exact_for_polynomials_of_its_degree(order: int) -> None:
    t = np.arange(200) * H
    coeffs = np.array([0.3, -2.0, 5.0, 40.0, -70.0, 90.0])[:order + 1]
    poly = np.polynomial.Polynomial(coeffs)
    velocity, acceleration = peers.savitzky_golay(poly(t), H, 51, order)
    assert np.all(np.isnan(velocity[:50]))
    assert_allclose(velocity[50:], poly.deriv(1)(t[50:]), rtol=1e-7, atol=1e-7)
    assert_allclose(acceleration[50:], poly.deriv(2)(t[50:]), rtol=1e-6, atol=1e-5)


# -- the alignment of the held voltage with the differences ------------------------------


def test_peano_weights_are_exact_for_a_staircase_second_derivative() -> None:
    """With f'' equal to the held voltage, D2 f is c . V and D1 f - int K f' is e . V.

    h = 1: the weights are dimensionless. f is built exactly (piecewise quadratic), and
    int K f' by Simpson's rule per interval, exact for the piecewise quadratic integrand.
    """
    second, first = peers.peano_voltage_weights()
    assert_allclose(second.sum(), 1.0, atol=1e-12)
    assert_allclose(first.sum(), 0.0, atol=1e-12)
    rng = np.random.default_rng(0)
    n = 7
    held = rng.normal(size=n)  # held[i] over (i - 1, i]; held[0] unused
    f = np.zeros(n)
    df = np.zeros(n)
    for k in range(1, n):
        f[k] = f[k - 1] + df[k - 1] + held[k] / 2.0
        df[k] = df[k - 1] + held[k]
    w1 = peers.backward_difference_weights(1, 5)
    w2 = peers.backward_difference_weights(2, 5)
    j = n - 1
    d2 = sum(w2[m] * f[j - m] for m in range(7))
    d1 = sum(w1[m] * f[j - m] for m in range(6))
    voltages = np.array([held[j - i] for i in range(6)])
    assert_allclose(d2, second @ voltages, rtol=1e-12, atol=1e-12)

    def kernel(u: float) -> float:
        return float(sum(w2[m] * max(u - m, 0.0) for m in range(7)))

    weighted_velocity = 0.0
    for i in range(6):  # interval i: u = j - s in [i, i + 1], s in [j - i - 1, j - i]
        k = j - i
        pts = [(0.0, df[k - 1]), (0.5, df[k - 1] + held[k] / 2.0), (1.0, df[k])]
        values = [kernel(i + 1.0 - x) * v for x, v in pts]
        weighted_velocity += (values[0] + 4.0 * values[1] + values[2]) / 6.0
    assert_allclose(d1 - weighted_velocity, first @ voltages, rtol=1e-12, atol=1e-12)


# -- identification peers on exact data --------------------------------------------------


def test_numerical_least_squares_recovers_the_paper_motor_exactly() -> None:
    """Tolerance 1e-6, from the discretization.

    With the Peano-aligned voltage every row is exact but for (i) the truncation of the
    differences on the smooth part of the motion, O((B h)^5) ~ 1e-9 relative, (ii) the
    neglected B int J theta', fourth order in h, and (iii) rounding, which D2 amplifies by
    ||w2|| / h^2 = 4.8e7: 2e-16 * 20 rad * 4.8e7 ~ 2e-7 rad/s^2 against theta'' ~ 300,
    7e-10. Pairing D2 theta_j with V_j instead would be off by about half a sample,
    A V' h / 2 / theta'' ~ 4e-3.
    """
    position, voltage, _ = exact_run(1.0)
    track = peers.numerical_least_squares(position, voltage, H)
    assert max(relative(track)) < 1e-6
    # First estimate: 3 rows of 7 samples each, entered 10 samples late (direction).
    first = int(np.nonzero(np.isfinite(track.A))[0][0])
    assert first <= 6 + 10 + 10


def test_numerical_least_squares_needs_the_first_difference_correction_at_jumps() -> None:
    """A held voltage with 4 V jumps: with the B Ve term the error is third order in h.

    At a jump theta'' jumps by A dV. D1 theta then differs from the kernel-weighted velocity
    by A Ve (first order in h per row); the B Ve term in the A column removes that, and what
    is left, B int J theta', is O(h^2) per row on the O(h) fraction of rows near a jump:
    third order, a factor of about 8 per halving of h (6 allowed). One fixed-point iteration
    keeps B = 0 in that term, i.e. drops it, and leaves a bias 100 times larger.
    """
    errors = []
    for h in (H, H / 2.0):
        position, voltage, _ = exact_run(1.0, h=h, law=stepped_input)
        errors.append(relative(peers.numerical_least_squares(position, voltage, h))[:2])
    position, voltage, _ = exact_run(1.0, law=stepped_input)
    dropped = relative(peers.numerical_least_squares(position, voltage, H, iterations=1))
    assert max(errors[0]) < 5e-5
    for coarse, fine in zip(*errors):
        assert coarse / fine > 6.0
    assert max(dropped[:2]) > 20.0 * max(errors[0])


def test_state_variable_filter_is_exact_for_a_held_input() -> None:
    """The ZOH branch: F = (1 + s / l)^-3 of a unit step, 1 - exp(-l t)(1 + l t + (l t)^2 / 2)."""
    lam = 50.0
    n = 200
    step = np.ones(n)
    _, filtered, _ = peers.state_variable_filter(np.zeros(n), step, np.zeros(n), H, lam)
    x = lam * np.arange(n) * H
    assert_allclose(filtered, 1.0 - np.exp(-x) * (1.0 + x + x * x / 2.0), atol=1e-13)


def test_svf_rls_recovers_the_paper_motor_to_its_second_order_error() -> None:
    """Tolerance 3 (omega h)^2 / 12 = 1e-4, falling by 4 when h halves.

    The position branch of the filter is the bilinear (trapezoid) rule: relative error about
    (omega h)^2 / 12 = 3.3e-5 at the input's 20 rad/s. The error is that of the
    discretization, not of the method: it is second order in h.
    """
    bound = 3.0 * (OMEGA * H) ** 2 / 12.0
    errors = []
    for h in (H, H / 2.0):
        position, voltage, _ = exact_run(1.0, h=h)
        track = peers.svf_rls(position, voltage, h, peers.SVF_CUTOFF)
        errors.append(relative(track)[:2])
    assert max(errors[0]) < bound
    for coarse, fine in zip(*errors):
        assert 3.5 < coarse / fine < 4.5


# -- output error ------------------------------------------------------------------------


@pytest.mark.parametrize('law', [paper_input, lambda t: 3.0 * math.sin(15.0 * t)],
                         ids=['one-direction', 'reversing'])
def test_simulate_positions_is_the_motor(law: Callable[[float], float]) -> None:
    position, voltage, _ = exact_run(0.8, law=law)
    sim = peers.simulate_positions((PAPER.A, PAPER.B, PAPER.mu, 0.0, 0.0), voltage, H)
    assert_allclose(sim, position, rtol=1e-12, atol=1e-12)


def test_output_error_fit_recovers_the_paper_motor_exactly() -> None:
    """Tolerance 1e-6: the model is exact, so only the solver's stopping rule is left.

    The fit starts from the profile over B, not from the truth. It stops when the cost
    changes by less than 1e-12 relative: the output error is then about 1e-10 of the motion
    (0.9 rad in 0.2 s), and the parameters are as exact as the data's conditioning allows.
    """
    position, voltage, _ = exact_run(0.2)
    fit = peers.output_error_fit(position, voltage, H)
    assert_allclose([fit.A, fit.B, fit.mu], [PAPER.A, PAPER.B, PAPER.mu], rtol=1e-6)
    assert abs(fit.theta0) < 1e-8 and abs(fit.velocity0) < 1e-5
    assert fit.rms < 1e-8


def test_output_error_fit_from_a_reversing_record() -> None:
    """The fallback path (stops and reversals simulated by the motor) is fitted too."""
    position, voltage, _ = exact_run(0.6, law=lambda t: 4.0 * math.sin(12.0 * t))
    fit = peers.output_error_fit(position, voltage, H)
    assert_allclose([fit.A, fit.B, fit.mu], [PAPER.A, PAPER.B, PAPER.mu], rtol=1e-5)


def test_output_error_fit_with_the_initial_velocity_known() -> None:
    """From rest theta'(0) = 0 is known: it stays 0 and A, B, mu come out exact (1e-6)."""
    for law in (paper_input, lambda t: 4.0 * math.sin(12.0 * t)):
        position, voltage, _ = exact_run(0.4, law=law)
        fit = peers.output_error_fit(position, voltage, H, velocity0=0.0)
        assert fit.velocity0 == 0.0
        assert_allclose([fit.A, fit.B, fit.mu], [PAPER.A, PAPER.B, PAPER.mu], rtol=1e-6)


# -- extended Kalman filter --------------------------------------------------------------


@pytest.mark.parametrize(('velocity', 'accel', 'viscous'),
                         [(3.0, 250.0, 15.15), (-2.0, -40.0, 700.0), (0.5, 10.0, -20.0),
                          (1.0, -30.0, 0.0)],
                         ids=['paper', 'closed-form-branch', 'negative-B', 'B-zero'])
def test_segment_derivatives_are_those_of_the_exact_step(velocity: float, accel: float,
                                                         viscous: float) -> None:
    """The motion is the motor's, and (v0, a, B) derivatives match central differences.

    Central differences with steps of 1e-5 (relative to max(1, |x|)): truncation of the
    order of the step squared, rounding of 1e-16 / 1e-5; the tolerance 1e-7 covers both.
    700 1/s puts B h above 0.5, on the closed forms' branch.
    """
    travel, end, d_travel, d_end = peer_kalman._segment(velocity, accel, viscous, H)
    if viscous >= 0.0:
        motor = DCMotor(MotorParameters(A=1.0, B=viscous, mu=0.0, voltage_limit=1e3),
                        velocity=velocity)
        motor.step(accel, H)
        assert_allclose([travel, end], [motor.position, motor.velocity], rtol=1e-13,
                        atol=1e-16)
    point = np.array([velocity, accel, viscous])
    for index in range(3):
        step = 1e-5 * max(1.0, abs(point[index]))
        high, low = point.copy(), point.copy()
        high[index] += step
        low[index] -= step
        plus = peer_kalman._segment(*high, H)[:2]
        minus = peer_kalman._segment(*low, H)[:2]
        numeric = (np.array(plus) - np.array(minus)) / (2.0 * step)
        assert_allclose([d_travel[index], d_end[index]], numeric, rtol=1e-7, atol=1e-13)


@pytest.mark.parametrize(('velocity', 'voltage'), [(0.01, 0.3), (-0.02, 0.2), (0.02, -3.0)],
                         ids=['stop-and-stick', 'stop-and-stick-backwards', 'reversal'])
def test_stop_step_is_the_motor_and_its_jacobian_the_branch(
        velocity: float, voltage: float) -> None:
    """A stop inside the interval: the motor's step, and the Jacobian of that branch.

    The states are chosen well inside their branch (the stop at a fraction of the interval,
    the drive 16 or 23 rad/s^2 below mu or 148 above), so central differences with steps of
    1e-7 (relative to max(1, |x|)) stay on it. theta = 0, so that the rounding of the
    positions is that of the travel (1e-5 rad): 1e-21 rad over steps of 1e-6 leave 1e-15
    on sensitivities of 1e-9 and more, and the truncation is of the order of the step
    squared; tolerance 1e-5 relative.
    """
    state = np.array([0.0, velocity, PAPER.A, PAPER.B, PAPER.mu])
    position, end, jacobian = peer_kalman._stop_step(state, voltage, H)
    motor = DCMotor(PAPER, position=0.0, velocity=velocity)
    motor.step(voltage, H)
    assert_allclose([position, end], [motor.position, motor.velocity], rtol=1e-13,
                    atol=1e-16)
    numeric = np.zeros((2, 5))
    for index in range(5):
        step = 1e-7 * max(1.0, abs(state[index]))
        high, low = state.copy(), state.copy()
        high[index] += step
        low[index] -= step
        numeric[:, index] = (
            np.array(peer_kalman._stop_step(high, voltage, H)[:2])
            - np.array(peer_kalman._stop_step(low, voltage, H)[:2])) / (2.0 * step)
    assert_allclose(jacobian, numeric, rtol=1e-5, atol=1e-12)
    assert peer_kalman._stop_step(np.array([0.0, 5.0, PAPER.A, PAPER.B, PAPER.mu]), 5.0, H) is None


def test_series_and_closed_forms_agree_where_they_switch() -> None:
    """At |B h| = 0.5 both branches are accurate to about 1e-15: they must agree there."""
    limit = peer_kalman._SERIES_LIMIT
    for z in (limit, -limit):
        inside = peer_kalman._series_functions(z * (1.0 - 1e-15))
        outside = peer_kalman._series_functions(z * (1.0 + 1e-15))
        assert_allclose(inside, outside, rtol=1e-13)


def test_kalman_prediction_is_the_exact_sampled_model() -> None:
    """With B known and the prior at the truth, exact data leave the filter at the truth.

    For a fixed B the prediction is linear in (theta, theta', A, mu) and, once the velocity
    is certain to be positive, it is the motor's exact step: every innovation is rounding,
    so A, mu and the velocity stay exact. An Euler step would be off by B h / 2 per step,
    and the innovations would move A and mu by far more than 1e-9.
    """
    position, voltage, velocity = exact_run(1.0)
    truth = np.array([PAPER.A, PAPER.B, PAPER.mu])
    track = peers.extended_kalman_filter(position, voltage, H, 1e-9, prior_mean=truth,
                                         prior_std=[0.1 * PAPER.A, 0.0, 0.1 * PAPER.mu])
    assert_allclose(np.column_stack([track.A, track.B, track.mu]),
                    np.tile(truth, (position.size, 1)), rtol=1e-9)
    assert_allclose(track.velocity, velocity, rtol=1e-9, atol=1e-9)


def test_kalman_filter_is_consistent_and_claims_no_more_than_the_bound() -> None:
    """Noisy open loop, 4 seeds: errors within 3 deviations; deviations >= the bound.

    In open loop the motion never stops and, after the start, the model is nearly linear:
    the filter's covariance is then about the inverse of the Fisher information along its
    own trajectory, plus what its two second-order terms add, so it can only be larger than
    the Cramer-Rao bound at the true parameters (to the few per cent by which the two
    trajectories' sensitivities differ; 5 % allowed). Its errors are then Gaussian-like with
    at most those deviations: 12 values all within 3 of them (each outside with probability
    0.3 %).
    """
    bound = importlib.import_module('closed_loop_bound')
    position, voltage, _ = exact_run(1.0)
    truth = np.array([PAPER.A, PAPER.B, PAPER.mu])
    crb = bound.bounds_at(voltage[1:], [position.size - 1], truth=PAPER, noise=1e-3)[0]
    for seed in range(4):
        noisy = position + 1e-3 * np.random.default_rng(seed).normal(size=position.size)
        track = peers.extended_kalman_filter(noisy, voltage, H, 1e-3)
        deviation = track.deviation[-1, 2:] / truth
        error = np.array([track.A[-1], track.B[-1], track.mu[-1]]) / truth - 1.0
        assert np.all(np.abs(error) < 3.0 * deviation)
        assert np.all(deviation > 0.95 * crb)


def test_kalman_filter_rejects_a_measurement_deviation_that_is_not_positive() -> None:
    position, voltage, _ = exact_run(0.01)
    with pytest.raises(ValueError, match='measurement_std'):
        peers.extended_kalman_filter(position, voltage, H, 0.0)


# -- direction of motion -----------------------------------------------------------------


def test_motion_direction_follows_the_velocity_away_from_reversals() -> None:
    position, _, velocity = exact_run(1.0, law=lambda t: 4.0 * math.sin(12.0 * t))
    rng = np.random.default_rng(1)
    noisy = position + 1e-3 * rng.normal(size=position.size)
    direction = peers.motion_direction(noisy, H)
    # The slope's noise deviation over 21 samples is 1e-3 / (h sqrt(770)) = 0.036 rad/s.
    clear = np.abs(velocity) > 1.0
    assert np.all(direction[clear] == np.sign(velocity[clear]))
    # Never a wrong direction, only undecided ones near the reversals.
    assert not np.any(direction * np.sign(velocity) < 0)
