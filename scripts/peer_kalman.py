"""The extended Kalman filter peer on (theta, theta', A, B, mu) with the exact sampled model.

Pure numpy (``scripts/peers.py`` says what the peers are and what data they take): the
estimator a practitioner would pick, with the stop inside an interval and stiction in its
prediction step.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np
from peer_regression import ParameterTrack
from peer_signals import FloatArray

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
