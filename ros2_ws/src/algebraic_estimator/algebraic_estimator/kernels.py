"""Polynomial kernels and exact quadrature constants of the algebraic identifier.

Pure numpy, no state. The derivation these constants implement is in
``docs/derivation.md``; in short, for the model

    theta'' + B theta' + Gamma = A V        (Gamma constant on the window)

the Laplace-domain manipulation of the paper (multiply by s, differentiate three times with
respect to s, multiply by s^-N) is, in the time domain, the weighted integral identity

    B int_0^t phi' theta + A int_0^t phi V = int_0^t phi'' theta

with phi = w', w(tau) = tau^3 (t - tau)^(N - 1). For N >= 4 the identity holds with no
evaluation of theta at a single instant (the weights and their first derivative vanish at both
ends), which is what makes it robust to measurement noise.
"""

from math import comb
from typing import Sequence

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def weight_monomials(rows: Sequence[int], derivative: int, degree: int) -> FloatArray:
    """Return the monomial coefficients of d^derivative/dtau^derivative of w_N at t = 1.

    Parameters
    ----------
    rows : sequence of int
        The orders N of the weights w_N(tau) = tau^3 (t - tau)^(N - 1).
    derivative : int
        How many times w_N is differentiated with respect to tau (1 gives phi).
    degree : int
        Highest monomial kept; rows are padded with zeros up to it.

    Returns
    -------
    ndarray, shape (len(rows), degree + 1)
        c[r, j] such that the coefficient of tau^j is c[r, j] t^(N + 2 - derivative - j):
        every kernel is a homogeneous polynomial in (tau, t).

    """
    out = np.zeros((len(rows), degree + 1))
    for r, order in enumerate(rows):
        # w = sum_m C(N-1, m) (-1)^m tau^(m+3) t^(N-1-m)
        coeffs = np.zeros(order + 3)
        for m in range(order):
            coeffs[m + 3] = comb(order - 1, m) * (-1.0) ** m
        poly = np.polynomial.polynomial.polyder(coeffs, derivative) if derivative else coeffs
        out[r, :min(len(poly), degree + 1)] = poly[:degree + 1]
    return out


def homogeneous_degree(order: int, derivative: int) -> int:
    """Return the total degree in (tau, t) of d^derivative w_N / dtau^derivative."""
    return order + 2 - derivative


def kernel_gram(rows: Sequence[int], deriv_a: int, deriv_b: int) -> FloatArray:
    """Return G[r, s] = int_0^1 w_r^(deriv_a)(tau) w_s^(deriv_b)(tau) dtau at t = 1.

    At another t the integral is G[r, s] t^(deg_a + deg_b + 1) by homogeneity.
    """
    poly = np.polynomial.polynomial
    n_deg = max(rows) + 3
    ka = weight_monomials(rows, deriv_a, n_deg)
    kb = weight_monomials(rows, deriv_b, n_deg)
    out = np.zeros((len(rows), len(rows)))
    for r in range(len(rows)):
        for s in range(len(rows)):
            prod = poly.polyint(poly.polymul(ka[r], kb[s]))
            out[r, s] = poly.polyval(1.0, prod)
    return out


def lagrange_interval_weights(nodes: Sequence[float], degree: int) -> FloatArray:
    """Return W[i, m] = int_0^1 u^i L_m(u) du for the Lagrange basis on ``nodes``.

    ``nodes`` are sample positions in units of the sample time, relative to the start of the
    interval [0, 1] that is integrated. W @ f(nodes) is then the exact integral of u^i times
    the interpolating polynomial of f.
    """
    poly = np.polynomial.polynomial
    nodes_arr = np.asarray(nodes, dtype=float)
    out = np.zeros((degree + 1, nodes_arr.size))
    for m, node in enumerate(nodes_arr):
        others = np.delete(nodes_arr, m)
        basis = poly.polyfromroots(others) / np.prod(node - others)
        for i in range(degree + 1):
            prim = poly.polyint(poly.polymul(basis, [0.0] * i + [1.0]))
            out[i, m] = poly.polyval(1.0, prim) - poly.polyval(0.0, prim)
    return out


def binomial_matrix(degree: int) -> FloatArray:
    """Return C[j, i] = binom(j, i) for 0 <= i <= j <= degree (zero above the diagonal)."""
    out = np.zeros((degree + 1, degree + 1))
    for j in range(degree + 1):
        for i in range(j + 1):
            out[j, i] = comb(j, i)
    return out
