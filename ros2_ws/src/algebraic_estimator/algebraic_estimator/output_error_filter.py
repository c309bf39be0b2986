"""One Gauss-Newton pass of the output-error fit, and the fit it reads.

Pure Python (plain floats). :class:`OutputErrorFilter` simulates the hybrid model at nominal
values of (A, B, mu) with the sensitivities of :func:`~algebraic_estimator.held_step.exact_step`,
accumulates the normal equations of the correction of (theta(0), A, B, mu) one sample at a
time, and keeps the sums over the record's blocks from which the spread of the blocks'
contributions (the sandwich covariance) is read; :class:`OutputErrorState` is the fit it
reports. The passes over the growing record are run by
:class:`~algebraic_estimator.output_error.OutputErrorStage`.
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

from .held_step import exact_step

#: The lower triangle of a symmetric 4 x 4 matrix, as (row, column) pairs.
_PAIRS = tuple((i, j) for i in range(4) for j in range(i + 1))
_PAIR = tuple(tuple(_PAIRS.index((max(i, j), min(i, j))) for j in range(4)) for i in range(4))


@dataclass(frozen=True)
class OutputErrorState:
    """The fit after its last processed sample.

    Attributes
    ----------
    t : float
        Time of the last sample the filter has processed, s.
    A, B, mu : float
        Gain rad/(s^2 V), viscous coefficient 1/s, Coulomb coefficient rad/s^2.
    A_std, B_std, mu_std : float
        Their predicted standard deviations (square roots of the filter's covariance), same
        units.
    position, velocity : float
        The fitted model's state at ``t``, rad and rad/s.
    innovation_chi2 : float
        Mean of the squared prediction errors over their predicted variances in this pass:
        about 1 while the model and the noise level hold (dimensionless).
    samples : int
        Measured samples processed.
    A_spread_std, B_spread_std, mu_spread_std : float
        Deviations of A, B and mu from the spread of the record's blocks (the sandwich
        covariance, :meth:`OutputErrorFilter.spread`), same units as A, B, mu; nan before
        ``OutputErrorFilter.MIN_BLOCKS`` blocks.
    blocks : int
        Blocks of the record in the spread.
    A_spread_predicted, B_spread_predicted, mu_spread_predicted : float
        The predicted deviations of A, B and mu where the spread was evaluated (the sample
        the last block closed at), scaled by the root of ``innovation_chi2`` there where
        that exceeds 1: what the spread is compared with, over the same samples, same units
        (nan with the spread).
    """

    t: float
    A: float
    B: float
    mu: float
    A_std: float
    B_std: float
    mu_std: float
    position: float
    velocity: float
    innovation_chi2: float
    samples: int
    A_spread_std: float = math.nan
    B_spread_std: float = math.nan
    mu_spread_std: float = math.nan
    blocks: int = 0
    A_spread_predicted: float = math.nan
    B_spread_predicted: float = math.nan
    mu_spread_predicted: float = math.nan


class OutputErrorFilter:
    """One Gauss-Newton pass: the linearized fit of (theta(0), A, B, mu), one sample at a time.

    Parameters
    ----------
    sample_time : float
        h, s.
    position : float
        Measured position at the start (the origin), rad.
    nominal : tuple of float
        (A, B, mu) at which the model is simulated and linearized in this pass.
    prior : tuple of float
        (A, B, mu) the prior is centred on: the algebraic estimates.
    prior_std : tuple of float
        The prior deviations of (A, B, mu): wide against the start's error, so that the data,
        not the start, decide (the start comes from the same data).
    noise_std : float
        Position noise, rad (> 0).

    Notes
    -----
    The model is simulated from (theta(0) = the measured origin, theta'(0) = 0) at the nominal
    values, with the sensitivities S_k = d(theta_k, theta'_k) / d(theta(0), A, B, mu) carried
    by the chain rule through :func:`exact_step`. The correction d of the unknowns is the
    least-squares solution of theta_meas,k - theta_k = S_k[0] d + noise with the prior: the
    first sample measures theta(0), so the prior is d ~ (0, prior - nominal) with variances
    (noise^2, prior_std^2). The fit is kept in information form, the normal equations
    M d = b with M = P0^-1 + sum S_k[0]^T S_k[0] / sigma_k^2 accumulated sample by sample and
    solved (4 x 4 Cholesky) when the fit is read. Recursive least squares gives the same
    solution, but its covariance update P - K S P subtracts nearly equal numbers: on exact
    data (sigma at the noise floor, 1e-8 rad) the posterior variances fall 1e16 and more
    below the prior's, beyond what that subtraction resolves in double precision, and the
    covariance reaches 0 with the fit still 2e-9 off. M only accumulates positive terms, and
    the solve loses only the digits of the unknowns' correlation. The minimized cost J =
    sum (y_k - S_k[0] d)^2 / sigma_k^2 + prior term, which equals the sum of the squared
    normalized innovations, is sum y_k^2 / sigma_k^2 + d0' P0^-1 d0 - b' d.

    The spread: the record is cut into blocks of ``BLOCK_TIME``; block j adds M_j and b_j to
    the normal equations, and its score at the fit is g_j = b_j - M_j d. While the model
    holds, the g_j are independent with covariances M_j, and the sandwich
    M^-1 (sum_j g_j g_j') M^-1 estimates M^-1 less the prior's share. A model error pulls the
    blocks apart, and the sandwich is then the covariance of the fit of the misspecified
    model. sum_j g_j g_j' is quadratic in d, so the pass keeps sum_j b_j b_j',
    sum_j M_j (x) b_j and sum_j M_j (x) M_j over the closed blocks (4 x 4, 10 x 4 and 10 x 10
    numbers, M_j packed by symmetry), updated once a block: O(1) a sample whatever the
    record's length.
    """

    #: Length of a block of the spread, s: long against the few samples over which the
    #: sensor's noise and the pre-switch loop's chatter decorrelate, so that a model error
    #: that follows the motion (over tens of ms) shows as blocks that disagree; short against
    #: the few tenths of a second in which the stage becomes ready, so that there are enough
    #: blocks.
    BLOCK_TIME = 0.025
    #: Blocks before the spread is read: the sum of 10 squared scores estimates a variance
    #: within sqrt(2/10) = 45 % (one deviation), and 4 blocks at least make it definite.
    MIN_BLOCKS = 10

    def __init__(self, sample_time: float, position: float,
                 nominal: Tuple[float, float, float], prior: Tuple[float, float, float],
                 prior_std: Tuple[float, float, float], noise_std: float) -> None:
        self._h = sample_time
        self.nominal = nominal
        self._x, self._v = position, 0.0
        # Sensitivities of the nominal position and velocity to (theta(0), A, B, mu).
        self._sx = [1.0, 0.0, 0.0, 0.0]
        self._sv = [0.0, 0.0, 0.0, 0.0]
        start = (0.0, prior[0] - nominal[0], prior[1] - nominal[1], prior[2] - nominal[2])
        weights = [1.0 / deviation ** 2 for deviation in (noise_std, *prior_std)]
        # The normal equations M d = b (lower triangle of M), and sum y^2 / sigma^2 + the
        # prior's d0' P0^-1 d0 for the cost.
        self._m = [[weights[i] if i == j else 0.0 for j in range(i + 1)] for i in range(4)]
        self._b = [w * d for w, d in zip(weights, start)]
        self._cost = sum(w * d * d for w, d in zip(weights, start))
        self._solved: Optional[Tuple[List[float], List[float], List[List[float]]]] = None
        self._samples = 0
        self.t = 0.0
        self._block_samples = max(1, round(self.BLOCK_TIME / sample_time))
        self._in_block = 0
        self._blocks = 0
        # The normal equations at the start of the open block (lower triangle as _PAIRS).
        self._block_m = self._packed()
        self._block_b = list(self._b)
        # sum_j b_j b_j' (4 x 4), sum_j M_j (x) b_j (10 x 4) and sum_j M_j (x) M_j (10 x 10,
        # both halves kept for the contraction), M_j packed as _PAIRS, over the closed blocks.
        self._sum_bb = [[0.0] * 4 for _ in range(4)]
        self._sum_mb = [[0.0] * 4 for _ in range(10)]
        self._sum_mm = [[0.0] * 10 for _ in range(10)]
        # The spread, evaluated at the fit of the sample the last block closed at, and the
        # predicted deviations there (scaled as in OutputErrorStage.deviations).
        self._spread: List[float] = [math.nan] * 4
        self._spread_predicted: List[float] = [math.nan] * 4

    def step(self, voltage: float, position: Optional[float], noise_std: float) -> None:
        """Simulate one held interval, then fit the measured position at its end.

        Parameters
        ----------
        voltage : float
            Voltage held over the interval, V.
        position : float or None
            Measured position at its end, rad (None: not measured, simulate only).
        noise_std : float
            Position noise, rad (> 0).
        """
        gain, viscous, friction = self.nominal
        end_x, end_v, jx, jv = exact_step(self._x, self._v, voltage, gain, viscous,
                                          max(friction, 0.0), self._h)
        self._x, self._v = end_x, end_v
        sx, sv = self._sx, self._sv
        # S <- [jx; jv][:, :2] S + [0 | [jx; jv][:, 2:]]: d/dtheta(0) has no direct term.
        self._sx = [jx[0] * a + jx[1] * b for a, b in zip(sx, sv)]
        self._sv = [jv[0] * a + jv[1] * b for a, b in zip(sx, sv)]
        for i in range(3):
            self._sx[1 + i] += jx[2 + i]
            self._sv[1 + i] += jv[2 + i]
        self.t += self._h
        if position is None:
            return
        row = self._sx
        weight = 1.0 / (noise_std * noise_std)
        residual = position - end_x
        m = self._m
        for i in range(4):
            wi = weight * row[i]
            mi = m[i]
            for j in range(i + 1):
                mi[j] += wi * row[j]
            self._b[i] += wi * residual
        self._cost += weight * residual * residual
        self._samples += 1
        self._solved = None
        self._in_block += 1
        if self._in_block >= self._block_samples:
            self._close_block()

    def _packed(self) -> List[float]:
        return [self._m[i][j] for i, j in _PAIRS]

    def _close_block(self) -> None:
        """Add the block that ends now to the sums of the spread."""
        m = self._packed()
        mj = [now - then for now, then in zip(m, self._block_m)]
        bj = [now - then for now, then in zip(self._b, self._block_b)]
        self._block_m, self._block_b = m, list(self._b)
        for i in range(4):
            row = self._sum_bb[i]
            for k in range(4):
                row[k] += bj[i] * bj[k]
        for p in range(10):
            row = self._sum_mb[p]
            for k in range(4):
                row[k] += mj[p] * bj[k]
            row = self._sum_mm[p]
            for q in range(10):
                row[q] += mj[p] * mj[q]
        self._blocks += 1
        self._in_block = 0
        # The spread changes when a block closes; between closes the fit moves by a fraction
        # of its deviation, so it is evaluated here, once a block, at the fit of this sample.
        d, variances, inv = self._solve()
        self._spread = self.spread(d, inv)
        # The prediction the spread is compared with is the one over the same samples: within
        # the next block the prediction narrows with every sample while the spread, of the
        # closed blocks, stays.
        inflation = math.sqrt(max(self._chi2(d), 1.0))
        self._spread_predicted = [inflation * math.sqrt(v) for v in variances]

    def _chi2(self, d: List[float]) -> float:
        """Mean squared normalized innovation of the pass at the correction d."""
        cost = self._cost - sum(b * c for b, c in zip(self._b, d))
        return max(cost, 0.0) / self._samples if self._samples else 0.0

    def _solve(self) -> Tuple[List[float], List[float], List[List[float]]]:
        """Return the correction d, the diagonal of M^-1 and L^-1 (nan if M is not definite).

        L is the Cholesky factor of M (M = L L'), so that M^-1 = L^-T L^-1.
        """
        if self._solved is not None:
            return self._solved
        m = self._m
        low = [[0.0] * 4 for _ in range(4)]
        for i in range(4):
            for j in range(i + 1):
                total = m[i][j] - sum(low[i][k] * low[j][k] for k in range(j))
                if i == j:
                    if not total > 0.0:
                        nan = [math.nan] * 4
                        self._solved = (nan, nan, [nan] * 4)
                        return self._solved
                    low[i][i] = math.sqrt(total)
                else:
                    low[i][j] = total / low[j][j]
        # L^-1 (lower triangular), then d = L^-T L^-1 b and diag(M^-1) = column sums of squares.
        inv = [[0.0] * 4 for _ in range(4)]
        for i in range(4):
            inv[i][i] = 1.0 / low[i][i]
            for j in range(i):
                inv[i][j] = -sum(low[i][k] * inv[k][j] for k in range(j, i)) / low[i][i]
        forward = [sum(inv[i][k] * self._b[k] for k in range(i + 1)) for i in range(4)]
        d = [sum(inv[k][i] * forward[k] for k in range(i, 4)) for i in range(4)]
        variances = [sum(inv[k][i] ** 2 for k in range(i, 4)) for i in range(4)]
        self._solved = (d, variances, inv)
        return self._solved

    def spread(self, d: List[float], inv: List[List[float]]) -> List[float]:
        """Return the deviations of (theta(0), A, B, mu) from the spread of the blocks.

        Parameters
        ----------
        d : list of float
            The correction the fit is read at.
        inv : list of list of float
            L^-1, the inverse of the Cholesky factor of M (:meth:`_solve`).

        Returns
        -------
        list of float
            sqrt of the diagonal of M^-1 (sum_j g_j g_j') M^-1 over the closed blocks, units
            of the unknowns (nan for theta(0), which is not needed); nan before
            ``MIN_BLOCKS`` blocks (class notes).
        """
        if self._blocks < self.MIN_BLOCKS or not all(math.isfinite(v) for v in d):
            return [math.nan] * 4
        # For c = M^-1 e_u (column u of L^-T L^-1) the variance is sum_j (c' g_j)^2 =
        # c' (sum b_j b_j') c - 2 sum_j (c' b_j)(c' M_j d) + sum_j (c' M_j d)^2, and
        # c' M_j d = sum_p M_j[p] x_p with x_p = c_i d_k + c_k d_i (c_i d_i on the diagonal)
        # for the pair p = (i, k).
        deviations = [math.nan]  # theta(0)'s: not needed
        for u in range(1, 4):
            c = [sum(inv[k][i] * inv[k][u] for k in range(max(i, u), 4)) for i in range(4)]
            x = [c[i] * d[k] + c[k] * d[i] if i != k else c[i] * d[i] for i, k in _PAIRS]
            quadratic = sum(xp * sum(t * xq for t, xq in zip(row, x))
                            for xp, row in zip(x, self._sum_mm))
            cross = sum(xp * sum(t * cl for t, cl in zip(row, c))
                        for xp, row in zip(x, self._sum_mb))
            square = sum(ci * sum(t * cl for t, cl in zip(row, c))
                         for ci, row in zip(c, self._sum_bb))
            deviations.append(math.sqrt(max(square - 2.0 * cross + quadratic, 0.0)))
        return deviations

    def state(self) -> OutputErrorState:
        """Return the current fit: the nominal values plus the correction."""
        d, variances, _ = self._solve()
        row, vel = self._sx, self._sv
        std = [math.sqrt(v) for v in variances]
        spread, predicted = self._spread, self._spread_predicted
        chi2 = self._chi2(d)
        gain, viscous, friction = self.nominal
        return OutputErrorState(
            t=self.t, A=gain + d[1], B=viscous + d[2], mu=friction + d[3], A_std=std[1],
            B_std=std[2], mu_std=std[3],
            position=self._x + sum(r * c for r, c in zip(row, d)),
            velocity=self._v + sum(r * c for r, c in zip(vel, d)),
            innovation_chi2=chi2, samples=self._samples, A_spread_std=spread[1],
            B_spread_std=spread[2], mu_spread_std=spread[3], blocks=self._blocks,
            A_spread_predicted=predicted[1], B_spread_predicted=predicted[2],
            mu_spread_predicted=predicted[3])
