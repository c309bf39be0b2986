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

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.optimize import least_squares, minimize_scalar
from scipy.signal import lfilter, savgol_coeffs

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Half-width of the slope that decides the direction of motion, samples (the algebraic
#: estimator's default ``sign_window``).
DIRECTION_HALF_WIDTH = 10
#: The slope must exceed this many of its noise deviations to decide a direction.
DIRECTION_SIGMAS = 5.0
#: Speeds below this are standstill whatever the noise, rad/s (the estimator's default).
SPEED_THRESHOLD = 1e-4
#: Samples of fourth differences in the running noise estimate (the estimator's capacity).
NOISE_WINDOW = 256
#: Robust scale of the fourth difference of white noise, sqrt(1 + 16 + 36 + 16 + 1), times
#: the median of |N(0, 1)|.
_DIFF4_MAD = math.sqrt(70.0) * 0.6744897501960817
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


@dataclass(frozen=True)
class OutputErrorFit:
    """Result of :func:`output_error_fit`.

    Attributes
    ----------
    A, B, mu : float
        Fitted gain rad/(s^2 V), viscous coefficient 1/s, Coulomb coefficient rad/s^2.
    theta0, velocity0 : float
        Fitted initial position, rad, and velocity, rad/s.
    rms : float
        Root mean square of the output error, rad.
    evaluations : int
        Simulations of the model the fit needed (all starting points together).

    """

    A: float
    B: float
    mu: float
    theta0: float
    velocity0: float
    rms: float
    evaluations: int

    @property
    def vector(self) -> FloatArray:
        """Return (A, B, mu, theta0, velocity0) as an array."""
        return np.array([self.A, self.B, self.mu, self.theta0, self.velocity0])


# -- differentiators ---------------------------------------------------------------------


def backward_difference_weights(derivative: int, accuracy: int) -> FloatArray:
    """Return the weights of a backward difference formula, newest sample first.

    Parameters
    ----------
    derivative : int
        Order of the derivative.
    accuracy : int
        Order of accuracy; ``derivative + accuracy`` samples are used.

    Returns
    -------
    ndarray
        w such that ``sum_m w[m] f(t - m h) / h^derivative`` is exact for polynomials of
        degree ``derivative + accuracy - 1``.

    """
    count = derivative + accuracy
    offsets = -np.arange(count, dtype=float)
    rhs = np.zeros(count)
    rhs[derivative] = math.factorial(derivative)
    return np.asarray(np.linalg.solve(np.vander(offsets, count, increasing=True).T, rhs))


def _causal_filter(signal: FloatArray, weights_newest_first: FloatArray) -> FloatArray:
    """Apply a causal FIR filter; NaN where the window reaches before the first sample."""
    size = weights_newest_first.size
    out = np.full(signal.size, np.nan)
    if signal.size >= size:
        windows = sliding_window_view(signal, size)[:, ::-1]
        out[size - 1:] = windows @ weights_newest_first
    return out


def backward_differences(position: FloatArray, sample_time: float,
                         accuracy: int = 5) -> Tuple[FloatArray, FloatArray]:
    """Return velocity and acceleration by backward differences of the position.

    Parameters
    ----------
    position : ndarray
        Measured positions, rad.
    sample_time : float
        h, s.
    accuracy : int
        Order of the formulas (5: the paper's "numerical derivatives of fifth order").

    Returns
    -------
    velocity, acceleration : ndarray
        rad/s from the last ``accuracy + 1`` samples and rad/s^2 from the last
        ``accuracy + 2`` (NaN before that many samples).

    Notes
    -----
    The same formulas as ``algebraic_estimator.numerical`` (the estimator's
    ``state_method: numerical``), written independently here.

    """
    h = float(sample_time)
    velocity = _causal_filter(position, backward_difference_weights(1, accuracy) / h)
    acceleration = _causal_filter(position, backward_difference_weights(2, accuracy) / h ** 2)
    return velocity, acceleration


def savitzky_golay(position: FloatArray, sample_time: float, window: int,
                   order: int) -> Tuple[FloatArray, FloatArray]:
    """Return causal (end-point) Savitzky-Golay velocity and acceleration.

    Parameters
    ----------
    position : ndarray
        Measured positions, rad.
    sample_time : float
        h, s.
    window : int
        Samples in the window (the newest included).
    order : int
        Degree of the local polynomial, >= 2.

    Returns
    -------
    velocity, acceleration : ndarray
        Derivatives at the newest sample of the least-squares polynomial through the last
        ``window`` samples, rad/s and rad/s^2 (NaN before ``window`` samples).

    """
    h = float(sample_time)
    out = []
    for deriv in (1, 2):
        # savgol_coeffs with use='dot' weights the window oldest first; pos = the newest.
        coeffs = savgol_coeffs(window, order, deriv=deriv, delta=h, pos=window - 1, use='dot')
        out.append(_causal_filter(position, np.asarray(coeffs[::-1], dtype=float)))
    return out[0], out[1]


# -- direction of motion -----------------------------------------------------------------


def running_noise_std(position: FloatArray, window: int = NOISE_WINDOW) -> FloatArray:
    """Return a causal robust estimate of the white position noise after every sample, rad.

    Parameters
    ----------
    position : ndarray
        Measured positions, rad.
    window : int
        Fourth differences in the running median.

    Returns
    -------
    ndarray
        Median of the last ``window`` absolute fourth differences over its value for white
        Gaussian noise (NaN before the first fourth difference). A smooth motion adds
        ``h^4 theta''''`` and the held voltage's kinks a few ``h^2 A dV``, far below the
        noise of the cases benchmarked; noise-free, the estimate is that small residue.

    """
    n = position.size
    out = np.full(n, np.nan)
    if n < 5:
        return out
    diff4 = np.abs(np.diff(position, 4))
    padded = np.concatenate([np.full(window - 1, np.nan), diff4])
    medians = np.nanmedian(sliding_window_view(padded, window), axis=1)
    out[4:] = medians / _DIFF4_MAD
    return out


def motion_direction(position: FloatArray, sample_time: float,
                     noise_std: Optional[FloatArray] = None,
                     half_width: int = DIRECTION_HALF_WIDTH) -> IntArray:
    """Return the direction of motion at every sample: +1, -1, or 0 (undecided or stopped).

    Parameters
    ----------
    position : ndarray
        Measured positions, rad.
    sample_time : float
        h, s.
    noise_std : ndarray, optional
        Position noise after every sample, rad; default :func:`running_noise_std`.
    half_width : int
        D: the slope at ``j`` uses samples ``j - D .. j + D`` (fewer at the ends).

    Returns
    -------
    ndarray of int
        The direction at ``j`` is known once sample ``j + D`` is; it uses the noise estimate
        of that sample. The slope must exceed ``max(SPEED_THRESHOLD, 5 sigma g)``, with
        ``g`` the slope's noise gain: the algebraic estimator's rule.

    """
    n = position.size
    h = float(sample_time)
    if noise_std is None:
        noise_std = running_noise_std(position)
    idx = np.arange(n)
    lo = np.maximum(idx - half_width, 0)
    hi = np.minimum(idx + half_width, n - 1)
    # Prefix sums of 1, k and theta_k, k theta_k, k^2 give every windowed slope in O(1).
    k = np.arange(n, dtype=float)
    theta = position - position[0]
    prefix = [np.concatenate([[0.0], np.cumsum(x)]) for x in (np.ones(n), k, theta, k * theta,
                                                              k * k)]
    count, s_k, s_th, s_kth, s_kk = (p[hi + 1] - p[lo] for p in prefix)
    denom = s_kk - s_k * s_k / count
    with np.errstate(invalid='ignore', divide='ignore'):
        slope = (s_kth - s_k * s_th / count) / (denom * h)
        gain = 1.0 / (h * np.sqrt(denom))
    sigma = noise_std[np.minimum(idx + half_width, n - 1)]
    threshold = np.maximum(SPEED_THRESHOLD, DIRECTION_SIGMAS * sigma * gain)
    direction = np.zeros(n, dtype=np.int64)
    decided = np.isfinite(threshold) & (denom > 0.0)
    direction[decided & (slope > threshold)] = 1
    direction[decided & (slope < -threshold)] = -1
    return direction


def _steady_direction(direction: IntArray, before: int, after: int = 1,
                      start: int = 0) -> IntArray:
    """Return the direction at j where it is one non-zero value on a window, else 0.

    The window is ``[max(start, j - before), j + after]``. With ``after = 1`` the interval
    that ends at j is flanked by samples of that direction on both sides and one beyond: a
    stop or a reversal decided at sample j + 1 may have happened inside that interval.
    """
    n = direction.size
    idx = np.arange(n)
    lo = np.maximum(idx - before, start)
    hi = idx + after
    out = np.zeros(n, dtype=np.int64)
    inside = hi < n
    for value in (1, -1):
        prefix = np.concatenate([[0], np.cumsum(direction == value)])
        j = idx[inside]
        full = prefix[hi[inside] + 1] - prefix[lo[inside]] == hi[inside] - lo[inside] + 1
        out[j[full & (direction[j] == value)]] = value
    return out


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
    steady = _steady_direction(direction, accuracy + 1, 1)
    regressors = np.column_stack([_causal_filter(held, second), _causal_filter(held, first) * h,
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
    # sample beyond the row too (see _steady_direction).
    steady = _steady_direction(direction, span, 1, start=1)
    regressors = np.column_stack([voltage_f, -theta_f[:, 1], -sign_f])
    valid = steady != 0
    normal, moment, rows = _accumulate(regressors, theta_f[:, 2], valid, float(forgetting),
                                       delay + 1)
    return _track(_solve_normal(normal, moment), rows)


# -- output-error fit --------------------------------------------------------------------


def _propagators(viscous: float, h: float) -> Tuple[float, float, float]:
    """Return exp(-B h), (1 - exp(-B h)) / B and (h - phi1) / B, exact also as B -> 0."""
    z = viscous * h
    if z < 1e-3:
        # Taylor series to z^4: truncation below 1e-16 relative.
        phi1 = h * (1.0 - z / 2.0 + z * z / 6.0 - z ** 3 / 24.0 + z ** 4 / 120.0)
        phi2 = h * h * (0.5 - z / 6.0 + z * z / 24.0 - z ** 3 / 120.0 + z ** 4 / 720.0)
        return math.exp(-z), phi1, phi2
    phi1 = -math.expm1(-z) / viscous
    return math.exp(-z), phi1, (h - phi1) / viscous


def simulate_positions(params: Sequence[float], voltage: FloatArray,
                       sample_time: float) -> FloatArray:
    """Return the exact sampled positions of the model under a held voltage, rad.

    Parameters
    ----------
    params : sequence of float
        (A rad/(s^2 V) > 0, B 1/s >= 0, mu rad/s^2 >= 0, theta0 rad, velocity0 rad/s).
    voltage : ndarray
        Voltage held over the interval ending at each sample, V (``voltage[0]`` unused).
    sample_time : float
        h, s.

    Returns
    -------
    ndarray
        theta at every sample, ``theta[0] = theta0``.

    Notes
    -----
    While the velocity keeps one sign s the model is linear, ``v' = a - B v`` with
    ``a = A V - mu s`` constant over each interval, and the sampled solution is a
    first-order recursion for v plus a cumulative sum for theta, computed here as array
    operations. If the velocity so computed ever leaves that sign (a stop or a reversal),
    the trajectory is recomputed with ``dc_motor_sim.DCMotor``, which locates the stop
    within the interval and applies stiction; the two agree to rounding wherever both apply.

    """
    gain, viscous, friction, theta0, velocity0 = (float(x) for x in params)
    h = float(sample_time)
    held = np.asarray(voltage, dtype=float)
    n = held.size
    out = np.empty(n)
    out[0] = theta0
    if n == 1:
        return out
    if velocity0 != 0.0:
        sign = math.copysign(1.0, velocity0)
    else:
        drive = gain * held[1]
        sign = math.copysign(1.0, drive) if abs(drive) > friction else 0.0
    if sign != 0.0:
        decay, phi1, phi2 = _propagators(viscous, h)
        accel = gain * held[1:] - friction * sign
        velocity, _ = lfilter([phi1], [1.0, -decay], accel, zi=[decay * velocity0])
        if np.all(velocity * sign > 0.0):
            previous = np.concatenate([[velocity0], velocity[:-1]])
            out[1:] = theta0 + np.cumsum(phi1 * previous + phi2 * accel)
            return out
    return _simulate_motor(gain, viscous, friction, theta0, velocity0, held, h)


def _simulate_motor(gain: float, viscous: float, friction: float, theta0: float,
                    velocity0: float, held: FloatArray, h: float) -> FloatArray:
    from dc_motor_sim import DCMotor, MotorParameters
    limit = max(10.0, float(np.max(np.abs(held)))) * 2.0
    motor = DCMotor(MotorParameters(A=gain, B=viscous, mu=friction, voltage_limit=limit),
                    position=theta0, velocity=velocity0)
    out = np.empty(held.size)
    out[0] = theta0
    step = motor.step
    for k in range(1, held.size):
        step(float(held[k]), h)
        out[k] = motor.position
    return out


def _linear_responses(voltage: FloatArray, sign: FloatArray, viscous: float,
                      h: float) -> FloatArray:
    """Return the position responses to theta0, velocity0, A and mu for a given B and sign.

    With the direction of motion taken as known (``sign`` over each interval), the sampled
    model is linear in (theta0, velocity0, A, mu); the columns are its four responses.
    """
    decay, phi1, phi2 = _propagators(viscous, h)
    n = voltage.size
    columns = np.zeros((n, 4))
    columns[:, 0] = 1.0
    inputs = [(np.zeros(n - 1), 1.0), (voltage[1:], 0.0), (-sign[1:], 0.0)]
    for col, (accel, velocity0) in enumerate(inputs, start=1):
        velocity, _ = lfilter([phi1], [1.0, -decay], accel, zi=[decay * velocity0])
        previous = np.concatenate([[velocity0], velocity[:-1]])
        columns[1:, col] = np.cumsum(phi1 * previous + phi2 * accel)
    return columns


def _profile_start(position: FloatArray, voltage: FloatArray, h: float,
                   direction: IntArray, velocity0: Optional[float] = None) -> FloatArray:
    """Return a global starting point: B on a grid, the others by linear least squares."""
    sign = direction.astype(float)

    def solve(log_b: float) -> Tuple[float, FloatArray]:
        cols = _linear_responses(voltage, sign, math.exp(log_b), h)
        target = position
        if velocity0 is not None:
            # theta0, A, mu free; the known initial velocity's response is subtracted.
            target = position - velocity0 * cols[:, 1]
            cols = cols[:, [0, 2, 3]]
        coef, *_ = np.linalg.lstsq(cols, target, rcond=None)
        resid = cols @ coef - target
        if velocity0 is not None:
            coef = np.array([coef[0], velocity0, coef[1], coef[2]])
        return float(resid @ resid), coef

    grid = np.linspace(math.log(0.05), math.log(2000.0), 60)
    costs = [solve(g)[0] for g in grid]
    best = int(np.argmin(costs))
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    if hi > lo:
        found = minimize_scalar(lambda g: solve(g)[0], bounds=(lo, hi), method='bounded',
                                options={'xatol': 1e-6})
        log_b = float(found.x) if found.fun <= costs[best] else float(grid[best])
    else:
        log_b = float(grid[best])
    _, coef = solve(log_b)
    theta0, velocity0, gain, friction = (float(c) for c in coef)
    return np.array([max(gain, 1e-3), math.exp(log_b), max(friction, 0.0), theta0,
                     velocity0])


def output_error_fit(position: FloatArray, voltage: FloatArray, sample_time: float,
                     starts: Sequence[FloatArray] = (),
                     direction: Optional[IntArray] = None,
                     velocity0: Optional[float] = None) -> OutputErrorFit:
    """Fit A, B, mu, theta(0) (and theta'(0)) to the whole record by output-error LS.

    Parameters
    ----------
    position : ndarray
        Measured positions at t_k = k h, rad (the whole window to fit).
    voltage : ndarray
        Voltage held over the interval ending at each sample, V.
    sample_time : float
        h, s.
    starts : sequence of ndarray
        Extra starting points (A, B, mu, theta0, velocity0), e.g. the fit on a shorter
        window (warm start).
    direction : ndarray of int, optional
        Direction of motion for the starting point; default :func:`motion_direction` (this
        is a batch method: it sees the whole window, so the centered slopes are used as
        they are).
    velocity0 : float, optional
        The initial velocity, rad/s, when it is known (0 for a motor that starts at rest:
        then the unknowns are A, B, mu, theta(0)); None fits it too.

    Returns
    -------
    OutputErrorFit
        The best of the fits from every starting point.

    Notes
    -----
    Minimizes ``sum_k (theta_k - simulate_positions(p)_k)^2`` with
    ``scipy.optimize.least_squares`` (trust region reflective, bounds A > 0, B >= 0,
    mu >= 0, Jacobian by finite differences). With white Gaussian noise this is the
    maximum-likelihood estimate, whose deviation approaches the Cramer-Rao bound. One
    starting point always comes from the profile over B (for a fixed B and a fixed direction
    of motion the model is linear in the other four parameters: a grid and a scalar
    refinement over log B, linear least squares for the rest), so that the fit does not
    depend on a lucky guess. A known initial velocity is held fixed in the fit (in the
    profile too: its response is moved to the measurement side).

    """
    h = float(sample_time)
    position = np.asarray(position, dtype=float)
    voltage = np.asarray(voltage, dtype=float).copy()
    voltage[0] = 0.0
    if direction is None:
        direction = motion_direction(position, h)
    candidates = [_profile_start(position, voltage, h, direction, velocity0)]
    candidates += [np.asarray(s, dtype=float) for s in starts]
    free = 5 if velocity0 is None else 4
    lower = np.array([1e-6, 0.0, 0.0, -np.inf, -np.inf])[:free]
    upper = np.full(free, np.inf)
    best: Optional[OutputErrorFit] = None
    evaluations = 0

    def full(x: FloatArray) -> FloatArray:
        return x if velocity0 is None else np.append(x, velocity0)

    def residual(x: FloatArray) -> FloatArray:
        return simulate_positions(full(x), voltage, h) - position

    for start in candidates:
        x0 = np.clip(start[:free], lower + np.array([1e-6, 0, 0, 0, 0])[:free], upper)
        result = least_squares(residual, x0, bounds=(lower, upper), x_scale='jac',
                               ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=400,
                               diff_step=1e-7)
        evaluations += int(result.nfev) + free * int(result.njev or 0)
        rms = float(np.sqrt(np.mean(result.fun ** 2)))
        if best is None or rms < best.rms:
            x = full(result.x)
            best = OutputErrorFit(A=float(x[0]), B=float(x[1]), mu=float(x[2]),
                                  theta0=float(x[3]), velocity0=float(x[4]), rms=rms,
                                  evaluations=0)
    assert best is not None
    return OutputErrorFit(A=best.A, B=best.B, mu=best.mu, theta0=best.theta0,
                          velocity0=best.velocity0, rms=best.rms, evaluations=evaluations)


# -- extended Kalman filter --------------------------------------------------------------

#: Below |B h| = 0.5 the propagators come from their series, 20 terms: the first neglected
#: term is below 0.5^20 / 20! < 1e-24 relative.
_SERIES_LIMIT = 0.5
_SERIES_TERMS = 20
#: Prior mean of (A rad/(s^2 V), B 1/s, mu rad/s^2): the closed loop's initial guesses
#: A0 = B0 = 1, and no friction.
EKF_PRIOR_MEAN = (1.0, 1.0, 0.0)
#: Prior deviation of (A, B, mu) in their units: ten times the largest value of any motor
#: benchmarked (the fast one, A = 250, B = 40, mu = 80), so that the prior is diffuse on
#: every motor and the estimates are the data's.
EKF_PRIOR_STD = (2500.0, 400.0, 800.0)


@dataclass(frozen=True)
class KalmanTrack(ParameterTrack):
    """Estimates of :func:`extended_kalman_filter` after every sample.

    Attributes
    ----------
    velocity : ndarray
        Filtered velocity, rad/s.
    deviation : ndarray
        n x 5: square roots of the diagonal of the filter's covariance of (theta rad,
        theta' rad/s, A, B, mu) after every sample.

    """

    velocity: FloatArray
    deviation: FloatArray


def _series_functions(z: float) -> Tuple[float, float, float, float]:
    """Return g1, g2, q1, q2 at z = B t (see :func:`_segment`); any sign of z.

    ``g1 = (1 - e^-z) / z``, ``g2 = (z - 1 + e^-z) / z^2``, ``q1 = (1 - e^-z (1 + z)) / z^2``
    and ``q2 = q1 - (2 - e^-z (z^2 + 2 z + 2)) / z^3``, summed as the series
    ``sum_k (-z)^k / k!`` times ``1 / (k + 1)``, ``1 / ((k + 1)(k + 2))``, ``1 / (k + 2)``
    and ``1 / ((k + 2)(k + 3))`` below :data:`_SERIES_LIMIT` (no cancellation as B -> 0).
    """
    if abs(z) < _SERIES_LIMIT:
        g1 = g2 = q1 = q2 = 0.0
        power = 1.0
        for k in range(_SERIES_TERMS):
            g1 += power / (k + 1)
            g2 += power / ((k + 1) * (k + 2))
            q1 += power / (k + 2)
            q2 += power / ((k + 2) * (k + 3))
            power *= -z / (k + 1)
        return g1, g2, q1, q2
    decay = math.exp(-z)
    q1 = (1.0 - decay * (1.0 + z)) / (z * z)
    return (-math.expm1(-z) / z, (z + math.expm1(-z)) / (z * z), q1,
            q1 - (2.0 - decay * (z * z + 2.0 * z + 2.0)) / z ** 3)


def _segment(velocity: float, accel: float, viscous: float, duration: float
             ) -> Tuple[float, float, FloatArray, FloatArray]:
    """Return the exact motion over ``duration`` of ``v' = a - B v`` and its derivatives.

    Returns
    -------
    travel, velocity : float
        ``x(t) - x(0) = v0 phi1 + a phi2``, rad, and ``v(t) = v0 e + a phi1``, rad/s, with
        ``e = exp(-B t)``, ``phi1 = t g1(B t)``, ``phi2 = t^2 g2(B t)``.
    d_travel, d_velocity : ndarray
        Their derivatives with respect to (v0, a, B), using ``de/dB = -t e``,
        ``dphi1/dB = -int_0^t s exp(-B s) ds = -t^2 q1(B t)`` and
        ``dphi2/dB = -int_0^t s (t - s) exp(-B s) ds = -t^3 q2(B t)``.
    """
    t = duration
    z = viscous * t
    g1, g2, q1, q2 = _series_functions(z)
    decay = math.exp(-z)
    phi1, phi2 = t * g1, t * t * g2
    d_phi1, d_phi2 = -t * t * q1, -t ** 3 * q2
    return (velocity * phi1 + accel * phi2, velocity * decay + accel * phi1,
            np.array([phi1, phi2, velocity * d_phi1 + accel * d_phi2]),
            np.array([decay, phi1, -velocity * t * decay + accel * d_phi1]))


def _stop_step(state: FloatArray, voltage: float,
               h: float) -> Optional[Tuple[float, float, FloatArray]]:
    """Return the step of the mean if it stops inside the interval, with its Jacobian.

    Parameters
    ----------
    state : ndarray
        (theta rad, theta' rad/s != 0, A, B, mu) at the start of the interval.
    voltage : float
        Voltage held over the interval, V.
    h : float
        Interval, s.

    Returns
    -------
    (position, velocity, jacobian) or None
        None if, under ``a = A V - mu sign(theta')``, the velocity does not reach zero
        within the interval. Otherwise ``dc_motor_sim.DCMotor.step`` with the parameters of
        ``state``: the stop at ``tau``, then stiction or breakaway for the rest of the
        interval; the 2 x 5 Jacobian of (position, velocity) on that branch.

    Notes
    -----
    ``v(tau) = 0`` defines tau, so ``dtau = -dv / a`` (``dv/dt = a`` at the stop), and the
    position at the stop has ``dx_stop = dtravel`` at fixed tau (``dx/dt = v(tau) = 0``). At
    rest the motor sticks while ``|A V| <= mu``: position fixed and velocity exactly 0
    whatever the state, a zero row; otherwise it breaks away with the sign of ``A V`` for
    ``h - tau``.
    """
    theta, velocity, gain, viscous, friction = (float(x) for x in state)
    drive = gain * voltage
    sign = math.copysign(1.0, velocity)
    accel = drive - friction * sign
    if accel * sign >= 0.0:
        return None
    ratio = viscous * abs(velocity) / abs(accel)
    if ratio <= -1.0:
        return None
    tau = math.log1p(ratio) / viscous if ratio != 0.0 else abs(velocity / accel)
    if tau >= h:
        return None
    jacobian = np.zeros((2, 5))
    jacobian[0, 0] = 1.0
    d_accel = np.array([0.0, 0.0, voltage, 0.0, -sign])
    travel, _, d_travel, d_end = _segment(velocity, accel, viscous, tau)
    d_velocity = d_end[1] * d_accel
    d_velocity[1] += d_end[0]
    d_velocity[3] += d_end[2]
    d_remaining = d_velocity / accel  # d(h - tau) = -dtau
    jacobian[0] += d_travel[1] * d_accel
    jacobian[0, 1] += d_travel[0]
    jacobian[0, 3] += d_travel[2]
    end = 0.0
    if abs(drive) > friction:
        away = math.copysign(1.0, drive)
        accel_away = drive - friction * away
        d_away = np.array([0.0, 0.0, voltage, 0.0, -away])
        extra, end, d_extra, d_end_away = _segment(0.0, accel_away, viscous, h - tau)
        for row, partial, rate in ((0, d_extra, end),
                                   (1, d_end_away, accel_away - viscous * end)):
            jacobian[row] += partial[1] * d_away + rate * d_remaining
            jacobian[row, 3] += partial[2]
        travel += extra
    return theta + travel, end, jacobian


def _predict(mean: FloatArray, cov: FloatArray, voltage: float,
             h: float) -> Tuple[float, float, FloatArray, FloatArray]:
    """Return the predicted position, velocity, their Jacobian (2 x 5) and added covariance.

    See :func:`extended_kalman_filter` (Notes) for the derivation.
    """
    velocity, gain, viscous, friction = (float(x) for x in mean[1:])
    velocity_std = math.sqrt(max(float(cov[1, 1]), 0.0))
    drive = gain * voltage
    if velocity != 0.0 and velocity_std < abs(drive - math.copysign(friction, velocity)) * h:
        stop = _stop_step(mean, voltage, h)
        if stop is not None:
            return stop[0], stop[1], stop[2], np.zeros((2, 2))
    d_accel = np.array([0.0, 0.0, voltage, 0.0, 0.0])
    if velocity_std > 0.0:
        u = velocity / (math.sqrt(2.0) * velocity_std)
        sign = math.erf(u)
        slope = math.sqrt(2.0 / math.pi) / velocity_std * math.exp(-u * u)
    elif velocity != 0.0:
        sign, slope = math.copysign(1.0, velocity), 0.0
    elif abs(drive) > friction:
        # Known to be at rest (the first sample): breakaway in the direction of the drive.
        sign, slope = math.copysign(1.0, drive), 0.0
    else:
        # Known to be at rest and stuck: the friction balances the drive, a = 0.
        sign, slope = (drive / friction if friction > 0.0 else 0.0), 0.0
        d_accel[2] = 0.0
    accel = drive - friction * sign
    travel, end, d_travel, d_end = _segment(velocity, accel, viscous, h)
    d_accel[1] = -friction * slope
    d_accel[4] = -sign if d_accel[2] else 0.0
    jacobian = np.zeros((2, 5))
    for row, partial in ((0, d_travel), (1, d_end)):
        jacobian[row] = partial[1] * d_accel
        jacobian[row, 1] += partial[0]
        jacobian[row, 3] += partial[2]
    jacobian[0, 0] += 1.0
    # The friction's variance that its linearization leaves, through the voltage's path.
    residual = (max(1.0 - sign * sign - (slope * velocity_std) ** 2, 0.0)
                if velocity_std > 0.0 else 0.0)
    spread = friction * np.array([d_travel[1], d_end[1]])
    added = residual * np.outer(spread, spread)
    # The product B theta': its exact Gaussian mean and variance to first order in h.
    coupling = np.array([-h * h / 2.0, -h])
    travel += coupling[0] * cov[1, 3]
    end += coupling[1] * cov[1, 3]
    added += (cov[1, 1] * cov[3, 3] + cov[1, 3] ** 2) * np.outer(coupling, coupling)
    return float(mean[0]) + travel, end, jacobian, added


def extended_kalman_filter(position: FloatArray, voltage: FloatArray, sample_time: float,
                           measurement_std: float,
                           prior_mean: Sequence[float] = EKF_PRIOR_MEAN,
                           prior_std: Sequence[float] = EKF_PRIOR_STD) -> KalmanTrack:
    """Identify A, B, mu with an extended Kalman filter on (theta, theta', A, B, mu).

    Parameters
    ----------
    position : ndarray
        Measured positions at t_k = k h, rad.
    voltage : ndarray
        Voltage held over the interval ending at each sample, V.
    sample_time : float
        h, s.
    measurement_std : float
        Deviation of the position measurement, rad, > 0: the encoder's noise, or a count
        over sqrt(12) for a quantizing encoder.
    prior_mean, prior_std : sequence of float
        Prior of (A, B, mu) in their units (:data:`EKF_PRIOR_MEAN`, :data:`EKF_PRIOR_STD`).

    Returns
    -------
    KalmanTrack
        A, B, mu, the velocity and the deviations after every sample (``rows``: samples
        used).

    Raises
    ------
    ValueError
        If ``measurement_std`` is not finite and positive.

    Notes
    -----
    The state is ``(theta, theta', A, B, mu)``; A, B, mu are constant. The measurement is
    ``y_k = theta_k + n_k`` with ``R = measurement_std^2``; the update is the scalar Kalman
    update in Joseph form (the covariance stays symmetric and positive semi-definite).

    Prediction (:func:`_predict`): with the friction term held over the interval like the
    voltage, the sampled model is exact: ``theta' (t) = e theta' + phi1 a`` and ``theta(t) =
    theta + phi1 theta' + phi2 a``, ``a = A V - mu s`` (:func:`_segment`, the same exact ZOH
    step as ``DCMotor``). At 1 kHz this matters: Euler's step is off by ``B h / 2``, 0.75 %
    on the paper's motor, more than the 1 % race allows on the fast one. The Jacobian is
    analytic, B included.

    Friction sign: ``sign(theta')`` is not differentiable and its value is uncertain exactly
    where it matters, near a start, a stop or a reversal. It is replaced by its expectation
    under the filter's Gaussian, ``s = E[sign theta'] = erf(m / (sqrt(2) sigma))`` with m,
    sigma the filtered velocity and its deviation, whose derivative
    ``ds/dm = sqrt(2 / pi) / sigma exp(-m^2 / (2 sigma^2))`` enters the Jacobian (statistical
    linearization); the variance that the linear term leaves, ``mu^2 (1 - s^2 - (sigma
    ds/dm)^2)``, is added through the voltage's path (``phi2``, ``phi1``). A well-determined
    velocity gives the exact sign; an uncertain one less friction and a larger covariance.
    Where the mean itself stops inside the interval (its velocity reaches zero under
    ``a = A V - mu sign(m)``) and the velocity is known to better than the change of one
    interval (``sigma < |a| h``: the data have located the stop to within a sample; an
    uncertain stop is left to the expectation), the motor's own rule applies
    (:func:`_stop_step`): the stop, then stiction, with the velocity exactly 0 and its
    variance 0 (a stuck motor's velocity is known), or breakaway; at rest the stiction rule
    with the current estimates decides when it breaks away. Without the rule a stuck motor
    is a velocity that chatters around zero in the filter, and on the fast motor's closed
    loop the filter does not get within 1 %, noise-free or not. Without the condition on
    sigma the noisy start can stop the filter on a wild first estimate and hold it there.
    The sign of the mean everywhere instead (with that rule) lets the update flip the sign
    on noise at the start and locks the filter on a wrong branch, tens of percent off while
    its own deviations of A and B say a fraction of a percent.

    Viscous term: ``B theta'`` is a product of two uncertain states; over one interval it
    moves ``(theta, theta')`` by ``-(h^2 / 2, h) B theta'``. For Gaussian B, theta' the exact
    mean of the product is ``m_B m_v + P_Bv`` and its variance beyond the linear terms
    ``P_BB P_vv + P_Bv^2``; both are added (the second-order filter's correction, to first
    order in h). Without it the first, wild estimates of B under the diffuse prior set the
    linearization, the deviations fall below the errors, and on some of the paper's noisy
    open-loop runs A, B and mu never stay within 1 %.

    Process noise: none other than those two terms. The discretization is exact and the
    parameters are constant, so a random walk on them models nothing in the data: at 0.3 %
    to 3 % of the estimates per sqrt(s) it delays the 1 % times on the paper's noisy runs,
    and it does not undo the lock of the sign of the mean (above).

    What is left is the weakness of any EKF here: the information of the first samples is
    taken at the linearization of the diffuse prior's first estimates and never revised, so
    on the paper's noisy closed loop its errors exceed its own deviations severalfold
    (``./scripts/bench`` prints its errors beside the algebraic estimator's).

    Initial state: the motor starts at rest, ``theta'(0) = 0`` known (variance 0), and
    ``theta(0)`` is the first measurement (variance R). While the velocity is known to be 0
    (only over the first interval) the stiction rule gives the sign: that of ``A V`` if
    ``|A V| > mu``, else the friction balances the drive and the motor stays at rest.

    """
    h = float(sample_time)
    measured = np.asarray(position, dtype=float)
    held = np.asarray(voltage, dtype=float)
    variance = float(measurement_std) ** 2
    if not (math.isfinite(variance) and variance > 0.0):
        raise ValueError(f'measurement_std must be finite and > 0 [rad], got '
                         f'{measurement_std!r}')
    n = measured.size
    mean = np.array([measured[0], 0.0, *(float(v) for v in prior_mean)])
    cov = np.diag([variance, 0.0, *(float(s) ** 2 for s in prior_std)])
    means = np.full((n, 5), np.nan)
    deviations = np.full((n, 5), np.nan)
    means[0] = mean
    deviations[0] = np.sqrt(np.diag(cov))
    transition = np.eye(5)
    identity = np.eye(5)
    for k in range(1, n):
        mean[0], mean[1], transition[:2], added = _predict(mean, cov, float(held[k]), h)
        cov = transition @ cov @ transition.T
        cov[:2, :2] += added
        gain = cov[:, 0] / (cov[0, 0] + variance)
        mean = mean + gain * (measured[k] - mean[0])
        update = identity.copy()
        update[:, 0] -= gain
        cov = update @ cov @ update.T + variance * np.outer(gain, gain)
        cov = 0.5 * (cov + cov.T)
        means[k] = mean
        deviations[k] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return KalmanTrack(A=means[:, 2].copy(), B=means[:, 3].copy(), mu=means[:, 4].copy(),
                       rows=np.arange(1, n + 1, dtype=np.int64),
                       velocity=means[:, 1].copy(), deviation=deviations)
