"""Sliding-window state estimation: velocity, acceleration and friction from a model.

Pure numpy. The estimates are finite impulse responses on the last L + 1 position samples and
the last L held voltages, designed from the exact zero-order-hold solution of

    theta'' = A V - B theta' - Gamma,     Gamma constant over the window,

so that they are exact, whatever the initial position, velocity and friction of the window
and whatever the voltages, and have the least possible variance under white position noise
among all such exact estimates (``docs/derivation.md``, section 4). This is the algebraic
method's annihilation of the initial conditions and of the constant perturbation, carried out
on the sampled signals instead of on their continuous-time idealization.
"""

from dataclasses import dataclass
from functools import lru_cache
import math
from typing import List, Optional, Tuple

import numpy as np

from .kernels import FloatArray


@dataclass(frozen=True)
class StateFilters:
    """Coefficients of the exact estimates for one model and one window length.

    ``position`` weights apply to theta_{k-n}..theta_k (oldest first) and ``voltage`` weights
    to the voltages held over the n intervals of the window (oldest first).
    """

    velocity: Tuple[FloatArray, FloatArray]
    acceleration: Tuple[FloatArray, FloatArray]
    gamma: Tuple[FloatArray, FloatArray]
    velocity_noise_gain: float


def _zoh_gains(b_visc: float, h: float) -> Tuple[float, float, float]:
    """Return exp(-B h), the velocity's and the position's gains of a held input over h."""
    if b_visc * h > 1e-9:
        decay = math.exp(-b_visc * h)
        gain_v = -math.expm1(-b_visc * h) / b_visc
        gain_x = (h - gain_v) / b_visc
    else:
        decay = 1.0 - b_visc * h
        gain_v = h - b_visc * h * h / 2.0
        gain_x = h * h / 2.0 - b_visc * h ** 3 / 6.0
    return decay, gain_v, gain_x


def _zoh_responses(a_gain: float, b_visc: float, h: float,
                   n: int) -> Tuple[FloatArray, FloatArray, FloatArray]:
    """Position samples, end velocity and end acceleration for each basis input.

    Basis columns: theta(0), theta'(0), Gamma, then V_1..V_n. Returns (X, v_end, a_end) with
    X of shape (n + 1, 3 + n). The recursion one interval at a time; see
    :func:`_zoh_responses_closed` for the same responses in a few array operations.
    """
    decay, gain_v, gain_x = _zoh_gains(b_visc, h)
    cols = 3 + n
    pos = np.zeros((n + 1, cols))
    vel = np.zeros(cols)
    pos[0, 0] = 1.0
    vel[1] = 1.0
    # Input acceleration over interval k (1-based) per basis column.
    inputs = np.zeros((n, cols))
    inputs[:, 2] = -1.0
    inputs[np.arange(n), 3 + np.arange(n)] = a_gain
    x_row = pos[0].copy()
    for k in range(1, n + 1):
        u_row = inputs[k - 1]
        x_row = x_row + gain_v * vel + gain_x * u_row
        vel = decay * vel + gain_v * u_row
        pos[k] = x_row
    acc = -b_visc * vel + inputs[n - 1] if n > 0 else np.zeros(cols)
    return pos, vel, acc


