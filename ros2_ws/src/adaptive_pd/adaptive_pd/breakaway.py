r"""Breakaway compensation: push a motor stuck away from its target until it moves.

Pure Python (``math`` only), no ROS imports; :class:`adaptive_pd.control.AdaptivePD` calls it
once per update after the switch to identified gains.

Why
---
The law's Coulomb compensation :math:`(\mu/A)\,\sigma` cancels the friction of a moving
motor. A real motor at rest holds until the drive exceeds its static (breakaway) friction
:math:`\mu_s \ge \mu`; at rest the law's drive is :math:`A k_p |e| + \mu`, so the motor stays
stuck wherever :math:`|e| \le (\mu_s - \mu)/(A k_p) = (\mu_s - \mu)/a^2`: a dead zone of
0.1 rad for the paper's motor with :math:`\mu_s = 1.3\mu` and a = 10 1/s. A friction that is
larger in one direction, or a load offset the estimator does not identify, leaves the same
dead zone on one side. A pure PD has no term that grows with the time spent there.

Mechanism
---------
The compensation adds a boost :math:`b \ge 0` in the direction of the PD command while the
motor is *stuck*: it has not moved for one time constant of the closed loop, and the PD
command is outside its noise band (the target is not reached as far as the data can tell).
The boost grows at the rate :math:`(\mu/A)/T_r` (``ramp_time`` :math:`T_r`, s), so a static
friction of :math:`r\mu` is overcome after at most :math:`(r - 1) T_r` of ramp; it is capped
at :math:`(r_{max} - 1)\,\mu/A` (``max_ratio``), which also bounds its windup. When the motor
moves the boost drops to 0 at once: a moving motor has Coulomb friction, which the law
already cancels, so the boost acts only for the detection delay after the breakaway.

The boost at which a breakaway was detected, added to the PD command and the Coulomb
compensation, is the breakaway voltage of that direction (an upper bound: the boost grew
during the detection delay). It is learned per direction and reported
(:attr:`BreakawayCompensation.breakaway_voltage`); the next ramp in that direction starts
from the boost that voltage needs at the new PD command, less half the learned excess
:math:`V_s - \mu/A`, so that it starts below the breakaway level as long as the detection
delay is shorter than half the ramp time of that excess.

Motion and rest
---------------
The motor is at rest while every measured position since the last detected motion lies
within ``detect_deviations`` noise deviations of their mean (one-sided tests fail only
rarely: 0.13 % of the samples for 3 deviations of Gaussian noise; a false motion only restarts
the ramp). An exact encoder (noise 0) sees any motion; a quantizing encoder (its noise
deviation is a count over sqrt(12)) sees every count, since 3 deviations are 0.87 count.
The motor counts as stuck once it has been at rest for ``settle_time`` (the law's time
constant 1/a: a motor that the linear loop is still bringing in moves by more than the
noise in that time unless it is within the noise of the target).

The boost is 0 whenever the proportional command lies inside its noise band (two
deviations of the position, ``adaptive_pd.noise_bands.BREAKAWAY_DEVIATIONS``, at least the
law's ``command_band``): there the motor is at the target as well as the data can tell. The
deviation is that of what the data tell of the rest position. Where the readings since the
rest began spread over three levels or more, their errors are the noise's, and their mean
averages it: the deviation of the position in the error (the estimator's ``position_std``,
the noise over sqrt(n) for n readings). Where they lie on one or two levels (a quantizing
encoder at rest reads one count over and over, or the two around a position near their
boundary, when its noise deviation makes three of them more than a count) their mean is no
closer to the position than one reading, which lies anywhere within half a count of it: one
reading's deviation, a count over sqrt(12), two of which are 0.58 count, so that a motor
whose count reads the target rests rather than hunting between the two counts around it.
Holding to one reading's band under Gaussian noise would leave a motor wherever it first
stops within two deviations of the noise, ten times the mean's after 50 readings. A motor
settled inside the band is *holding*
(:attr:`BreakawayCompensation.holding`): the law then leaves out the Coulomb compensation
too, so that the command at rest does not chatter with the sign of the noise.

A hop
-----
Between a breakaway and its detection the boost accelerates the motor beyond what the
Coulomb compensation cancels. If the linear loop would carry that speed past the target
(see :meth:`BreakawayCompensation._hop`), the compensation is withheld until friction has
stopped the motor: a hop near the target moves about the detection distance (one count
behind an encoder, three noise deviations) instead of swinging across the target and
sticking on the other side, which would be a hunting limit cycle.
"""

