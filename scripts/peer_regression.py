"""The regression peers: fifth-order backward differences, and the state-variable filter.

Pure numpy and scipy (``scripts/peers.py`` says what the peers are and what data they take):
:func:`numerical_least_squares`, the paper's comparison, and :func:`svf_rls`, Young's
state-variable filter with recursive least squares. Both fit
``theta'' + B theta' + Gamma = A V`` on the rows whose samples move in one direction
(:func:`peer_signals.motion_direction`) and return a :class:`ParameterTrack`.
"""

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np
from numpy.typing import NDArray
from peer_signals import (
    backward_difference_weights, backward_differences, causal_filter, DIRECTION_HALF_WIDTH,
    FloatArray, IntArray, motion_direction, steady_direction)
from scipy.linalg import expm
from scipy.signal import lfilter

#: A normal matrix whose column-scaled condition number exceeds this gives no estimate yet.
MAX_CONDITION = 1e10
#: Cut-off lambda of the state-variable filter, rad/s, and the forgetting factor per sample
#: used on every motor and in both loops (see :func:`svf_rls` for the choice).
SVF_CUTOFF = 50.0
SVF_FORGETTING = 1.0


@dataclass(frozen=True)
class ParameterTrack:
    """Estimates of an identification peer after every sample (NaN while it has none).

    Attributes
    ----------
    A : ndarray
        Gain, rad/(s^2 V).
    B : ndarray
        Viscous coefficient, 1/s.
    mu : ndarray
        Coulomb coefficient, rad/s^2.
    rows : ndarray
        Number of regression rows used so far (int).

    """

    A: FloatArray
    B: FloatArray
    mu: FloatArray
    rows: IntArray


# -- recursive least squares -------------------------------------------------------------


def _accumulate(regressors: FloatArray, targets: FloatArray, valid: NDArray[np.bool_],
                forgetting: float, delay: int) -> Tuple[FloatArray, FloatArray, IntArray]:
    """Return the exponentially weighted normal equations after every sample.

    Row ``j`` (if ``valid[j]``) enters at sample ``j + delay``. After sample ``k`` the normal
    matrix is ``R_k = sum_j rho^(k - j) phi_j phi_j'`` and the vector ``r_k = sum_j
    rho^(k - j) phi_j y_j`` over the rows entered by then, that is ``R_k = rho R_(k-1) +
    phi phi'``: the information form of recursive least squares with forgetting factor
    ``rho``. Also returns the number of rows entered (without forgetting).
    """
    n, p = regressors.shape
    phi = np.where(valid[:, None], regressors, 0.0)
    y = np.where(valid, targets, 0.0)
    outer = (phi[:, :, None] * phi[:, None, :]).reshape(n, p * p)
    stacked = np.concatenate([outer, phi * y[:, None], valid[:, None].astype(float)], axis=1)
    if delay > 0:
        stacked = np.concatenate([np.zeros((min(delay, n), stacked.shape[1])),
                                  stacked[:max(n - delay, 0)]])
    if forgetting == 1.0:
        sums = np.cumsum(stacked, axis=0)
    else:
        sums = lfilter([1.0], [1.0, -forgetting], stacked, axis=0)
    rows = np.cumsum(stacked[:, -1]).round().astype(np.int64)
    return sums[:, :p * p].reshape(n, p, p), sums[:, p * p:p * p + p], rows


def _solve_normal(normal: FloatArray, moment: FloatArray) -> FloatArray:
    """Solve a stack of normal equations with column scaling; NaN where ill-conditioned.

    This is the estimate of recursive least squares started from an infinite initial
    covariance (no prior), without the covariance recursion's loss of accuracy on exact data.
    """
    n, p = moment.shape
    scale = np.sqrt(np.maximum(np.einsum('kii->ki', normal), 0.0))
    estimate = np.full((n, p), np.nan)
    ok = np.all(scale > 0.0, axis=1)
    if not np.any(ok):
        return estimate
    s = scale[ok]
    scaled = normal[ok] / (s[:, :, None] * s[:, None, :])
    cond = np.linalg.cond(scaled)
    good = np.isfinite(cond) & (cond < MAX_CONDITION)
    solution = np.full((s.shape[0], p), np.nan)
    if np.any(good):
        solution[good] = np.linalg.solve(
            scaled[good], (moment[ok][good] / s[good])[:, :, None])[:, :, 0] / s[good]
    estimate[ok] = solution
    return estimate


