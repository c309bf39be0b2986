"""Pooling independent windows' estimates when the model error, not the noise, sets the error.

Pure numpy. Disjoint identification windows give independent estimates x_i of (A, B), each
with its own error covariance V_i. Where the model holds, V_i is the noise's and the windows'
normal equations add (the generalized least-squares estimate of all of them). Where it does
not, each window carries a model error of its own that depends on what excited it, and the
windows scatter beyond their V_i: the random-effects model x_i = x + b_i + e_i, with
cov(e_i) = V_i and cov(b_i) = T, the between-window covariance, estimated from the scatter
itself (``docs/derivation.md``, section 9).
"""

from typing import Sequence, Tuple

import numpy as np

from .kernels import FloatArray

#: Fixed-point iterations of the between-window covariance: each is a weighted mean of the
#: windows' excess scatter; the weights change little after the first few.
ITERATIONS = 20


def pool_windows(estimates: Sequence[FloatArray], covariances: Sequence[FloatArray]
                 ) -> Tuple[FloatArray, FloatArray, FloatArray]:
    """Return the random-effects estimate, its covariance and the between-window covariance.

    Parameters
    ----------
    estimates : sequence of ndarray, shape (2,)
        Each window's (A, B), rad/(s^2 V) and 1/s.
    covariances : sequence of ndarray, shape (2, 2)
        Each window's own error covariance V_i (positive definite), same units squared.

    Returns
    -------
    (mean, covariance, between)
        The estimate weighted by (V_i + T)^-1, its covariance (sum of the weights)^-1, and
        T. With one window, that window and T = 0.

    Notes
    -----
    T is the moment estimate of the scatter beyond the windows' own errors, the mean of
    r_i r_i^T - V_i (r_i = x_i - mean) times k / (k - 1) for the one degree of freedom the
    mean takes, clipped to be positive semi-definite, over the k windows weighted by
    det(V_i + T)^(-1/2) (a window's precision in both parameters at once, the same in any
    units), iterated from T = 0. Where the windows agree within their own errors T is about
    0 and the estimate the inverse-covariance mean; where the model error dominates, all
    windows of comparable length weigh alike and the covariance is about T / k, the empirical
    covariance of the windows' estimates over their number.
    """
    xs = np.asarray(estimates, dtype=float).reshape(-1, 2)
    vs = np.asarray(covariances, dtype=float).reshape(-1, 2, 2)
    count = xs.shape[0]
    between = np.zeros((2, 2))
    if count == 0:
        raise ValueError('pool_windows needs at least one window')
    if count == 1:
        return xs[0].copy(), vs[0].copy(), between
    for _ in range(ITERATIONS):
        total = vs + between
        mean, _ = _weighted(xs, total)
        residual = xs - mean
        excess = np.einsum('ki,kj->kij', residual, residual) - vs
        omega = 1.0 / np.sqrt(np.maximum(np.linalg.det(total), 1e-300))
        moment = np.einsum('k,kij->ij', omega, excess) / omega.sum() * count / (count - 1)
        values, vectors = np.linalg.eigh(0.5 * (moment + moment.T))
        updated = (vectors * np.maximum(values, 0.0)) @ vectors.T
        if np.allclose(updated, between, rtol=1e-6, atol=0.0):
            between = updated
            break
        between = updated
    mean, covariance = _weighted(xs, vs + between)
    return mean, covariance, between


def _weighted(xs: FloatArray, total: FloatArray) -> Tuple[FloatArray, FloatArray]:
    """Inverse-covariance mean of ``xs`` under covariances ``total``, and its covariance."""
    weights = np.linalg.inv(total)
    covariance = np.linalg.inv(weights.sum(axis=0))
    return covariance @ np.einsum('kij,kj->i', weights, xs), covariance
