"""The output-error peer: a batch fit of A, B, mu and the initial state on an exact simulation.

Pure numpy and scipy (the fit falls back on ``dc_motor_sim.DCMotor``, itself pure Python,
when a trajectory reverses or stops; ``scripts/peers.py`` says what the peers are and what
data they take). With white Gaussian noise :func:`output_error_fit` is the
maximum-likelihood estimate, which marks the statistical limit.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np
from peer_signals import FloatArray, IntArray, motion_direction
from scipy.optimize import least_squares, minimize_scalar
from scipy.signal import lfilter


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