def _track(estimate: FloatArray, rows: IntArray) -> ParameterTrack:
    return ParameterTrack(A=estimate[:, 0].copy(), B=estimate[:, 1].copy(),
                          mu=estimate[:, 2].copy(), rows=rows)


def peano_voltage_weights(accuracy: int = 5) -> Tuple[FloatArray, FloatArray]:
    """Return the weights that align the held voltage with the backward differences.

    Parameters
    ----------
    accuracy : int
        Order of the difference formulas (the second difference spans ``accuracy + 2``
        samples, ``accuracy + 1`` intervals).

    Returns
    -------
    second : ndarray
        c[i]: weight of the voltage held over the interval that ends ``i`` samples before
        the newest, in the voltage that belongs with the second difference; they sum to 1.
    first : ndarray
        e[i], s: weights of the same voltages in the error of the first difference (they
        sum to 0).

    Notes
    -----
    Under a held voltage theta'' jumps by A dV at every sample, so theta is not smooth
    across the samples that the differences span; Peano's theorem says what they compute
    instead. With ``u = (t_j - s) / h``:

    - ``D2 theta = int K theta''`` with ``K = sum_m w2_m (u - m)_+ / h^2`` (D2 annihilates
      1 and t). Applied to the model: ``D2 theta = A int K V - B int K theta' - Gamma``.
      The voltage that belongs with ``D2 theta_j`` is ``Vbar_j = int K V = sum_i c_i
      V_(j-i)``, ``c_i = sum_(m <= i) w2_m (i + 1/2 - m)``.
    - ``D1 theta - int K theta'`` annihilates polynomials of degree 4 and is
      ``int J theta''`` with ``J = sum_m w1_m (u - m)_+ - sum_m w2_m (u - m)_+^2 / 2``;
      ``int J = 0``, so on the model it is ``A Ve_j``, ``Ve_j = sum_i e_i V_(j-i)``,
      ``e_i = h int_i^(i+1) J du``, up to ``B int J theta'`` (fourth order in h).

    Together: ``D2 theta_j = A (Vbar_j + B Ve_j) - B D1 theta_j - Gamma``, exact for the
    held input up to the truncation error on the smooth part of the motion. Pairing
    ``D2 theta_j`` with ``V_j`` instead is off by a fraction of a sample, and dropping
    ``Ve`` leaves a bias where the voltage jumps, largest on the noise-free closed loop, whose
    voltage steps by 20 V between the rails (``./scripts/bench`` runs the method there).

    """
    w1 = backward_difference_weights(1, accuracy)
    w2 = backward_difference_weights(2, accuracy)
    intervals = accuracy + 1
    second = np.array([sum(w2[m] * (i + 0.5 - m) for m in range(i + 1))
                       for i in range(intervals)])
    first = np.zeros(intervals)
    for i in range(intervals):
        for m in range(i + 1):
            if m < w1.size:
                first[i] += w1[m] * (i + 0.5 - m)
            first[i] -= w2[m] * ((i + 1 - m) ** 3 - (i - m) ** 3) / 6.0
    return second, first


