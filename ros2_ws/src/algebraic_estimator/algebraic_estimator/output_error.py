"""Recursive output-error identification on the exact hybrid model of the motor.

Pure numpy. The algebraic identifier's windows each carry one direction of motion and their own
initial conditions, so every reversal and every stop closes one and throws its boundary
information away. This stage instead follows the whole record with one set of initial
conditions, through reversals and stops, on the exact sampled model of

    theta'' + B theta' + mu sign(theta') = A V,    at rest while |A V| <= mu,

under the voltage V held over each sample interval (zero-order hold), and estimates
x = (theta, theta', A, B, mu) by an extended Kalman filter without process noise: a recursive
Gauss-Newton fit of the positions with the exact sensitivities of the model's output to the
unknowns (``docs/derivation.md``, section "The output-error stage"). Its covariance
approximates the inverse Fisher information of the record, the Cramer-Rao bound, and the
readiness of the estimator is judged from it.

The predicted covariance holds while the model does. A model error the fit absorbs into
(A, B, mu) (a command a sample late, an electrical lag) leaves residuals that follow the motion,
correlated over many samples, so the covariance of white noise understates the error. The
record is therefore also cut into blocks, and the spread of the blocks' contributions to the
fit (the sandwich covariance of a misspecified fit) is compared with the prediction
(:meth:`OutputErrorStage.deviations`).

One step costs the same whatever the record's length: the exact step and its 2x5 Jacobian in
plain floats, the sensitivities, and the 4x4 normal equations' update; reading the fit solves
them (a 4x4 Cholesky factorization). All of it is in plain floats, so that the fit is the same
whatever BLAS kernel numpy would use.
"""

from array import array
from dataclasses import dataclass
import math
from typing import List, Optional, Tuple

from dc_motor_common.hybrid_motion import time_to_stop

#: Below this |B t| the propagators and their B-derivatives are summed from their series (eight
#: terms: the first neglected one is below 0.05^8 / 10! = 1e-17 of the sum), which needs no
#: division by B and so holds for B = 0; above, the closed forms lose at most eps / 0.05^3 =
#: 2e-12 of the B-derivative of phi2 to cancellation.
_SERIES_LIMIT = 0.05
_TERMS = 8
#: Series coefficients, highest power first for Horner, of phi1 / t, phi2 / t^2 and of
#: -dphi1/dB / t^2, -dphi2/dB / t^3, in powers of -z (z = B t).
_PHI1 = tuple(1.0 / math.factorial(k + 1) for k in range(_TERMS - 1, -1, -1))
_PHI2 = tuple(1.0 / math.factorial(k + 2) for k in range(_TERMS - 1, -1, -1))
_DPHI1 = tuple((k + 1.0) / math.factorial(k + 2) for k in range(_TERMS - 1, -1, -1))
_DPHI2 = tuple((k + 1.0) / math.factorial(k + 3) for k in range(_TERMS - 1, -1, -1))

#: Indices of the unknowns in the state of the filter.
POSITION, VELOCITY, GAIN, VISCOUS, FRICTION = range(5)
#: The lower triangle of a symmetric 4 x 4 matrix, as (row, column) pairs.
_PAIRS = tuple((i, j) for i in range(4) for j in range(i + 1))
_PAIR = tuple(tuple(_PAIRS.index((max(i, j), min(i, j))) for j in range(4)) for i in range(4))

Sensitivity = Tuple[float, float, float, float, float]
_STUCK: Sensitivity = (0.0, 0.0, 0.0, 0.0, 0.0)


def _horner(coefficients: Tuple[float, ...], x: float) -> float:
    total = 0.0
    for c in coefficients:
        total = total * x + c
    return total


def propagators(viscous: float, duration: float
                ) -> Tuple[float, float, float, float, float]:
    """Coefficients of the exact solution of v' = a - B v over ``duration``, and their B-slopes.

    Parameters
    ----------
    viscous : float
        B, 1/s (any sign).
    duration : float
        t >= 0, s.

    Returns
    -------
    tuple of float
        exp(-B t) (dimensionless), phi1 = (1 - exp(-B t)) / B (s), phi2 = (t - phi1) / B (s^2),
        d phi1 / dB (s^2) and d phi2 / dB (s^3); exp(-B t)'s B-slope is -t exp(-B t).

    Notes
    -----
    From (x, v) the motion is v(t) = v exp(-B t) + a phi1(t), x(t) = x + v phi1(t) + a phi2(t);
    d phi1 / dt = exp(-B t) and d phi2 / dt = phi1.
    """
    z = viscous * duration
    decay = math.exp(-z)
    if abs(z) < _SERIES_LIMIT:
        tt = duration * duration
        return (decay, duration * _horner(_PHI1, -z), tt * _horner(_PHI2, -z),
                -tt * _horner(_DPHI1, -z), -tt * duration * _horner(_DPHI2, -z))
    phi1 = -math.expm1(-z) / viscous
    phi2 = (duration - phi1) / viscous
    dphi1 = (duration * decay - phi1) / viscous
    return decay, phi1, phi2, dphi1, -(dphi1 + phi2) / viscous