def _zoh_responses_closed(a_gain: float, b_visc: float, h: float,
                          n: int) -> Tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`_zoh_responses` from the recursion's solution instead of n steps of it.

    Over interval k the recursion is v_k = d v_(k-1) + g_v u_k, x_k = x_(k-1) + g_v
    v_(k-1) + g_x u_k (d = exp(-B h)), so v_k = d^k v_0 + g_v sum_(m<=k) d^(k-m) u_m and x_k
    = x_0 + g_v sum_(j<k) v_j + g_x sum_(m<=k) u_m. The inputs are -1 on every interval
    (Gamma) and A on interval m alone (V_m), so the sums over m are those of the powers
    d^(k-m): a lower-triangular matrix.
    """
    decay, gain_v, gain_x = _zoh_gains(b_visc, h)
    cols = 3 + n
    steps = np.arange(n + 1, dtype=float)
    lags = np.subtract.outer(steps[1:], steps[1:])  # k - m for interval k, input m
    lower = lags >= 0.0
    powers = np.where(lower, decay ** np.where(lower, lags, 0.0), 0.0)  # d^(k-m), m <= k
    # Velocities at samples 0..n per basis column.
    vel = np.zeros((n + 1, cols))
    vel[:, 1] = decay ** steps
    vel[1:, 2] = -gain_v * powers.sum(axis=1)
    vel[1:, 3:] = (gain_v * a_gain) * powers
    # Cumulative inputs at samples 1..n: -k for Gamma, A once interval m is past for V_m.
    pos = np.zeros((n + 1, cols))
    pos[:, 0] = 1.0
    pos[1:] += gain_v * np.cumsum(vel[:-1], axis=0)
    pos[1:, 2] -= gain_x * steps[1:]
    pos[1:, 3:] += (gain_x * a_gain) * lower
    end_input = np.zeros(cols)
    end_input[2] = -1.0
    if n > 0:
        end_input[2 + n] = a_gain
    acc = -b_visc * vel[n] + end_input if n > 0 else np.zeros(cols)
    return pos, vel[n].copy(), acc


def design_filters(a_gain: float, b_visc: float, sample_time: float, n: int,
                   reference: bool = False) -> StateFilters:
    """Design the exact minimum-variance window estimates for a window of n intervals.

    Parameters
    ----------
    a_gain : float
        A, rad/(s^2 V).
    b_visc : float
        B, 1/s.
    sample_time : float
        h, s.
    n : int
        Window length in intervals (n + 1 position samples), n >= 2.
    reference : bool
        Step the sampled motion interval by interval instead of from its solution (the same
        filters to rounding; slower).

    Returns
    -------
    StateFilters

    """
    if n < 2:
        raise ValueError(f'window must have at least 2 intervals, got {n}')
    responses = _zoh_responses if reference else _zoh_responses_closed
    pos, vel_end, acc_end = responses(a_gain, b_visc, sample_time, n)
    nuisance = pos[:, :3]
    gram = nuisance.T @ nuisance
    # The nuisance columns are badly scaled (1, h, h^2): solve in scaled coordinates.
    scale = 1.0 / np.sqrt(np.diag(gram))
    gram_s = gram * np.outer(scale, scale)

    def exact(target: FloatArray) -> Tuple[FloatArray, FloatArray]:
        weights = np.linalg.solve(gram_s, target[:3] * scale)
        pos_w = nuisance @ (weights * scale)
        volt_w = target[3:] - pos[:, 3:].T @ pos_w
        return pos_w, volt_w

    gamma_target = np.zeros(3 + n)
    gamma_target[2] = 1.0
    velocity = exact(vel_end)
    return StateFilters(
        velocity=velocity,
        acceleration=exact(acc_end),
        gamma=exact(gamma_target),
        velocity_noise_gain=float(np.linalg.norm(velocity[0])),
    )


class StateObserver:
    """Velocity, acceleration and friction of the window that ends at the newest sample.

    Parameters
    ----------
    sample_time : float
        h, s.
    window : int
        Intervals in the full window; shorter windows are used while it fills after a reset.
    reference : bool
        Apply the three filters one by one (six dot products) instead of as two stacked
        products.

    """

    MIN_WINDOW = 2

    def __init__(self, sample_time: float, window: int, reference: bool = False) -> None:
        if not sample_time > 0.0:
            raise ValueError(f'sample_time must be > 0 s, got {sample_time!r}')
        if window < self.MIN_WINDOW:
            raise ValueError(f'window must be >= {self.MIN_WINDOW} intervals, got {window}')
        self._h = float(sample_time)
        self._window = int(window)
        size = self._window + 1
        # Double-length ring buffers: the window is always a contiguous slice.
        self._theta = np.zeros(2 * size)
        self._volt = np.zeros(2 * size)
        self._pos = 0
        self._count = 0
        self._model: Optional[Tuple[float, float]] = None
        self._filters: List[Optional[StateFilters]] = []
        self._reference = reference
        # Per window length: the position and voltage weights of velocity, acceleration and
        # Gamma stacked as rows.
        self._stacked: List[Optional[Tuple[FloatArray, FloatArray]]] = []

    @property
    def window(self) -> int:
        """Intervals in the full window."""
        return self._window

    @property
    def model(self) -> Optional[Tuple[float, float]]:
        """(A, B) the filters are designed for."""
        return self._model

    #: Relative change of A or B below which the filters are kept: redesigning costs about
    #: 0.2 ms per window length, and a model that moved by 1e-4 changes the estimates by less
    #: than the rounding of the quadrature.
    MODEL_TOLERANCE = 1e-4

    def set_model(self, a_gain: float, b_visc: float) -> None:
        """Use (A, B) from the next estimate on; the filters are redesigned lazily."""
        if self._model is not None:
            old_a, old_b = self._model
            scale_b = max(abs(old_b), 1.0)
            if (abs(a_gain - old_a) <= self.MODEL_TOLERANCE * abs(old_a)
                    and abs(b_visc - old_b) <= self.MODEL_TOLERANCE * scale_b):
                return
        self._model = (float(a_gain), float(b_visc))
        self._filters = [None] * (self._window + 1)
        self._stacked = [None] * (self._window + 1)

    def reset(self) -> None:
        """Forget the samples (the model is kept)."""
        self._count = 0
        self._pos = 0

    @property
    def filled(self) -> int:
        """Intervals currently available (at most ``window``)."""
        return self._intervals(None)

    def _intervals(self, limit: Optional[int]) -> int:
        """Intervals available, at most ``window`` and ``limit``.

        Comparisons rather than min and max, which cost several times as much and run twice
        per sample.
        """
        count = self._count - 1
        if count > self._window:
            count = self._window
        if limit is not None and limit < count:
            count = limit
        return count if count > 0 else 0

    def push(self, theta: float, voltage: float) -> None:
        """Add a sample: position (rad) and voltage held over the interval ending at it (V)."""
        size = self._window + 1
        self._theta[self._pos] = theta
        self._theta[self._pos + size] = theta
        self._volt[self._pos] = voltage
        self._volt[self._pos + size] = voltage
        self._pos = (self._pos + 1) % size
        self._count += 1

    def _filters_for(self, n: int) -> StateFilters:
        assert self._model is not None
        filters = self._filters[n]
        if filters is None:
            filters = design_filters(self._model[0], self._model[1], self._h, n,
                                     reference=self._reference)
            self._filters[n] = filters
        return filters

    def has_window(self, limit: Optional[int] = None) -> bool:
        """Whether :meth:`estimate` has a window (of at most ``limit`` intervals) and a model."""
        return self._intervals(limit) >= self.MIN_WINDOW and self._model is not None

    def noise_gain(self, limit: Optional[int] = None) -> float:
        """Velocity standard deviation per unit position noise for the current window."""
        n = self._intervals(limit)
        if n < self.MIN_WINDOW or self._model is None:
            return float('inf')
        return self._filters_for(n).velocity_noise_gain

    def window_samples(
            self, limit: Optional[int] = None) -> Optional[Tuple[FloatArray, FloatArray]]:
        """Return (positions, voltages) of the current window, oldest first, or None."""
        n = self._intervals(limit)
        if n < self.MIN_WINDOW:
            return None
        size = self._window + 1
        end = self._pos + size
        return self._theta[end - (n + 1):end].copy(), self._volt[end - n:end].copy()

    def estimate(self, limit: Optional[int] = None) -> Optional[Tuple[float, float, float]]:
        """Return (velocity rad/s, acceleration rad/s^2, Gamma rad/s^2), or None if filling.

        ``limit`` caps the window at that many intervals (a shorter window while the model is
        still the arbitrary A0, B0 limits the bias a wrong model causes).
        """
        n = self._intervals(limit)
        if n < self.MIN_WINDOW or self._model is None:
            return None
        filters = self._filters_for(n)
        size = self._window + 1
        end = self._pos + size
        theta = self._theta[end - (n + 1):end]
        # The voltage stored with sample j is the one held over the interval ending at j, so
        # the n intervals of the window are those of its last n samples.
        volt = self._volt[end - n:end]
        # Positions relative to the newest sample: the filters annihilate constants, and this
        # keeps the products small after a long run.
        rel = theta - theta[-1]
        if self._reference:
            vel = float(filters.velocity[0] @ rel + filters.velocity[1] @ volt)
            acc = float(filters.acceleration[0] @ rel + filters.acceleration[1] @ volt)
            gam = float(filters.gamma[0] @ rel + filters.gamma[1] @ volt)
            return vel, acc, gam
        stacked = self._stacked[n]
        if stacked is None:
            stacked = (
                np.vstack((filters.velocity[0], filters.acceleration[0], filters.gamma[0])),
                np.vstack((filters.velocity[1], filters.acceleration[1], filters.gamma[1])))
            self._stacked[n] = stacked
        vel, acc, gam = (stacked[0] @ rel + stacked[1] @ volt).tolist()
        return vel, acc, gam


def model_free_states(theta: FloatArray, volt: FloatArray,
                      sample_time: float) -> Tuple[float, float, float]:
    """Velocity and acceleration at the last sample, exact for any A and B to first order.

    Least-squares fit of the window to span{1, tau, tau^2, tau^3, Omega2, Omega3}, where
    Omega_n are the n-fold integrals of the held voltage from the window start. The motor's
    response on a window with constant friction is theta0 + v0 g(tau) - Gamma psi(tau)
    + A (Omega2 - B Omega3 + ...), with g and psi smooth: the fit is exact up to terms of order
    B^2 tau^4, whatever A and B are, and in particular it keeps the kinks the held voltage puts
    in theta'' at every sample, which a polynomial fit alone smooths into a bias.

    Parameters
    ----------
    theta : ndarray, shape (n + 1,)
        Positions, oldest first, rad.
    volt : ndarray, shape (n,)
        Voltages held over the n intervals, oldest first, V.
    sample_time : float
        h, s.

    Returns
    -------
    (float, float, float)
        Velocity rad/s and acceleration rad/s^2 at the last sample, and the velocity's
        standard deviation per unit white position noise, 1/s.

    """
    h = sample_time
    n = volt.size
    # The recursions in plain floats (numpy's scalar indexing and its calls on vectors of a
    # few tens cost more than the sums); om1 is the running sum of the voltages times h, as
    # numpy's cumsum forms it.
    om1_list = [0.0]
    om2_list = [0.0]
    om3_list = [0.0]
    total = prev1 = prev2 = prev3 = 0.0
    cube = h ** 3
    for v_k in volt.tolist():
        prev2, prev3 = (prev2 + prev1 * h + v_k * h * h / 2.0,
                        prev3 + prev2 * h + prev1 * h * h / 2.0 + v_k * cube / 6.0)
        total += v_k
        prev1 = total * h
        om1_list.append(prev1)
        om2_list.append(prev2)
        om3_list.append(prev3)
    polynomial, polynomial_scale = _polynomial_basis(n, h)
    # Scaled columns keep the least-squares problem well conditioned.
    scale2 = max(max(map(abs, om2_list)), 1e-300)
    scale3 = max(max(map(abs, om3_list)), 1e-300)
    scaled = polynomial.copy()
    scaled[:, 4] = np.array(om2_list) / scale2
    scaled[:, 5] = np.array(om3_list) / scale3
    scale = np.array(polynomial_scale + (scale2, scale3))
    inverse = _pinv(scaled, 1e-9) / scale[:, None]
    span = n * h
    # Derivatives of the basis at the window's end, per coefficient.
    vel_row = np.array([0.0, 1.0 / span, 2.0 / span, 3.0 / span, prev1, prev2])
    acc_row = np.array([0.0, 0.0, 2.0 / span ** 2, 6.0 / span ** 2, volt[-1], prev1])
    vel_weights = vel_row @ inverse
    rel = theta - theta[-1]
    return (float(vel_weights @ rel), float(acc_row @ (inverse @ rel)),
            float(np.linalg.norm(vel_weights)))


@lru_cache(maxsize=64)
def _polynomial_basis(n: int, h: float) -> Tuple[FloatArray, Tuple[float, float, float, float]]:
    """Return the scaled columns 1, tau, tau^2, tau^3 of an n-interval window, and their scales.

    The array has six columns (the last two, of Omega2 and Omega3, for the caller to fill); it
    is shared between calls and must not be written to.
    """
    tau = np.arange(n + 1) * h
    span = n * h
    columns = np.column_stack((np.ones(n + 1), tau / span, (tau / span) ** 2,
                               (tau / span) ** 3, np.zeros(n + 1), np.zeros(n + 1)))
    scale = np.maximum(np.abs(columns[:, :4]).max(axis=0), 1e-300)
    columns[:, :4] /= scale
    columns.setflags(write=False)
    first, second, third, fourth = scale.tolist()
    return columns, (first, second, third, fourth)


def _pinv(matrix: FloatArray, rcond: float) -> FloatArray:
    """Return numpy.linalg.pinv(matrix, rcond) of a real matrix: the same operations.

    Without pinv's handling of stacks, complex and Hermitian input, which costs about as
    much as the SVD of a window's basis.
    """
    u, s, vt = np.linalg.svd(matrix, full_matrices=False)
    # The singular values of a window's basis are six: their cut-off in plain floats (svd
    # returns them in descending order, so the first is the largest).
    values = s.tolist()
    cutoff = rcond * values[0]
    s_inv = np.array([1.0 / value if value > cutoff else 0.0 for value in values])
    return np.asarray(vt.T @ (s_inv[:, None] * u.T), dtype=np.float64)
