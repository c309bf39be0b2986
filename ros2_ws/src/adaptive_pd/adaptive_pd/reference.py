"""Position reference of the paper: a degree-8 Bezier rest-to-rest move with a 0.2 rad offset.

Pure Python (``math``, :func:`adaptive_pd.law.clip` and the pure
``dc_motor_common.parameters``, whose field declarations carry the unit and description of
each ROS parameter), no ROS imports.
"""

from dataclasses import dataclass
import math

from dc_motor_common.parameters import parameter

from .law import clip

__all__ = ['BezierReference']


def _require_finite(name: str, value: float, unit: str) -> None:
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value!r} {unit} must be finite')


@dataclass(frozen=True)
class BezierReference:
    r"""Rest-to-rest position reference theta*(t), a degree-8 Bezier curve.

    Calling the reference returns ``(position, velocity)`` at a time ``t``;
    :meth:`acceleration` gives the second derivative.

    Parameters
    ----------
    start : float
        Position held before ``start_time``, rad. The default 0.2 rad is the paper's offset.
    end : float
        Position held after ``start_time + duration``, rad.
    start_time : float
        Time at which the move starts, s.
    duration : float
        Duration of the move, s; must be > 0.

    Raises
    ------
    ValueError
        If a parameter is non-finite or ``duration <= 0``.

    Notes
    -----
    The paper (section 4) only says "a Bezier eighth order polynomial with an offset of
    0.2 rad". This class defines it as the Bezier curve of degree 8 with the nine control
    points

    .. math:: P_0 = P_1 = P_2 = P_3 = \theta_s,\quad P_4 = (\theta_s + \theta_e)/2,
              \quad P_5 = \dots = P_8 = \theta_e,

    i.e. :math:`\theta^*(s) = \sum_{k=0}^{8} P_k \binom{8}{k} s^k (1 - s)^{8-k}` with the
    normalized time :math:`s = \mathrm{clip}((t - t_0)/T, 0, 1)`. Repeating the end points
    four times makes velocity, acceleration and jerk zero at both ends. This control polygon
    is the degree elevation of the degree-7 polygon (s, s, s, s, e, e, e, e), so the
    :math:`s^8` coefficient vanishes and the curve is the classical polynomial

    .. math:: \theta^*(s) = \theta_s + (\theta_e - \theta_s)(35 s^4 - 84 s^5 + 70 s^6
              - 20 s^7),

    with :math:`d\theta^*/ds = 140 (\theta_e - \theta_s) s^3 (1 - s)^3` and
    :math:`d^2\theta^*/ds^2 = 420 (\theta_e - \theta_s) s^2 (1 - s)^2 (1 - 2 s)`. The move
    is monotonic, point-symmetric about its midpoint, and its peak velocity is
    :math:`35 (\theta_e - \theta_s) / (16 T)` at :math:`s = 1/2`. Outside the interval the
    reference is constant (velocity and acceleration zero).

    The 0.2 rad offset: the motor starts at :math:`\theta(0) = 0` while the reference starts
    at ``start`` = 0.2 rad, the initial error the paper uses to show robustness to initial
    conditions.
    """

    start: float = parameter(
        0.2, "Position the Bezier reference holds before its start time; the paper's 0.2 rad "
        'offset', 'rad', constraints='finite')
    end: float = parameter(1.2, 'Position the Bezier reference holds after the move', 'rad',
                           constraints='finite')
    start_time: float = parameter(
        0.0, 'Time at which the move starts, in the time of the encoder stamps', 's',
        constraints='finite')
    duration: float = parameter(1.0, 'Duration of the move', 's', lower=0.0,
                                constraints='> 0')

    def __post_init__(self) -> None:
        """Validate the parameters (see the class docstring)."""
        _require_finite('start', self.start, 'rad')
        _require_finite('end', self.end, 'rad')
        _require_finite('start_time', self.start_time, 's')
        _require_finite('duration', self.duration, 's')
        if not self.duration > 0.0:
            raise ValueError(
                f'duration = {self.duration!r} s must be > 0 s (length of the move)')

    @property
    def end_time(self) -> float:
        """Time at which the move ends and the reference settles at ``end``, s."""
        return self.start_time + self.duration

    def _normalized_time(self, t: float) -> float:
        if not math.isfinite(t):
            raise ValueError(f't = {t!r} s must be finite')
        return clip((t - self.start_time) / self.duration, 0.0, 1.0)

    def __call__(self, t: float) -> tuple[float, float]:
        """Evaluate the reference.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        tuple of float
            ``(position, velocity)``: theta*(t) in rad and theta*'(t) in rad/s.

        Raises
        ------
        ValueError
            If ``t`` is non-finite.
        """
        s = self._normalized_time(t)
        stroke = self.end - self.start
        position = self.start + stroke * s ** 4 * (35.0 + s * (-84.0 + s * (70.0 - 20.0 * s)))
        velocity = stroke / self.duration * 140.0 * (s * (1.0 - s)) ** 3
        return position, velocity

    def acceleration(self, t: float) -> float:
        """Second derivative of the reference.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        float
            theta*''(t), rad/s^2.

        Raises
        ------
        ValueError
            If ``t`` is non-finite.
        """
        s = self._normalized_time(t)
        stroke = self.end - self.start
        return stroke / self.duration ** 2 * 420.0 * (s * (1.0 - s)) ** 2 * (1.0 - 2.0 * s)