def exact_step(position: float, velocity: float, voltage: float, gain: float,
               viscous: float, friction: float, h: float
               ) -> Tuple[float, float, Sensitivity, Sensitivity]:
    """Advance the hybrid model over one held interval; return the state and its Jacobian.

    Parameters
    ----------
    position, velocity : float
        State at the start of the interval, rad and rad/s.
    voltage : float
        Voltage held over the interval, V.
    gain, viscous, friction : float
        A (rad/(s^2 V)), B (1/s), mu (rad/s^2, >= 0).
    h : float
        Length of the interval, s.

    Returns
    -------
    tuple
        Position and velocity at the end, and the sensitivities of each to (theta, theta', A,
        B, mu) at the start (units: rad or rad/s per unit of each).

    Notes
    -----
    The plant's integration (``dc_motor_sim.motor``): at rest the motor stays while
    |A V| <= mu, otherwise it moves in the direction of A V; a decelerating motion that stops
    within the interval is split at the stop time t_s, and then sticks or reverses. The
    position at t_s does not depend on t_s to first order (the velocity is 0 there), the
    reversed motion does, through the remaining time h - t_s, with dt_s = -dF / a from
    F = v exp(-B t_s) + a phi1(t_s) = 0 (dF/dt_s = a, the acceleration at the stop). At rest
    and after a stop that sticks the velocity is 0 whatever the unknowns nearby: its
    sensitivities are 0, so the filter keeps the velocity at exactly 0 there. The switching
    conditions themselves (|A V| = mu, the stop falling at the interval's end) are not
    differentiated: they move by a sample under a change of the unknowns.
    """
    drive = gain * voltage
    if velocity == 0.0:
        if abs(drive) <= friction:
            return position, 0.0, (1.0, 0.0, 0.0, 0.0, 0.0), _STUCK
        direction = math.copysign(1.0, drive)
    else:
        direction = math.copysign(1.0, velocity)
    accel = drive - friction * direction
    if accel * direction < 0.0:
        stop = time_to_stop(abs(velocity), abs(accel), viscous)
        if stop < h:
            decay, phi1, phi2, dphi1, dphi2 = propagators(viscous, stop)
            moved = position + velocity * phi1 + accel * phi2
            d_moved = (1.0, phi1, voltage * phi2, velocity * dphi1 + accel * dphi2,
                       -direction * phi2)
            if abs(drive) <= friction:
                return moved, 0.0, d_moved, _STUCK
            # dt_s / d(theta, theta', A, B, mu) = -dF / a.
            inv = -1.0 / accel
            d_stop = (0.0, decay * inv, voltage * phi1 * inv,
                      (-stop * decay * velocity + accel * dphi1) * inv,
                      -direction * phi1 * inv)
            back = -direction
            accel2 = drive - friction * back
            decay2, phi1r, phi2r, dphi1r, dphi2r = propagators(viscous, h - stop)
            d_accel2 = (0.0, 0.0, voltage, 0.0, -back)
            end_v = accel2 * phi1r
            end_x = moved + accel2 * phi2r
            jv = [d_accel2[i] * phi1r - accel2 * decay2 * d_stop[i] for i in range(5)]
            jx = [d_moved[i] + d_accel2[i] * phi2r - accel2 * phi1r * d_stop[i]
                  for i in range(5)]
            jv[VISCOUS] += accel2 * dphi1r
            jx[VISCOUS] += accel2 * dphi2r
            return (end_x, end_v, (jx[0], jx[1], jx[2], jx[3], jx[4]),
                    (jv[0], jv[1], jv[2], jv[3], jv[4]))
    decay, phi1, phi2, dphi1, dphi2 = propagators(viscous, h)
    end_v = velocity * decay + accel * phi1
    end_x = position + velocity * phi1 + accel * phi2
    if accel * direction < 0.0 and end_v * direction <= 0.0:
        # The stop falls within rounding of the end of the interval: at rest (the plant's rule).
        return end_x, 0.0, (1.0, phi1, voltage * phi2, velocity * dphi1 + accel * dphi2,
                            -direction * phi2), _STUCK
    return (end_x, end_v,
            (1.0, phi1, voltage * phi2, velocity * dphi1 + accel * dphi2, -direction * phi2),
            (0.0, decay, voltage * phi1, -h * decay * velocity + accel * dphi1,
             -direction * phi1))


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
        # The spread, evaluated at the fit of the sample the last block closed at.
        self._spread: List[float] = [math.nan] * 4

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
        d, _, inv = self._solve()
        self._spread = self.spread(d, inv)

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
        spread = self._spread
        cost = self._cost - sum(b * c for b, c in zip(self._b, d))
        chi2 = max(cost, 0.0) / self._samples if self._samples else 0.0
        gain, viscous, friction = self.nominal
        return OutputErrorState(
            t=self.t, A=gain + d[1], B=viscous + d[2], mu=friction + d[3], A_std=std[1],
            B_std=std[2], mu_std=std[3],
            position=self._x + sum(r * c for r, c in zip(row, d)),
            velocity=self._v + sum(r * c for r, c in zip(vel, d)),
            innovation_chi2=chi2, samples=self._samples, A_spread_std=spread[1],
            B_spread_std=spread[2], mu_spread_std=spread[3], blocks=self._blocks)