def numerical_least_squares(position: FloatArray, voltage: FloatArray, sample_time: float,
                            direction: Optional[IntArray] = None,
                            delay: int = DIRECTION_HALF_WIDTH, accuracy: int = 5,
                            iterations: int = 3) -> ParameterTrack:
    """Identify A, B, mu by fifth-order numerical derivatives and least squares.

    Parameters
    ----------
    position : ndarray
        Measured positions at t_k = k h, rad.
    voltage : ndarray
        Voltage held over the interval ending at each sample, V.
    sample_time : float
        h, s.
    direction : ndarray of int, optional
        Direction of motion at every sample; default :func:`motion_direction`.
    delay : int
        D: row j enters at sample j + 1 + D, when the direction at j + 1 is known.
    accuracy : int
        Order of the backward differences (5 in the paper's comparison).
    iterations : int
        Fixed-point iterations on the small term ``B Ve`` of the voltage regressor.

    Returns
    -------
    ParameterTrack
        Expanding-window least-squares estimates after every sample.

    Notes
    -----
    Row j: ``D2 theta_j = A (Vbar_j + B Ve_j) - B D1 theta_j - mu d_j``, with D1, D2 the
    backward differences of :func:`backward_differences` at sample j, ``d_j`` the
    direction of motion, and ``Vbar``, ``Ve`` the held voltages weighted as
    :func:`peano_voltage_weights` derives (the alignment of the voltage held over the
    intervals with derivative estimates at a sample). A row is used when the direction is
    the same on all ``accuracy + 2`` samples it spans and on the next. Every row has the
    same weight (the noise of D2 is the same on every row). The normal equations
    accumulate row by row (forgetting factor 1: the recursive form of the expanding-window
    least squares); those of the columns ``Vbar, Ve, -D1 theta, -d`` are kept, and the
    estimate after sample k solves them with the A column ``Vbar + B Ve`` for the B of the
    previous iteration (B = 0 first), which only uses the samples up to k.

    With noise the method is as poor as the paper says: D2 multiplies white position noise
    by ``||w2|| / h^2`` (48 rad/s^2 per mrad at 1 kHz) and D1 by ``||w1|| / h`` (8.2 rad/s
    per mrad), and the two errors are correlated: least squares is biased by the errors in
    the regressor, not only noisy.

    """
    h = float(sample_time)
    velocity, acceleration = backward_differences(position, h, accuracy)
    if direction is None:
        direction = motion_direction(position, h)
    second, first = peano_voltage_weights(accuracy)
    held = np.asarray(voltage, dtype=float).copy()
    held[0] = 0.0
    # The stencil spans samples j - accuracy - 1 .. j; one more sample on the right.
    steady = steady_direction(direction, accuracy + 1, 1)
    regressors = np.column_stack([causal_filter(held, second), causal_filter(held, first) * h,
                                  -velocity, -steady.astype(float)])
    valid = (steady != 0) & np.all(np.isfinite(regressors), axis=1) & np.isfinite(acceleration)
    # The voltage before the first sample is unknown: rows that span interval 0 are not used.
    valid[:accuracy + 1] = False
    regressors = np.where(np.isfinite(regressors), regressors, 0.0)
    targets = np.where(np.isfinite(acceleration), acceleration, 0.0)
    normal, moment, rows = _accumulate(regressors, targets, valid, 1.0, delay + 1)
    viscous = np.zeros(normal.shape[0])
    estimate = np.full((normal.shape[0], 3), np.nan)
    for _ in range(max(1, iterations)):
        # Columns (Vbar + B Ve, -D1 theta, -d) = T (Vbar, Ve, -D1 theta, -d).
        transform = np.zeros((normal.shape[0], 3, 4))
        transform[:, 0, 0] = 1.0
        transform[:, 0, 1] = viscous
        transform[:, 1, 2] = 1.0
        transform[:, 2, 3] = 1.0
        reduced = transform @ normal @ transform.transpose(0, 2, 1)
        estimate = _solve_normal(reduced, (transform @ moment[:, :, None])[:, :, 0])
        viscous = np.where(np.isfinite(estimate[:, 1]), estimate[:, 1], 0.0)
    return _track(estimate, rows)


# -- state-variable filter ---------------------------------------------------------------


