"""Settings of the safety limits of the closed loop, one ROS parameter each.

Pure Python (``math`` only), no ROS imports: :class:`SafetySettings`, the limits that
:class:`adaptive_pd.safety.SafetyMonitor` checks (see :mod:`adaptive_pd.safety` for what each
check does), declared as the controller's ``safety.*`` parameters.
"""

from dataclasses import dataclass
import math

from dc_motor_common.parameters import parameter

__all__ = ['SafetySettings']


def _check(name: str, value: object, unit: str, low: float, strict: bool,
           infinite: bool = False) -> None:
    """Raise ValueError naming the parameter unless value is a float in range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name} = {value!r} must be a number [{unit}]')
    if math.isnan(value) or (math.isinf(value) and not infinite):
        raise ValueError(f'{name} = {value!r} must be '
                         f'{"a number, not NaN" if infinite else "finite"} [{unit}]')
    ok = value > low if strict else value >= low
    if not ok:
        raise ValueError(f'{name} = {value!r} is out of range: must be '
                         f'{">" if strict else ">="} {low:g} [{unit}]')


@dataclass(frozen=True)
class SafetySettings:
    r"""Settings of :class:`SafetyMonitor`; every limit is on by default, with a wide value.

    Parameters
    ----------
    enabled : bool
        Run the checks at all. Default True.
    position_margin : float
        The measured position must stay within this distance of the range
        [min theta*, max theta*] of the reference positions seen so far, rad; > 0, inf
        disables. Default pi rad (half a turn beyond wherever the reference has been).
    position_min, position_max : float
        Absolute range of the measured position, rad; -inf and inf (the defaults) leave it
        unbounded; ``position_min < position_max``.
    velocity_limit : float
        Largest speed, rad/s; > 0, inf disables. Breached when the estimate's \|theta'\|
        less three of its deviations (``velocity_std``) exceeds it. Default 100 rad/s
        (about 16 turns/s).
    tracking_error_limit : float
        Largest \|theta* - theta\| of the measured position, rad; > 0, inf disables.
        Default 2 rad, ten times the paper's initial error of 0.2 rad.
    motion_check : bool
        Fault when the model says the motor must have moved and the encoder has not (see
        :class:`SafetyMonitor`). Default True.
    motion_margin : float
        Least relative margin of the model's drive in the motion check,
        dimensionless, in [0, 1): the drive \|A V - c\| is lowered and mu raised by this
        fraction of \|A V - c\| + mu (or by ``MOTION_DEVIATIONS`` of A's relative
        deviation, if larger). 0.02 by default: ten times the estimator's consistency
        tolerance of 0.2 %, the bias its identification can keep on exact data, where the
        deviations are about 0.
    motion_breakaway_ratio : float
        The motion check's model breaks away from rest only where the drive exceeds this
        many times its mu (a static friction that the identification of the Coulomb
        level does not see), dimensionless, >= 1. Default 1.5. The same friction bounds the
        deceleration by which the encoder's last move bounds the speed at the anchor. A
        motor the model knows to be moving (at the anchor, the estimate's speed less three
        deviations and less a sample's largest deceleration, where the encoder allows that
        speed) is slowed by the Coulomb level alone, so a dead encoder while moving is
        caught down to a drive (1 + m) / (1 - m) = 1.04 times mu.
    first_motion_distance : float
        Least displacement from the first position that counts as the motor's first motion
        for the sign of A, rad; > 0. The larger of this and ``ENCODER_DEVIATIONS`` noise
        deviations of the estimate is used. Default 5e-3 rad: five deviations of the
        difference of two samples of the paper's 1e-3 rad noise before the estimator knows
        the noise, and 80 counts of the 2000-count encoder at the gear's output.
    stall_timeout : float
        Longest time in all that the command may be at or beyond half the voltage limit
        while the encoder stays within ``first_motion_distance`` (or eight noise
        deviations) of where it last moved, s; > 0, inf disables. It needs no model, so it
        covers a dead encoder before the estimator is ready. Default 0.1 s: the weakest
        motor of the sweep (A = 10 rad/(V s^2), mu = 40 rad/s^2) moves 8 mrad in 16 ms at
        10 V. The paper's motor, driven at 10 V behind a dead encoder, travels about 2 rad
        in that time and coasts about 1.5 rad more at 0 V.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the allowed range.
    """

    enabled: bool = parameter(
        True, 'Run the safety checks (a breach commands 0 V and latches a fault until '
        '~/clear_fault)')
    position_margin: float = parameter(
        math.pi, 'The measured position must stay within this distance of the range the '
        'reference has covered; inf disables', 'rad', lower=0.0, upper=math.inf,
        constraints='> 0')
    position_min: float = parameter(
        -math.inf, 'Lower end of the absolute range of the measured position; -inf: none',
        'rad', lower=-math.inf, upper=math.inf, constraints='< position_max')
    position_max: float = parameter(
        math.inf, 'Upper end of the absolute range of the measured position; inf: none',
        'rad', lower=-math.inf, upper=math.inf, constraints='> position_min')
    velocity_limit: float = parameter(
        100.0, 'Largest speed: the estimate less three of its deviations beyond it is a '
        'fault; inf disables', 'rad/s', lower=0.0, upper=math.inf, constraints='> 0')
    tracking_error_limit: float = parameter(
        2.0, 'Largest |reference - measured position|; inf disables', 'rad', lower=0.0,
        upper=math.inf, constraints='> 0')
    motion_check: bool = parameter(
        True, 'Fault when the identified model says the motor must have moved and the '
        'encoder has not (a dead encoder)')
    motion_margin: float = parameter(
        0.02, 'Least relative margin of the drive in the motion check (the drive is trusted '
        "to this fraction, or to ten of A's relative deviations)", 'dimensionless',
        lower=0.0, upper=1.0, constraints='< 1')
    motion_breakaway_ratio: float = parameter(
        1.5, "The motion check's model breaks away from rest only beyond this many times mu "
        '(static friction the identification does not see)', 'dimensionless', lower=1.0,
        upper=math.inf)
    first_motion_distance: float = parameter(
        5e-3, 'Least displacement that counts as the first motion (the sign of A), or as a '
        'motion in the stall check; eight noise deviations if larger', 'rad', lower=0.0,
        upper=math.inf, constraints='> 0')
    stall_timeout: float = parameter(
        0.1, 'Longest time in all at or beyond half the voltage limit while the encoder does '
        'not move by first_motion_distance; inf disables', 's', lower=0.0, upper=math.inf,
        constraints='> 0')

    def __post_init__(self) -> None:
        """Validate every field (see the class docstring)."""
        for name in ('enabled', 'motion_check'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'{name} = {getattr(self, name)!r} must be a bool')
        _check('position_margin', self.position_margin, 'rad', 0.0, True, infinite=True)
        _check('position_min', self.position_min, 'rad', -math.inf, False, infinite=True)
        _check('position_max', self.position_max, 'rad', -math.inf, False, infinite=True)
        if not self.position_min < self.position_max:
            raise ValueError(
                f'position_min = {self.position_min!r} rad must be < position_max = '
                f'{self.position_max!r} rad')
        _check('velocity_limit', self.velocity_limit, 'rad/s', 0.0, True, infinite=True)
        _check('tracking_error_limit', self.tracking_error_limit, 'rad', 0.0, True,
               infinite=True)
        _check('motion_margin', self.motion_margin, '-', 0.0, False)
        if not self.motion_margin < 1.0:
            raise ValueError(
                f'motion_margin = {self.motion_margin!r} is out of range: must be < 1 [-]')
        _check('motion_breakaway_ratio', self.motion_breakaway_ratio, '-', 1.0, False)
        _check('first_motion_distance', self.first_motion_distance, 'rad', 0.0, True)
        _check('stall_timeout', self.stall_timeout, 's', 0.0, True,
               infinite=True)
