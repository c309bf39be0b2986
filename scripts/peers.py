"""Peers of the algebraic estimator: the methods a control engineer would pick instead.

Pure numpy and scipy (the output-error fit falls back on ``dc_motor_sim.DCMotor``, itself pure
Python, when a trajectory reverses or stops). Every function takes the recorded samples as
arrays, the same data the algebraic estimator gets:

- ``position[k]``: measured position at ``t_k = k h``, rad;
- ``voltage[k]``: voltage held over the interval ``(t_{k-1}, t_k]`` that ends at sample ``k``
  (zero-order hold), V; ``voltage[0]`` is not used (nothing is known before the first sample).

The model is the paper's eq. (4) with Coulomb friction, ``theta'' + B theta' + Gamma = A V``
with ``Gamma = mu sign(theta')``. Identification peers return a :class:`ParameterTrack`:
the estimates of A, B, mu after every sample, computed only from the samples up to it (NaN
while a method has no estimate). They are written as whole-record array operations for speed,
but each value is the one the on-line recursion would give at that sample.

Peers
-----
- :func:`numerical_least_squares`: the paper's comparison, fifth-order backward differences
  of the position and least squares on ``theta'' + B theta' + Gamma = A V`` over an
  expanding window (recursive normal equations);
- :func:`svf_rls`: continuous-time identification with a state-variable filter (Young's SVF,
  as in CONTSID) and recursive least squares with forgetting;
- :func:`extended_kalman_filter`: an extended Kalman filter on (theta, theta', A, B, mu)
  with the exact sampled model, the estimator a practitioner would pick;
- :func:`output_error_fit`: a batch output-error fit of A, B, mu, theta(0) (and theta'(0)
  unless it is known) with ``scipy.optimize.least_squares`` on an exact simulation of the
  model; with white Gaussian noise this is the maximum-likelihood estimate, which marks the
  statistical limit;
- :func:`backward_differences` and :func:`savitzky_golay`: velocity and acceleration
  differentiators to compare the state estimates with.

This module gathers them from ``peer_signals`` (the differentiators and the direction of
motion), ``peer_regression`` (the two regression peers), ``peer_output_error`` and
``peer_kalman``.

Friction sign and the direction of motion
-----------------------------------------
Gamma is constant only while the motor turns one way. The regression peers decide the
direction of motion at sample ``j`` exactly as the algebraic estimator does (its
``sign_window`` D = 10): a least-squares slope over samples ``j - D .. j + D`` must exceed
five times its own noise deviation (:func:`motion_direction`), with the noise estimated on
line from fourth differences (:func:`running_noise_std`). A row at ``j`` is used only if the
direction is the same on the samples it spans and on ``j + 1`` (a stop decided at ``j + 1``
may lie inside the interval that ends at ``j``); it is known at ``j + 1 + D`` and enters the
estimate then: the regression peers run ``D + 1`` samples behind, like the algebraic
identifier (D behind). Rows whose samples straddle a reversal, a stop or an undecided
direction are left out (the model does not hold there).
"""

from peer_kalman import EKF_PRIOR_MEAN, EKF_PRIOR_STD, extended_kalman_filter, KalmanTrack
from peer_output_error import output_error_fit, OutputErrorFit, simulate_positions
from peer_regression import (
    MAX_CONDITION, numerical_least_squares, ParameterTrack, peano_voltage_weights,
    state_variable_filter, SVF_CUTOFF, SVF_FORGETTING, svf_rls)
from peer_signals import (
    backward_difference_weights, backward_differences, DIRECTION_HALF_WIDTH, DIRECTION_SIGMAS,
    motion_direction, NOISE_WINDOW, running_noise_std, savitzky_golay, SPEED_THRESHOLD)

__all__ = [
    'DIRECTION_HALF_WIDTH', 'DIRECTION_SIGMAS', 'EKF_PRIOR_MEAN', 'EKF_PRIOR_STD',
    'MAX_CONDITION', 'NOISE_WINDOW', 'SPEED_THRESHOLD', 'SVF_CUTOFF', 'SVF_FORGETTING',
    'KalmanTrack', 'OutputErrorFit', 'ParameterTrack', 'backward_difference_weights',
    'backward_differences', 'extended_kalman_filter', 'motion_direction',
    'numerical_least_squares', 'output_error_fit', 'peano_voltage_weights', 'running_noise_std',
    'savitzky_golay', 'simulate_positions', 'state_variable_filter', 'svf_rls']
