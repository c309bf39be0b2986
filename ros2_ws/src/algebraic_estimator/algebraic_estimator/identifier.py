"""Streaming expanding-window algebraic identification of A and B (and the friction Gamma).

Pure numpy. One :class:`ParameterIdentifier` holds the running moments of one identification
window; adding a sample costs the same at any window length (a few small matrix-vector
products), and solving for the parameters costs a small generalized least-squares problem.
The identity, its discretization and the error analysis are derived in ``docs/derivation.md``.

Two implementations of the same arithmetic: the default one batches the small products into
a few numpy calls and solves the 4-row generalized least-squares problem in plain floats (a
Cholesky factor of the rows' noise correlation and a Gram-Schmidt step on the two columns);
``reference=True`` keeps the plain formulation (each product on its own, the eigenvalue
decomposition and ``lstsq``), which the tests run beside it on the same samples.
"""

from collections import deque
import math
import operator
from typing import Deque, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import kernels
from .kernels import (
    binomial_matrix,
    FloatArray,
    homogeneous_degree,
    lagrange_interval_weights,
)
from .window_solution import filled, IdentifierSolution, WindowInformation

#: Orders N of the weights w_N = tau^3 (t - tau)^(N - 1) used as rows (all free of point
#: evaluations of theta); more than two rows in generalized least squares avoid the isolated
#: instants at which any 2x2 choice is singular (docs/background.md, section 3).
DEFAULT_ROWS: Tuple[int, ...] = (4, 5, 6, 7)
#: Order of the weight used for the friction Gamma (its integral does not vanish).
GAMMA_ROW = 5
#: Degree of the local Lagrange interpolation of theta between samples.
DEFAULT_INTERPOLATION_ORDER = 5
# The Lagrange interval weights by (degree, nodes), shared by every identifier of the process
# (a pure function of both; order + 1 sets of nodes): they cost about 14 ms of CPU, once per
# process instead of once per core, and the first identifier of the process builds them, so
# that none of it falls on a sample.
_WEIGHTS: Dict[Tuple[int, Tuple[int, ...]], FloatArray] = {}
# The kernels' monomials and Gram matrices by their arguments, shared in the same way: about
# 10 ms of numpy's polynomial routines per identifier, which a core built when the period
# is known from the stamps (StampedEstimator) would spend on the sample of that decision.
_KERNELS: Dict[Tuple[str, Tuple[int, ...], int, int], FloatArray] = {}


def _kernel(kind: str, rows: Tuple[int, ...], first: int, second: int) -> FloatArray:
    """Return ``weight_monomials(rows, first, second)`` or ``kernel_gram(...)``, cached.

    ``kind`` is 'monomials' or 'gram'; the arrays returned are read-only (shared).
    """
    key = (kind, rows, first, second)
    value = _KERNELS.get(key)
    if value is None:
        build = kernels.weight_monomials if kind == 'monomials' else kernels.kernel_gram
        value = build(rows, first, second)
        value.flags.writeable = False
        _KERNELS[key] = value
    return value