def _svf_matrices(cutoff: float) -> Tuple[FloatArray, FloatArray]:
    """Return (A_c, b) of w''' + 3 l w'' + 3 l^2 w' + l^3 w = l^3 u, state (w, w', w'')."""
    lam = float(cutoff)
    a_c = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-lam ** 3, -3.0 * lam ** 2, -3.0 * lam]])
    b = np.array([0.0, 0.0, lam ** 3])
    return a_c, b


def _state_filter(a_d: FloatArray, inputs: FloatArray, gains: FloatArray) -> FloatArray:
    """Run x_k = a_d x_(k-1) + sum_i gains[i] inputs[k - i] from rest; return every x_k."""
    n = inputs.size
    x = np.zeros(3)
    out = np.zeros((n, 3))
    lag = gains.shape[0]
    for k in range(n):
        drive = np.zeros(3)
        for i in range(lag):
            if k - i >= 0:
                drive += gains[i] * inputs[k - i]
        x = a_d @ x + drive
        out[k] = x
    return out


def state_variable_filter(position: FloatArray, voltage: FloatArray, friction_sign: FloatArray,
                          sample_time: float, cutoff: float) -> Tuple[FloatArray, FloatArray,
                                                                      FloatArray]:
    """Filter the signals by F(s) = (1 + s / lambda)^-3 and its derivatives.

    Parameters
    ----------
    position : ndarray
        Measured positions, rad.
    voltage : ndarray
        Voltage held over the interval ending at each sample, V.
    friction_sign : ndarray
        sign(theta') over the interval ending at each sample (held like the voltage).
    sample_time : float
        h, s.
    cutoff : float
        lambda, rad/s.

    Returns
    -------
    theta_f : ndarray
        Columns F theta, p F theta, p^2 F theta at the samples (rad, rad/s, rad/s^2) of
        ``theta - theta_0``: the motor is at rest before the first sample.
    voltage_f : ndarray
        F V, V.
    sign_f : ndarray
        F sign(theta').

    Notes
    -----
    The held inputs (voltage, friction sign) are filtered exactly: ZOH discretization of the
    filter's state space (one matrix exponential). The position is known only at the samples
    and is filtered with the bilinear (trapezoid) rule, second-order accurate: the relative
    error at a signal frequency omega is about ``(omega h)^2 / 12``, 3e-5 at the 20 rad/s of
    the open-loop input and 1 kHz.

    """
    h = float(sample_time)
    a_c, b = _svf_matrices(cutoff)
    # Exact ZOH: expm([[A, b], [0, 0]] h) = [[Phi, Gamma], [0, 1]].
    block = np.zeros((4, 4))
    block[:3, :3] = a_c * h
    block[:3, 3] = b * h
    exp_block = expm(block)
    phi_zoh, gamma_zoh = exp_block[:3, :3], exp_block[:3, 3]
    held = np.column_stack([np.asarray(voltage, dtype=float), np.asarray(friction_sign, float)])
    held[0] = 0.0
    # x_k = Phi x_(k-1) + Gamma u_k with u_k held over (t_(k-1), t_k]: one linear filter per
    # state component; done as a loop over samples on both channels at once.
    n = held.shape[0]
    states = np.zeros((n, 3, 2))
    x = np.zeros((3, 2))
    for k in range(1, n):
        x = phi_zoh @ x + gamma_zoh[:, None] * held[k][None, :]
        states[k] = x
    # Bilinear: (I - A h/2) x_k = (I + A h/2) x_(k-1) + b h (u_(k-1) + u_k) / 2.
    left = np.eye(3) - a_c * h / 2.0
    a_bil = np.linalg.solve(left, np.eye(3) + a_c * h / 2.0)
    b_bil = np.linalg.solve(left, b * h / 2.0)
    theta = np.asarray(position, dtype=float) - float(position[0])
    theta_f = _state_filter(a_bil, theta, np.stack([b_bil, b_bil]))
    return theta_f, states[:, 0, 0].copy(), states[:, 0, 1].copy()