from __future__ import annotations

import math
from typing import Dict

__all__ = ['BreakawayCompensation']


def _direction(value: float) -> int:
    """-1, 0 or 1: the sign of value."""
    return (value > 0.0) - (value < 0.0)


class BreakawayCompensation:
    r"""State of the breakaway boost of one controller (see the module docstring).

    Parameters
    ----------
    ramp_time : float
        Time the boost takes to grow by the Coulomb compensation mu/A while stuck, s; > 0.
    max_ratio : float
        Largest static over Coulomb friction the boost overcomes, dimensionless; >= 1.
    detect_deviations : float
        Displacement from the rest mean that counts as motion, in noise deviations; > 0.

    Raises
    ------
    ValueError
        If a parameter is non-finite or out of range.
    """

    def __init__(self, ramp_time: float, max_ratio: float,
                 detect_deviations: float = 3.0) -> None:
        if not (math.isfinite(ramp_time) and ramp_time > 0.0):
            raise ValueError(f'ramp_time = {ramp_time!r} s must be finite and > 0')
        if not (math.isfinite(max_ratio) and max_ratio >= 1.0):
            raise ValueError(f'max_ratio = {max_ratio!r} must be finite and >= 1')
        if not (math.isfinite(detect_deviations) and detect_deviations > 0.0):
            raise ValueError(f'detect_deviations = {detect_deviations!r} must be finite and > 0')
        self._ramp_time = ramp_time
        self._max_ratio = max_ratio
        self._detect = detect_deviations
        self._learned: Dict[int, float] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the rest, the boost and the learned breakaway voltages."""
        self._learned.clear()
        self._brake_until = -math.inf
        self._braking = False
        self._restart()

    def _restart(self) -> None:
        """Start a new rest (after a motion): no anchor, no boost."""
        self._t = math.nan
        self._rest_start = math.nan
        self._count = 0
        self._mean = 0.0
        self._low, self._high = math.inf, -math.inf
        self._spread = False
        self._boost = 0.0
        self._push = 0
        self._ramping = False
        self._holding = False

    @property
    def boost(self) -> float:
        """Magnitude of the last boost, V (>= 0)."""
        return self._boost

    @property
    def stuck(self) -> bool:
        """True while the boost acts (the motor is held by its static friction)."""
        return self._ramping

    @property
    def holding(self) -> bool:
        """True while the motor rests at the target (settled, the error inside its band).

        There the law needs no friction compensation: the motor holds by its static
        friction, and a compensation that follows the sign of a PD command inside its noise
        band would only swing between +-mu/A (and, where the friction is lower in one
        direction than the compensation, break the motor away from the target).
        """
        return self._holding

    @property
    def braking(self) -> bool:
        """True while a hop that would pass the target is braked by friction (``_hop``).

        The law then leaves out the friction compensation, whatever the sign of the
        velocity: the compensation follows the motion, so it would cancel the friction that
        stops the hop.
        """
        return self._braking

    @property
    def withholds_compensation(self) -> bool:
        """True while the law leaves out its friction compensation: holding or braking."""
        return self._holding or self._braking

    def breakaway_voltage(self, direction: int) -> float:
        """Learned breakaway voltage in a direction (+1, -1), V (NaN until one is seen)."""
        return self._learned.get(_direction(direction), math.nan)

    def update(self, t: float, position: float, noise_std: float, error_voltage: float,
               command_band: float, coulomb_voltage: float, gain: float,
               bandwidth: float, mean_band: float = math.nan) -> float:
        """Return the boost to add to the command at t, V (signed, |.| <= the cap).

        Parameters
        ----------
        t : float
            Time of the sample, s (a step that is not positive grows nothing).
        position : float
            Measured position, rad.
        noise_std : float
            Standard deviation of the position noise, rad (>= 0; otherwise no boost).
        error_voltage : float
            Proportional part of the command, kp e, V: its sign is the direction to push.
        command_band : float
            Noise band of ``error_voltage`` from one sample's noise, V (>= 0): no boost
            inside it.
        mean_band : float
            Noise band of ``error_voltage`` from the deviation of the position in the error
            (the mean of the readings since the rest began), V; NaN when there is none. It
            replaces ``command_band`` where it is narrower and the readings since the rest
            began lie on three levels or more (module docstring, Motion and rest).
        coulomb_voltage : float
            Coulomb compensation mu/A of the law, V (> 0; otherwise no boost).
        gain : float
            Input gain A of the model, rad/(V s^2) (> 0; otherwise no boost).
        bandwidth : float
            The law's double pole a, 1/s (> 0; otherwise no boost).

        Returns
        -------
        float
            Boost, V: 0, the direction of ``error_voltage`` times a value in
            (0, (max_ratio - 1) coulomb_voltage]; 0 while braking a hop
            (:attr:`braking`).
        """
        values = (t, position, noise_std, error_voltage, command_band, coulomb_voltage, gain,
                  bandwidth)
        if not all(math.isfinite(value) for value in values) or noise_std < 0.0 \
                or coulomb_voltage <= 0.0 or gain <= 0.0 or bandwidth <= 0.0:
            self.reset()
            return 0.0
        step = t - self._t if math.isfinite(self._t) else 0.0
        step = step if step > 0.0 else 0.0
        self._t = t
        deviation = position - self._mean
        if self._count > 0 and abs(deviation) > self._detect * noise_std:
            if self._ramping and _direction(deviation) == self._push:
                self._hop(t, abs(deviation), abs(error_voltage), coulomb_voltage, gain,
                          bandwidth)
            self._restart()
            self._t = t
        if self._count == 0:
            self._rest_start = t
        self._count += 1
        self._mean += (position - self._mean) / self._count
        # Readings on one or two levels since the rest began (a quantizing encoder: one
        # count, or the two around a position near their boundary): their mean knows the
        # position no better than one of them. Readings on three levels or more spread
        # their noise, and their mean averages it.
        low, high = self._low, self._high
        if position < low or position > high:
            self._spread = self._spread or low < high
            self._low = position if position < low else low
            self._high = position if position > high else high
        elif low < position < high:
            self._spread = True
        if self._spread and mean_band < command_band:
            command_band = mean_band
        self._braking = t < self._brake_until
        if self._braking:
            # Friction stops the hop by brake_until: from then on the motor is known stuck.
            self._rest_start = -math.inf
            self._holding = False
            return 0.0
        direction = _direction(error_voltage) if abs(error_voltage) > command_band else 0
        settled = t - self._rest_start >= 1.0 / bandwidth
        self._holding = direction == 0 and settled
        if direction == 0:
            self._boost, self._push, self._ramping = 0.0, 0, False
            return 0.0
        if direction != self._push:
            self._boost, self._push, self._ramping = 0.0, direction, False
        if not settled:
            return 0.0
        if self._ramping:
            self._boost += coulomb_voltage * step / self._ramp_time
        else:
            self._boost = self._start(direction, abs(error_voltage), coulomb_voltage)
            self._ramping = True
        self._boost = min(self._boost, (self._max_ratio - 1.0) * coulomb_voltage)
        return direction * self._boost

    def _hop(self, t: float, displacement: float, error_magnitude: float,
             coulomb_voltage: float, gain: float, bandwidth: float) -> None:
        """Learn the breakaway voltage of a detected breakaway; brake it if it overshoots.

        Between the breakaway and its detection ``displacement`` later the net acceleration
        was alpha = A (boost + kp |e|) (the Coulomb part cancelled), so the motor moves at
        v1 = sqrt(2 alpha displacement). From there the linear loop (double pole at -a)
        passes the target when v1 >= a |e| = A kp |e| / a; then the compensation is
        withheld until friction alone has stopped it, v1 / (A mu/A) later.
        """
        self._learned[self._push] = error_magnitude + coulomb_voltage + self._boost
        speed = math.sqrt(2.0 * gain * (self._boost + error_magnitude) * displacement)
        if speed >= gain * error_magnitude / bandwidth:
            self._brake_until = t + speed / (gain * coulomb_voltage)

    def _start(self, direction: int, pd_magnitude: float, coulomb_voltage: float) -> float:
        """Boost a new push starts from, V: below the learned breakaway (module docstring)."""
        learned = self._learned.get(direction)
        if learned is None:
            return 0.0
        excess = learned - coulomb_voltage
        return max(0.0, learned - pd_magnitude - coulomb_voltage - 0.5 * excess)