class ParameterIdentifier:
    """Running moments of one expanding identification window.

    Parameters
    ----------
    sample_time : float
        Sampling period h, s. Samples are assumed uniformly spaced by h.
    rows : sequence of int
        Orders N >= 4 of the weights that give the rows of the linear system.
    interpolation_order : int
        Degree p of the Lagrange interpolation of theta on each interval (p + 1 samples).
    reference : bool
        Use the plain formulation (module docstring) instead of the batched one.

    Notes
    -----
    Between samples the voltage is held, so theta'' jumps by A dV at every sample: theta is not
    smooth across samples and a polynomial quadrature of its moments is only first-order
    accurate there. The signal theta - A Omega2 + A B Omega3, with Omega_n the exact n-fold
    integral of the held voltage, is smooth up to its fourth derivative; interpolating that
    signal instead adds to each moment of theta a correction A (E2 - B E3), where E_n is the
    quadrature error of the moments of Omega_n, which is known exactly. This is what makes the
    identifier exact to about 1e-6 on noise-free closed-loop data with a rail-to-rail voltage.

    """

    def __init__(
        self,
        sample_time: float,
        rows: Sequence[int] = DEFAULT_ROWS,
        interpolation_order: int = DEFAULT_INTERPOLATION_ORDER,
        reference: bool = False,
    ) -> None:
        if not sample_time > 0.0:
            raise ValueError(f'sample_time must be > 0 s, got {sample_time!r}')
        if min(rows) < 4:
            raise ValueError(f'rows must all be >= 4 (no point terms), got {tuple(rows)!r}')
        if interpolation_order < 1:
            raise ValueError(f'interpolation_order must be >= 1, got {interpolation_order!r}')
        self._h = float(sample_time)
        self._rows = tuple(int(r) for r in rows)
        self._order = int(interpolation_order)
        self._degree = max(max(self._rows), GAMMA_ROW) + 2
        deg = self._degree
        self._binom = binomial_matrix(deg)
        # Kernels as monomials at t = 1: phi = w', phi' = w'', phi'' = w'''.
        self._k_phi = _kernel('monomials', self._rows, 1, deg)
        self._k_d1 = _kernel('monomials', self._rows, 2, deg)
        self._k_d2 = _kernel('monomials', self._rows, 3, deg)
        self._exp_phi = self._exponents(self._rows, 1)
        self._exp_d1 = self._exponents(self._rows, 2)
        self._exp_d2 = self._exponents(self._rows, 3)
        self._g22 = _kernel('gram', self._rows, 2, 2)
        self._g23 = _kernel('gram', self._rows, 2, 3)
        self._g33 = _kernel('gram', self._rows, 3, 3)
        n_rows = np.array(self._rows, dtype=float)
        self._pow22 = (n_rows[:, None] + n_rows[None, :]) + 1.0
        self._pow23 = (n_rows[:, None] + n_rows[None, :] - 1.0) + 1.0
        self._pow33 = (n_rows[:, None] + n_rows[None, :] - 2.0) + 1.0
        # The friction row: w itself (its integral does not vanish).
        grow = (GAMMA_ROW,)
        self._kg_w = _kernel('monomials', grow, 0, deg)[0]
        self._kg_d1 = _kernel('monomials', grow, 1, deg)[0]
        self._kg_d2 = _kernel('monomials', grow, 2, deg)[0]
        self._expg_w = self._exponents(grow, 0)[0]
        self._expg_d1 = self._exponents(grow, 1)[0]
        self._expg_d2 = self._exponents(grow, 2)[0]
        self._g_int_w = float(np.sum(self._kg_w / (np.arange(deg + 1) + 1.0)))
        self._gram_g = (
            _kernel('gram', grow, 1, 1)[0, 0], _kernel('gram', grow, 1, 2)[0, 0],
            _kernel('gram', grow, 2, 2)[0, 0])
        self._steady_nodes = tuple(range(-(self._order - 1), 2))
        # The first window's stencils (its delayed start, then the steady one), built here
        # rather than on the sample that fills the first stencil.
        for i in range(1, self._order + 1):
            self._weights(tuple(m - (i - 1) for m in range(self._order + 1)))
        self._weights(self._steady_nodes)
        self._inv_ip1 = 1.0 / (np.arange(deg + 1) + 1.0)
        self._inv_ip2 = 1.0 / (np.arange(deg + 1) + 2.0)
        self._inv_ip3 = 1.0 / (np.arange(deg + 1) + 3.0)
        self._inv_ip4 = 1.0 / (np.arange(deg + 1) + 4.0)
        self._hpow = self._h ** (np.arange(deg + 1) + 1.0)
        self._index_diff = np.subtract.outer(np.arange(deg + 1), np.arange(deg + 1))
        self._reference = bool(reference)
        self._init_batched()
        self.restart(0.0)

    def _init_batched(self) -> None:
        """Constants of the batched products (``information``, ``_accumulate``)."""
        deg = self._degree
        # Every kernel coefficient is K[r, j] t^(D_r - j) (homogeneous of degree D_r): the
        # moments scaled by t^-j go through one constant matrix, and row r is then scaled by
        # t^D_r. Rows: phi, phi', phi'' of each row order, then w, w', w'' of GAMMA_ROW.
        self._kernels = np.vstack((self._k_phi, self._k_d1, self._k_d2, self._kg_w[None, :],
                                   self._kg_d1[None, :], self._kg_d2[None, :]))
        self._row_degrees: List[int] = (
            [homogeneous_degree(r, 1) for r in self._rows]
            + [homogeneous_degree(r, 2) for r in self._rows]
            + [homogeneous_degree(r, 3) for r in self._rows]
            + [homogeneous_degree(GAMMA_ROW, d) for d in (0, 1, 2)])
        self._monomials = np.arange(deg + 1, dtype=float)
        # The rows' noise covariance is h t^(N_r + N_s - 1) S_rs(z) with z = B t:
        # S = g33 - z (g23 + g23') + z^2 g22 (docs/derivation.md, section 3).
        # Its lower triangle row by row, (0, 0), (1, 0), (1, 1), (2, 0), ...
        count = len(self._rows)
        self._corr_terms = [(float(self._g33[r, c]), float(self._g23[r, c] + self._g23[c, r]),
                             float(self._g22[r, c]))
                            for r in range(count) for c in range(r + 1)]
        # Per row: the degrees of its phi, phi', phi'' kernels, and the exponent of t in its
        # noise variance h t^(2 N - 1).
        self._row_terms = [
            (self._row_degrees[r], self._row_degrees[count + r], self._row_degrees[2 * count + r],
             2.0 * float(order) - 1.0) for r, order in enumerate(self._rows)]
        # One product gives an interval's local integrals int_0^1 u^i f du of theta and of
        # the held-voltage corrections: the steady stencil's Lagrange weights for the p + 1
        # samples, then the exact integrals of Omega_2, Omega_3 and V over the interval,
        # 1/(i+1), 1/(i+2), 1/(i+3) and 1/(i+4) for monomial i (see _accumulate).
        self._local_basis = np.vstack((
            self._weights(self._steady_nodes).T, self._inv_ip1, self._inv_ip2, self._inv_ip3,
            self._inv_ip4))
        self._stencil_zeros = [0.0] * (self._order + 1)
        # The shift of an interval's local integrals to the window's moments is
        # binom(j, i) t0^(j - i) h^(i + 1) on and below the diagonal: the binomials are 0
        # above it, where the exponent is clipped to 0 (so t0^0 = 1 times 0).
        self._lower_index = np.maximum(self._index_diff, 0).astype(float)
        self._binom_hpow = self._binom * self._hpow[None, :]

    def _exponents(self, rows: Sequence[int], derivative: int) -> FloatArray:
        out = np.zeros((len(rows), self._degree + 1))
        for r, order in enumerate(rows):
            out[r] = homogeneous_degree(order, derivative) - np.arange(self._degree + 1)
        return np.maximum(out, 0.0)

    @property
    def sample_time(self) -> float:
        """Sampling period, s."""
        return self._h

    @property
    def duration(self) -> float:
        """Length of the window accumulated so far, s."""
        return self._n * self._h

    @property
    def samples(self) -> int:
        """Number of intervals accumulated so far."""
        return self._n

    def restart(self, theta0: float) -> None:
        """Start a new window whose origin is a sample with position ``theta0`` (rad)."""
        deg = self._degree
        self._theta_ref = float(theta0)
        self._n = 0
        # Columns: the moments of theta and of V, and the held-voltage corrections of the
        # moments of Omega_2 and Omega_3 (views below, so that both implementations share them).
        self._moments = np.zeros((deg + 1, 4))
        self._m_theta = self._moments[:, 0]
        self._m_volt = self._moments[:, 1]
        self._c2 = self._moments[:, 2]
        self._c3 = self._moments[:, 3]
        self._omega = [0.0, 0.0, 0.0]
        size = self._order + 1
        self._theta_buf: Deque[float] = deque([0.0], maxlen=size)
        self._om2_buf: Deque[float] = deque([0.0], maxlen=size)
        self._om3_buf: Deque[float] = deque([0.0], maxlen=size)
        self._intervals: Deque[Tuple[float, float, float, float]] = deque(maxlen=self._order)

    def add(self, theta: float, voltage: float) -> None:
        """Add the next sample: position at its time (rad), voltage held over the interval (V)."""
        h = self._h
        om1, om2, om3 = self._omega
        self._intervals.append((om1, om2, om3, voltage))
        om3 = om3 + om2 * h + om1 * h * h / 2.0 + voltage * h ** 3 / 6.0
        om2 = om2 + om1 * h + voltage * h * h / 2.0
        om1 = om1 + voltage * h
        self._omega = [om1, om2, om3]
        self._theta_buf.append(theta - self._theta_ref)
        self._om2_buf.append(om2)
        self._om3_buf.append(om3)
        self._n += 1
        p = self._order
        if self._n < p:
            return
        if not self._reference and self._n > p:
            self._accumulate_batched(self._n, self._intervals[-1])
            return
        theta_s = np.array(self._theta_buf)
        om2_s = np.array(self._om2_buf)
        om3_s = np.array(self._om3_buf)
        if self._n == p:
            # Delayed start: the first p intervals wait for p + 1 samples, then all use the
            # stencil of samples 0..p, so that every interval is integrated to full order.
            for i in range(1, p + 1):
                nodes = tuple(m - (i - 1) for m in range(p + 1))
                self._accumulate(i, nodes, theta_s, om2_s, om3_s, self._intervals[i - 1])
        else:
            self._accumulate(self._n, self._steady_nodes, theta_s, om2_s, om3_s,
                             self._intervals[-1])

    def _weights(self, nodes: Tuple[int, ...]) -> FloatArray:
        weights = _WEIGHTS.get((self._degree, nodes))
        if weights is None:
            weights = lagrange_interval_weights([float(x) for x in nodes], self._degree)
            weights.flags.writeable = False
            _WEIGHTS[(self._degree, nodes)] = weights
        return weights

    def _accumulate(self, interval: int, nodes: Tuple[int, ...], theta_s: FloatArray,
                    om2_s: FloatArray, om3_s: FloatArray,
                    record: Tuple[float, float, float, float]) -> None:
        h = self._h
        weights = self._weights(nodes)
        om1, om2, om3, volt = record
        # Exact integrals of u^i Omega_n(t0 + h u) over u in [0, 1].
        ex2 = om2 * self._inv_ip1 + om1 * h * self._inv_ip2 + volt * h * h / 2.0 * self._inv_ip3
        ex3 = (om3 * self._inv_ip1 + om2 * h * self._inv_ip2
               + om1 * h * h / 2.0 * self._inv_ip3 + volt * h ** 3 / 6.0 * self._inv_ip4)
        q_theta = weights @ theta_s
        e2 = ex2 - weights @ om2_s
        e3 = ex3 - weights @ om3_s
        # int_{t0}^{t0+h} tau^j f = sum_i binom(j, i) t0^(j-i) h^(i+1) int_0^1 u^i f.
        t0 = (interval - 1) * h
        t0_pow = np.where(self._index_diff >= 0,
                          t0 ** np.maximum(self._index_diff, 0), 0.0)
        shift = self._binom * t0_pow * self._hpow[None, :]
        self._m_theta += shift @ q_theta
        self._c2 += shift @ e2
        self._c3 += shift @ e3
        self._m_volt += volt * (shift @ self._inv_ip1)

    def _accumulate_batched(self, interval: int,
                            record: Tuple[float, float, float, float]) -> None:
        """Add one interval on the steady stencil: :meth:`_accumulate` in two products."""
        h = self._h
        om1, om2, om3, volt = record
        zeros = self._stencil_zeros
        # Rows: theta, V, the Omega_2 and Omega_3 corrections (exact integral less the
        # quadrature), as coefficients of the stencil's samples and of the exact integrals;
        # one flat list read by fromiter, which costs about half of an array of lists.
        rows = (list(self._theta_buf) + [0.0, 0.0, 0.0, 0.0]
                + zeros + [volt, 0.0, 0.0, 0.0]
                + [-x for x in self._om2_buf] + [om2, om1 * h, volt * h * h / 2.0, 0.0]
                + [-x for x in self._om3_buf] + [om3, om2 * h, om1 * h * h / 2.0,
                                                 volt * h ** 3 / 6.0])
        local = np.fromiter(rows, float, len(rows)).reshape(4, -1) @ self._local_basis
        t0 = (interval - 1) * h
        self._moments += (self._binom_hpow * t0 ** self._lower_index) @ local.T

    def information(self, b_guess: float) -> Optional[WindowInformation]:
        """Return the window's normal equations (per unit noise variance) at ``b_guess``.

        Parameters
        ----------
        b_guess : float
            Value of B (1/s) used in the small A*B correction term and in the rows' noise
            covariance.

        Returns
        -------
        WindowInformation or None
            None until the first ``interpolation_order`` intervals are in.

        """
        if self._n < self._order:
            return None
        if not self._reference:
            info = self._information_batched(b_guess)
            if info is not None:
                return info
        return self._information_reference(b_guess)

    def _information_reference(self, b_guess: float) -> Optional[WindowInformation]:
        t = self._n * self._h
        c_phi = self._k_phi * t ** self._exp_phi
        c_d1 = self._k_d1 * t ** self._exp_d1
        c_d2 = self._k_d2 * t ** self._exp_d2
        b_val = float(b_guess) if np.isfinite(b_guess) else 0.0
        col_a = (c_phi @ self._m_volt + b_val * (c_d1 @ self._c2 - b_val * (c_d1 @ self._c3))
                 - (c_d2 @ self._c2 - b_val * (c_d2 @ self._c3)))
        q_b = c_d1 @ self._m_theta
        rhs = c_d2 @ self._m_theta
        sigma = self._h * (self._g33 * t ** self._pow33
                           - b_val * (self._g23 * t ** self._pow23
                                      + (self._g23 * t ** self._pow23).T)
                           + b_val * b_val * self._g22 * t ** self._pow22)
        diag = np.sqrt(np.maximum(np.diagonal(sigma), 1e-300))
        inv_diag = 1.0 / diag
        scaled = np.empty((len(self._rows), 2))
        scaled[:, 0] = col_a * inv_diag
        scaled[:, 1] = q_b * inv_diag
        rhs_s = rhs * inv_diag
        # Pseudo-inverse of the rows' noise correlation: the kernels are nearly collinear, so
        # directions below 1e-10 of the largest eigenvalue carry no information.
        evals, evecs = np.linalg.eigh(sigma * np.outer(inv_diag, inv_diag))
        keep = evals > 1e-10 * evals[-1]
        root = np.sqrt(evals[keep])
        proj = evecs[:, keep].T
        white = (proj @ scaled) / root[:, None]
        white_rhs = (proj @ rhs_s) / root
        if not (np.all(np.isfinite(white)) and np.all(np.isfinite(white_rhs))):
            return None
        # The misfit of the window's own solution, from the residual itself (not from
        # |y|^2 - x'Nx, which cancels catastrophically on exact data).
        x_own, *_ = np.linalg.lstsq(white, white_rhs, rcond=None)
        residual = white_rhs - white @ x_own
        return WindowInformation(
            normal=white.T @ white, moment=white.T @ white_rhs,
            chi2=float(residual @ residual), dof=int(np.count_nonzero(keep)) - 2,
            duration=t, gamma_terms=self._gamma_terms(t))

    def _information_batched(self, b_guess: float) -> Optional[WindowInformation]:
        """:meth:`information` in plain floats; None where the plain formulation must decide.

        The rows' noise correlation is well conditioned (its eigenvalues span about 2500 at
        any B t), so its pseudo-inverse is its inverse and a Cholesky factor whitens the rows
        as the eigenvalue decomposition does. A tiny pivot, a degenerate column or a
        non-finite value is left to the plain formulation.
        """
        h = self._h
        t = self._n * h
        b_val = float(b_guess) if math.isfinite(b_guess) else 0.0
        scaled = self._moments * ((1.0 / t) ** self._monomials)[:, None]
        prod = (self._kernels @ scaled).tolist()
        powers = [t ** d for d in range(max(self._row_degrees) + 1)]
        deg = self._row_degrees
        count = len(self._rows)
        z = b_val * t
        zz = z * z
        corr = [g33 - z * g23 + zz * g22 for g33, g23, g22 in self._corr_terms]
        # Row by row: the row's three columns (the A column, the B column and the right-hand
        # side), the row of the Cholesky factor of the correlation (unit diagonal), and the
        # columns whitened by it.
        root: List[float] = []
        chol: List[List[float]] = []
        w_a: List[float] = []
        w_b: List[float] = []
        w_y: List[float] = []
        first = 0  # index of the row's first entry in the lower triangle
        for r, (phi, d1, d2, (deg_phi, deg_d1, deg_d2, exponent)) in enumerate(
                zip(prod, prod[count:], prod[2 * count:], self._row_terms)):
            p_d1, p_d2 = powers[deg_d1], powers[deg_d2]
            d1_c2, d1_c3 = p_d1 * d1[2], p_d1 * d1[3]
            d2_c2, d2_c3 = p_d2 * d2[2], p_d2 * d2[3]
            col_a = (powers[deg_phi] * phi[1] + b_val * (d1_c2 - b_val * d1_c3)
                     - (d2_c2 - b_val * d2_c3))
            diagonal = corr[first + r]
            if not diagonal > 0.0:
                return None
            root_r = math.sqrt(diagonal)
            root.append(root_r)
            row: List[float] = []
            for c in range(r):
                value = corr[first + c] / (root_r * root[c])
                for k in range(c):
                    value -= row[k] * chol[c][k]
                row.append(value / chol[c][c])
            first += r + 1
            pivot = 1.0 - _dot(row, row)
            if not pivot > 1e-10:
                return None
            pivot = math.sqrt(pivot)
            row.append(pivot)
            chol.append(row)
            inv_diag = 1.0 / (root_r * math.sqrt(h * t ** exponent))
            acc_a = col_a * inv_diag
            acc_b = p_d1 * d1[0] * inv_diag
            acc_y = p_d2 * d2[0] * inv_diag
            for l_k, a_k, b_k, y_k in zip(row, w_a, w_b, w_y):
                acc_a -= l_k * a_k
                acc_b -= l_k * b_k
                acc_y -= l_k * y_k
            w_a.append(acc_a / pivot)
            w_b.append(acc_b / pivot)
            w_y.append(acc_y / pivot)
        n_aa, n_ab, n_bb = _dot(w_a, w_a), _dot(w_a, w_b), _dot(w_b, w_b)
        m_a, m_b = _dot(w_a, w_y), _dot(w_b, w_y)
        # The misfit from the residual (modified Gram-Schmidt on [w_a, w_b, w_y]), not from
        # |y|^2 - x'Nx, which cancels catastrophically on exact data.
        norm_a = math.sqrt(n_aa)
        if not (math.isfinite(norm_a) and norm_a > 0.0):
            return None
        q_1 = [x / norm_a for x in w_a]
        r_12 = _dot(q_1, w_b)
        rest_b = [y - r_12 * x for x, y in zip(q_1, w_b)]
        norm_b = math.sqrt(_dot(rest_b, rest_b))
        if not (math.isfinite(norm_b) and norm_b > 1e-8 * math.sqrt(n_bb)):
            return None
        q_2 = [x / norm_b for x in rest_b]
        r_1y = _dot(q_1, w_y)
        rest_y = [y - r_1y * x for x, y in zip(q_1, w_y)]
        r_2y = _dot(q_2, rest_y)
        residual = [y - r_2y * x for x, y in zip(q_2, rest_y)]
        chi2 = _dot(residual, residual)
        values = (n_aa, n_ab, n_bb, m_a, m_b, chi2)
        if not all(math.isfinite(v) for v in values):
            return None
        g_w, g_d1, g_d2 = prod[3 * count], prod[3 * count + 1], prod[3 * count + 2]
        p_w, p_d1, p_d2 = (powers[d] for d in deg[3 * count:])
        g11, g12, g22 = self._gram_g
        deg1 = GAMMA_ROW + 1
        gamma_terms = (p_w * g_w[1], p_d1 * g_d1[0], p_d1 * g_d1[2], p_d1 * g_d1[3],
                       p_d2 * g_d2[0], p_d2 * g_d2[2], p_d2 * g_d2[3],
                       self._g_int_w * t ** (GAMMA_ROW + 3),
                       h * g11 * t ** (2 * deg1 + 1), h * g12 * t ** (2 * deg1),
                       h * g22 * t ** (2 * deg1 - 1))
        return filled(WindowInformation, normal=np.array(((n_aa, n_ab), (n_ab, n_bb))),
                      moment=np.array((m_a, m_b)), chi2=chi2, dof=count - 2, duration=t,
                      gamma_terms=gamma_terms)

    def solve(self, b_guess: float, iterations: int = 1) -> Optional[IdentifierSolution]:
        """Solve the rows for (A, B) by generalized least squares, then Gamma.

        Parameters
        ----------
        b_guess : float
            Starting value of B (1/s) for the small A*B correction term. That term is a
            quadrature correction, so one iteration from the previous sample's B is enough
            on line; offline callers can iterate more.
        iterations : int
            Fixed-point iterations on B.

        Returns
        -------
        IdentifierSolution or None
            None until the first ``interpolation_order`` intervals are in, or when the normal
            equations are singular (a window with no excitation).

        """
        b_val = b_guess
        solution = None
        for _ in range(max(1, iterations)):
            info = self.information(b_val)
            if info is None:
                return None
            solution = info.solve()
            if solution is None:
                return None
            b_val = solution.B
        return solution

    def _gamma_terms(self, t: float) -> Tuple[float, ...]:
        c_w = self._kg_w * t ** self._expg_w
        c_d1 = self._kg_d1 * t ** self._expg_d1
        c_d2 = self._kg_d2 * t ** self._expg_d2
        g11, g12, g22 = self._gram_g
        deg1 = GAMMA_ROW + 1
        return (float(c_w @ self._m_volt), float(c_d1 @ self._m_theta),
                float(c_d1 @ self._c2), float(c_d1 @ self._c3),
                float(c_d2 @ self._m_theta), float(c_d2 @ self._c2), float(c_d2 @ self._c3),
                self._g_int_w * t ** (GAMMA_ROW + 3),
                self._h * g11 * t ** (2 * deg1 + 1), self._h * g12 * t ** (2 * deg1),
                self._h * g22 * t ** (2 * deg1 - 1))


def _dot(first: Sequence[float], second: Sequence[float]) -> float:
    """Return the dot product of two short sequences of floats."""
    return float(sum(map(operator.mul, first, second)))
