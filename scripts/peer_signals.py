"""Signals the peers of the algebraic estimator share: differentiators, the direction of motion.

Pure numpy and scipy (``scripts/peers.py`` says what the peers are and what data they take):
backward differences and Savitzky-Golay differentiators of the sampled position, and the
direction of motion decided from a least-squares slope against the position noise, as the
algebraic estimator decides it.
"""

import math
from typing import Optional, Tuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from scipy.signal import savgol_coeffs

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


def causal_filter(signal: FloatArray, weights_newest_first: FloatArray) -> FloatArray:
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
    velocity = causal_filter(position, backward_difference_weights(1, accuracy) / h)
    acceleration = causal_filter(position, backward_difference_weights(2, accuracy) / h ** 2)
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
        out.append(causal_filter(position, np.asarray(coeffs[::-1], dtype=float)))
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


def steady_direction(direction: IntArray, before: int, after: int = 1,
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