def svf_rls(position: FloatArray, voltage: FloatArray, sample_time: float, cutoff: float,
            forgetting: float = SVF_FORGETTING, direction: Optional[IntArray] = None,
            delay: int = DIRECTION_HALF_WIDTH, memory: float = 10.0) -> ParameterTrack:
    """Identify A, B, mu by a state-variable filter and recursive least squares.

    Parameters
    ----------
    position : ndarray
        Measured positions at t_k = k h, rad.
    voltage : ndarray
        Voltage held over the interval ending at each sample, V.
    sample_time : float
        h, s.
    cutoff : float
        lambda of the filter ``(1 + s / lambda)^-3``, rad/s.
    forgetting : float
        Forgetting factor per sample, in (0, 1].
    direction : ndarray of int, optional
        Direction of motion at every sample; default :func:`motion_direction`.
    delay : int
        D: row j enters at sample j + 1 + D, when the direction at j + 1 is known.
    memory : float
        A row is used only if the direction was the same and decided over the last
        ``memory / lambda`` seconds (the filter's impulse response has decayed to 3e-3 of
        its integral after 10 / lambda).

    Returns
    -------
    ParameterTrack
        Recursive least-squares estimates after every sample.

    Notes
    -----
    Filtering the model by F (continuous time, the motor at rest before t = 0) gives the
    exact linear regression ``p^2 F theta = -B p F theta - mu F[sign theta'] + A F V``
    at every instant (Young's state-variable filter; CONTSID's ``srivc``/``lssvf`` family
    without the instrumental-variable iterations). The friction regressor is the filtered
    sign of the motion, so that a reversal inside the filter's memory is modeled; rows
    whose memory holds an undecided direction (a stop, a slow reversal) are left out.

    The benchmark's choice, the same on every motor and in both loops: ``lambda = 50 rad/s``
    (:data:`SVF_CUTOFF`: 2.5 times the 20 rad/s of the open-loop input, 3.3 times the paper
    motor's pole B = 15 1/s, 17 times the slow motor's, 1.25 times the fast one's) and no
    forgetting (:data:`SVF_FORGETTING` = 1: the parameters are constant, and a memory of
    1 to 2 s is longer than the runs anyway). A higher cutoff lets the noise of
    ``p^2 F theta``, which grows like lambda^2.5, dominate. With 1e-3 rad of noise, 50 rad/s
    gives the earliest 1 % times of {20, 50, 100, 200, 400} rad/s in open loop on the paper and
    fast motors (within the spread of 20 rad/s on the slow one) and of {20, 50, 100} rad/s in
    the paper's closed loop; noise-free and behind the quantized encoder 20 rad/s is better.
    ``./scripts/bench`` prints the method's 1 % times with this choice.

    """
    h = float(sample_time)
    if not 0.0 < forgetting <= 1.0:
        raise ValueError(f'forgetting must be in (0, 1], got {forgetting!r}')
    if direction is None:
        direction = motion_direction(position, h)
    theta_f, voltage_f, sign_f = state_variable_filter(position, voltage,
                                                       direction.astype(float), h, cutoff)
    span = max(1, int(math.ceil(memory / (cutoff * h))))
    # The filter starts at the first sample: until ``span`` samples have passed its memory
    # reaches before the record, where the motor is known to be at rest (direction 0 there
    # is the truth, not an undecided sample), so only the samples since are checked; one
    # sample beyond the row too (see steady_direction).
    steady = steady_direction(direction, span, 1, start=1)
    regressors = np.column_stack([voltage_f, -theta_f[:, 1], -sign_f])
    valid = steady != 0
    normal, moment, rows = _accumulate(regressors, theta_f[:, 2], valid, float(forgetting),
                                       delay + 1)
    return _track(_solve_normal(normal, moment), rows)
