"""How the noise the estimate reports shapes the adaptive PD law.

Pure Python (``math`` only), no ROS imports. :class:`adaptive_pd.control.AdaptivePD` calls
these memoryless functions on every update: the position in the error and its deviation
(``position_source``), the velocity noise budget on the initial gains, the bands of the
friction sign, and the band of the breakaway compensation. The estimate's optional
``noise_std``, ``velocity_std``, ``position`` and ``position_std`` are read here;
:class:`adaptive_pd.control_parameters.AdaptivePDParameters` says why each rule is what it is.
"""

import math
from typing import Optional

from .signals import EstimateLike

__all__ = [
    'BREAKAWAY_DEVIATIONS',
    'UNKNOWN_VELOCITY_STD',
    'breakaway_position_band',
    'budget_gains',
    'compensation_bands',
    'error_position',
]

#: A predicted velocity deviation this large or larger means "unknown", rad/s (the estimator
#: reports 1e9 then): the velocity gain is 0, and kp is not lowered with it.
UNKNOWN_VELOCITY_STD = 1e6
#: Position noise deviations (of one sample) within which a stuck motor is at the target and
#: not pushed (adaptive_pd.breakaway). Above half a count of a quantizing encoder, whose
#: deviation is a count over sqrt(12) (1.73 deviations), so that a motor whose count reads
#: the target rests; below the three deviations of target 1's rest check.
BREAKAWAY_DEVIATIONS = 2.0


def error_position(measured: float, estimate: Optional[EstimateLike],
                   position_source: str) -> tuple[float, float]:
    """Position for the error (see ``position_source``) and its noise deviation, rad.

    The estimate's position is believed only when it and its deviation are finite, the
    deviation is at most the noise, and it lies within six noise deviations of the
    measurement: the mean of the samples around a measurement cannot be further, and a
    wrong estimate must not move the target.

    Parameters
    ----------
    measured : float
        Measured position, rad.
    estimate : EstimateLike or None
        Latest estimate.
    position_source : str
        ``'estimate'`` or ``'measured'`` (``AdaptivePDParameters.position_source``).

    Returns
    -------
    tuple of float
        ``(position, deviation)``, rad and rad.
    """
    noise = float(getattr(estimate, 'noise_std', 0.0)) if estimate is not None else 0.0
    if position_source == 'estimate' and estimate is not None:
        value = float(getattr(estimate, 'position', math.nan))
        std = float(getattr(estimate, 'position_std', math.nan))
        if (math.isfinite(value) and math.isfinite(std) and 0.0 <= std <= noise
                and abs(value - measured) <= 6.0 * noise):
            return value, std
    return measured, noise


def budget_gains(kp: float, kv: float, kp0: float, kv0: float,
                 estimate: Optional[EstimateLike], budget: float,
                 kp_budget_power: float) -> tuple[float, float]:
    """Gains under the velocity noise budget (``velocity_noise_budget``, ``kp_budget_power``).

    Parameters
    ----------
    kp, kv : float
        Active gains, V/rad and V s/rad.
    kp0, kv0 : float
        Initial gains, V/rad and V s/rad.
    estimate : EstimateLike or None
        Latest estimate; its ``velocity_std`` (rad/s) is the noise of the velocity, infinite
        without an estimate or when it is NaN.
    budget : float
        Largest noise the velocity estimate may put on the command, V; > 0.
    kp_budget_power : float
        Exponent of the kp cut, dimensionless.

    Returns
    -------
    tuple of float
        ``(kp, kv)``: kv at most ``budget / velocity_std``; kp lowered to
        ``kp0 (kv / kv0) ** kp_budget_power`` with it unless the velocity is unknown
        (``UNKNOWN_VELOCITY_STD``).
    """
    velocity_std = float(getattr(estimate, 'velocity_std', 0.0)) if estimate is not None \
        else math.inf
    if not velocity_std >= 0.0:  # nan: nothing is known about the velocity
        velocity_std = math.inf
    if velocity_std * kv > budget:
        kv = budget / velocity_std
        if velocity_std < UNKNOWN_VELOCITY_STD:
            kp = kp0 * (kv / kv0) ** kp_budget_power
    return kp, kv


def compensation_bands(estimate: Optional[EstimateLike], kp: float, noise: float,
                       velocity_band: float, command_band: float) -> tuple[float, float]:
    """Bands of the smooth sign: the configured ones, widened to three noise deviations.

    The velocity band is three deviations of the estimate's velocity (``velocity_std``,
    rad/s, when it has one). The standstill band is that of the command at standstill,
    ``kp e + kv theta*'`` (:func:`adaptive_pd.law.compensation_sign`): its only noise is the
    position's, ``kp noise`` (``noise`` in rad, the deviation of the position in the error).
    A band of three deviations keeps that noise from flipping the compensation, and no
    wider, because the steady-state error is about the band over kp.

    Parameters
    ----------
    estimate : EstimateLike or None
        Latest estimate.
    kp : float
        Proportional gain the position noise passes through, V/rad.
    noise : float
        Deviation of the position in the error, rad.
    velocity_band, command_band : float
        Configured least bands, rad/s and V.

    Returns
    -------
    tuple of float
        ``(velocity_band, standstill_band)``, rad/s and V.
    """
    velocity_std = float(getattr(estimate, 'velocity_std', 0.0)) \
        if estimate is not None else 0.0
    # max() of each pair, as comparisons (the builtin costs ten times as much).
    if math.isfinite(velocity_std) and velocity_std >= 0.0:
        wide_velocity = 3.0 * velocity_std
        velocity_band = wide_velocity if wide_velocity > velocity_band else velocity_band
    if math.isfinite(noise) and noise >= 0.0:
        wide_command = 3.0 * kp * noise
        command_band = wide_command if wide_command > command_band else command_band
    return velocity_band, command_band


def breakaway_position_band(kp: float, noise: float, command_band: float) -> float:
    """Band of kp e inside which a stuck motor is not pushed, V.

    ``BREAKAWAY_DEVIATIONS`` deviations of the position noise ``noise`` (rad, one
    sample's), at least ``command_band`` (V). The velocity's part of the command band is
    left out: a stuck motor's velocity is 0 whatever the estimate says.
    """
    band = BREAKAWAY_DEVIATIONS * kp * noise if math.isfinite(noise) and noise >= 0.0 \
        else math.inf
    return max(command_band, band)