class OutputErrorStage:
    """The whole record from its start, and the Gauss-Newton passes that catch up with it.

    Parameters
    ----------
    sample_time : float
        h, s.
    catch_up : int
        Samples of the record a pass processes per new sample while behind (>= 2): the cost
        per sample stays bounded, and a pass reaches the newest sample after
        backlog / (catch_up - 1) samples.

    Notes
    -----
    Gauss-Newton iterates on a fixed stretch of data; the record grows while a pass catches
    up. So each pass is judged at the sample where the one before it was begun (for the first,
    where it was begun itself, from the algebraic estimates): there both saw the same samples,
    and if the pass's fit there is within ``CONVERGED`` of its deviations of its own nominal
    values for A, B and mu, it was linearized at its result: converged. If not, the next pass
    starts at once, linearized at that fit, and is judged at the same sample. A converged pass
    goes on through the rest of the record and then follows each new sample as it comes; its
    fit is reported. New samples move the fit away from the linearization; where any of A, B,
    mu moves by more than ``RELINEARIZE`` of its prior deviation, or so far that the
    second-order error of the move exceeds ``CONVERGED`` of its own deviation, a new pass is
    begun (judged at the newest sample), and the old one goes on following the new samples,
    and is reported, until the new one has converged and caught up: one more step a sample
    meanwhile. After ``MAX_PASSES`` passes in a row without convergence the model does not
    explain the record, and the stage gives up (:attr:`failed`). The record (two floats a
    sample) is kept up to ``MAX_RECORD`` samples; beyond, the current pass follows the samples
    on its linearization and no new pass starts.
    """

    #: A pass has converged when its fit of A, B and mu is each within this many of their
    #: deviations of its nominal values (dimensionless), on the samples its nominal values came
    #: from: the neglected second-order terms are then a fraction of that.
    CONVERGED = 0.5
    #: Relinearize once the fit moves by this fraction of the prior deviations (with the
    #: estimator's 30 % priors: 1 % of A, B, mu), or sooner once the second-order error of
    #: the move exceeds ``CONVERGED`` of the fit's own deviation (:meth:`_drifted`: on exact
    #: data, where the deviations are 1e-9 of the values). The output is linear in A and mu
    #: for a given pattern of stops and reversals and nearly so in B; a 1 % correction leaves
    #: a second-order error of about 1e-4, a few hundredths of the deviations a switch needs
    #: (0.5 %).
    RELINEARIZE = 1.0 / 30.0
    #: Passes in a row without convergence before the stage gives up: Gauss-Newton from a
    #: start within the prior converges in one to three on the motor's records.
    MAX_PASSES = 6
    #: Samples of the record kept for new passes: 2^20, 17 min at 1 kHz, 16 MB.
    MAX_RECORD = 1 << 20

    #: One-sided normal quantile of the test that the blocks spread beyond the prediction:
    #: 2.326, a level of 1 % (the spread of blocks of white noise exceeds the bound once in
    #: a hundred reads).
    SPREAD_QUANTILE = 2.326

    def __init__(self, sample_time: float, catch_up: int = 4) -> None:
        if catch_up < 2:
            raise ValueError(f'catch_up must be an integer >= 2, got {catch_up!r}')
        self._h = sample_time
        self._catch_up = catch_up
        self._voltages = array('d')
        self._positions = array('d')
        self._next = 0
        self._check = 0
        self._origin: Optional[float] = None
        self._filter: Optional[OutputErrorFilter] = None
        # The converged pass that is reported while a relinearized one catches up.
        self._follower: Optional[OutputErrorFilter] = None
        self._follower_next = 0
        self._prior: Tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._prior_std: Tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._noise = 0.0
        self._unconverged = 0
        self.passes = 0
        self.converged = False
        self.failed = False
        self.largest_voltage = 0.0

    @property
    def started(self) -> bool:
        """Whether the passes have begun (or given up)."""
        return self._filter is not None or self.failed

    @property
    def backlog(self) -> int:
        """Samples of the record the current pass has not processed yet."""
        return len(self._voltages) - self._next

    def push(self, position: Optional[float], voltage: float) -> None:
        """Add a sample: position at its time (None: not measured), rad; voltage before it, V.

        The first sample's voltage is unknown and unused: it is the origin.
        """
        if self._origin is None:
            self._origin = position if position is not None else math.nan
            return
        self.largest_voltage = max(self.largest_voltage, abs(voltage))
        if self.failed:
            return
        if len(self._voltages) >= self.MAX_RECORD and self._filter is not None and \
                self.converged and self.backlog == 0:
            # Full: the converged pass follows on its linearization, without the record.
            self._filter.step(voltage, position, self._noise)
            return
        self._voltages.append(voltage)
        self._positions.append(position if position is not None else math.nan)

    def start(self, parameters: Tuple[float, float, float],
              parameter_std: Tuple[float, float, float], noise_std: float) -> bool:
        """Start the first pass at the origin; False if there is no measured origin."""
        if self._origin is None or not math.isfinite(self._origin):
            return False
        self._prior, self._prior_std = parameters, parameter_std
        self._noise = noise_std
        self._begin_pass(parameters, len(self._voltages), noise_std)
        return True

    def _begin_pass(self, nominal: Tuple[float, float, float], check: int,
                    noise_std: float) -> None:
        assert self._origin is not None
        self.passes += 1
        self._unconverged += 1
        self.converged = False
        self._next = 0
        self._check = check
        self._filter = OutputErrorFilter(self._h, self._origin, nominal, self._prior,
                                         self._prior_std, noise_std)

    def advance(self, noise_std: float) -> Optional[OutputErrorState]:
        """Process up to ``catch_up`` samples; return the fit while a converged pass is current.

        Parameters
        ----------
        noise_std : float
            Position noise, rad (> 0), for the samples processed now.
        """
        filt = self._filter
        if filt is None:
            return None
        self._noise = noise_std
        follower = self._follower
        if follower is not None:
            for index in range(self._follower_next, len(self._voltages)):
                follower.step(*self._sample(index), noise_std)
            self._follower_next = len(self._voltages)
        state = self._advance_pass(filt, noise_std)
        if state is not None:
            self._follower = None
            return state
        follower = self._follower  # a relinearization may have begun just now
        if follower is None:
            return None
        # The old pass is a Gauss-Newton step from its own nominal values: its fit is the
        # record's only while the second-order error of that step is within its deviations
        # (a new pass begins at half of them, so that it is there before the old one is
        # off). A pass that converged early (judged where its deviations were wide) and then
        # moved far (on a plant off the model: 26 % of B) is not reported.
        state = follower.state()
        return state if self._linearized_closely(state, follower.nominal, 1.0) else None

    @classmethod
    def deviations(cls, state: OutputErrorState) -> Tuple[float, float]:
        """Return the deviations of A and B the fit is judged by, rad/(s^2 V) and 1/s.

        The predicted ones, scaled by the root of the mean squared normalized innovation
        where that exceeds 1 (the residuals' own estimate of the noise when larger than the
        assumed one); infinite where the spread of the record's blocks exceeds that
        prediction for A, B or mu beyond what blocks of white noise give at the level of
        ``SPREAD_QUANTILE``. There the model does not explain the record: a model error
        absorbed into (A, B, mu) biases them by many deviations, a bias that no covariance
        of the fit measures (the sandwich is the spread about the misspecified model's best
        fit, not about the motor), so the fit has no deviation to be judged by. While the
        model holds, the ratio of the spread's variance to the prediction is about
        chi2(k) / k for k blocks, whose quantile is the Wilson-Hilferty form
        (1 - 2/(9k) + z sqrt(2/(9k)))^3.
        """
        inflation = math.sqrt(max(state.innovation_chi2, 1.0))
        predicted = (inflation * state.A_std, inflation * state.B_std, inflation * state.mu_std)
        spread = (state.A_spread_std, state.B_spread_std, state.mu_spread_std)
        k = state.blocks
        if k < OutputErrorFilter.MIN_BLOCKS or not all(math.isfinite(v) for v in spread):
            return predicted[0], predicted[1]
        bound = math.sqrt((1.0 - 2.0 / (9.0 * k)
                           + cls.SPREAD_QUANTILE * math.sqrt(2.0 / (9.0 * k))) ** 3)
        if any(wide > bound * narrow for wide, narrow in zip(spread, predicted)):
            return math.inf, math.inf
        return predicted[0], predicted[1]

    def _sample(self, index: int) -> Tuple[float, Optional[float]]:
        position = self._positions[index]
        return self._voltages[index], position if math.isfinite(position) else None

    def _advance_pass(self, filt: OutputErrorFilter,
                      noise_std: float) -> Optional[OutputErrorState]:
        """Advance the current pass; return its fit once converged and caught up."""
        end = min(self._next + self._catch_up, len(self._voltages))
        if not self.converged:
            end = min(end, max(self._check, self._next))
        for index in range(self._next, end):
            filt.step(*self._sample(index), noise_std)
        self._next = end
        if not self.converged:
            if end < self._check:
                return None
            state = filt.state()
            if not all(math.isfinite(v) for v in (state.A, state.B, state.mu)):
                self._give_up()
                return None
            if self._moved(state, filt.nominal) <= self.CONVERGED:
                self.converged = True
                self._unconverged = 0
            elif self._unconverged >= self.MAX_PASSES:
                self._give_up()
                return None
            else:
                self._begin_pass((state.A, state.B, max(state.mu, 0.0)), self._check,
                                 noise_std)
                return None
        if self._next < len(self._voltages):
            return None
        state = filt.state()
        if self._drifted(state, filt.nominal) and len(self._voltages) < self.MAX_RECORD:
            self._unconverged = 0
            self._follower, self._follower_next = filt, len(self._voltages)
            self._begin_pass((state.A, state.B, max(state.mu, 0.0)), len(self._voltages),
                             noise_std)
            return None
        return state

    def _drifted(self, state: OutputErrorState, nominal: Tuple[float, float, float]) -> bool:
        """Whether the fit has moved so far from its linearization that it needs a new one.

        A move of u prior deviations (u = |fit - nominal| / prior_std) leaves a second-order
        error of about prior_std u^2 (the output is linear in A and mu for a given pattern
        of stops and reversals; in B the relative curvature is of order one, and the prior
        deviation is 30 % of the value). The fit is reported as the solution of the
        record only while that error is within ``CONVERGED`` of its own deviation, and while
        u is within ``RELINEARIZE``.
        """
        for value, start, prior in zip((state.A, state.B, state.mu), nominal, self._prior_std):
            if not (prior > 0.0 and abs(value - start) <= self.RELINEARIZE * prior):
                return True
        return not self._linearized_closely(state, nominal, self.CONVERGED)

    def _linearized_closely(self, state: OutputErrorState, nominal: Tuple[float, float, float],
                            share: float) -> bool:
        """Whether the fit's move leaves a second-order error within its deviations.

        prior_std u^2 within ``share`` of the fit's deviation, for each of A, B and mu (see
        :meth:`_drifted`).
        """
        for value, start, prior, std in zip(
                (state.A, state.B, state.mu), nominal, self._prior_std,
                (state.A_std, state.B_std, state.mu_std)):
            if not prior > 0.0:
                return False
            moved = abs(value - start) / prior
            if not prior * moved * moved <= share * std:
                return False
        return True

    @staticmethod
    def _moved(state: OutputErrorState, nominal: Tuple[float, float, float]) -> float:
        """Largest |fit - nominal| of A, B, mu in units of the fit's deviations."""
        return max(abs(value - start) / std if std > 0.0 else 0.0
                   for value, start, std in zip((state.A, state.B, state.mu), nominal,
                                                (state.A_std, state.B_std, state.mu_std)))

    def _give_up(self) -> None:
        self.failed = True
        self._filter = None
        self._follower = None
        self._voltages = array('d')
        self._positions = array('d')
        self._next = 0
