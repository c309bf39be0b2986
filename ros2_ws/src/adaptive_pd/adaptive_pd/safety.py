r"""Safety limits of the closed loop: what stops the motor, and the fault that says why.

Pure Python (``math`` only), no ROS imports. :class:`AdaptivePD` owns a
:class:`SafetyMonitor` (on by default); on any breach it commands 0 V until the fault is
cleared; the fault it latches is :class:`~adaptive_pd.fault.Fault` (re-exported here), and
the motion check steps the model of :mod:`adaptive_pd.motion_model`. The checks, each with a
setting of :class:`SafetySettings`:

- **position**: the measured position stays within ``position_margin`` of the range that the
  reference has covered so far, and within the absolute range [``position_min``,
  ``position_max``] (unbounded by default);
- **velocity**: the estimated velocity, less three of its deviations, stays within
  ``velocity_limit``;
- **tracking**: the tracking error \|theta* - theta\| stays within ``tracking_error_limit``;
- **motion**: the encoder moves when the model says the motor must (a dead encoder);
- **first motion**: the direction of the motor's first motion from rest against the sign of
  the voltage tells the sign of A (a motor wired the other way round); the controller's
  ``sign_policy`` decides what follows.

Model (paper eq. 4, with the estimator's constant offset c):
:math:`\ddot\theta + B\dot\theta + \mu\,\mathrm{sign}(\dot\theta) + c = A V`.
"""

import math
from typing import Any, Optional

from .fault import Fault
from .motion_model import rest_step
from .safety_settings import _check, SafetySettings

__all__ = ['ENCODER_DEVIATIONS', 'Fault', 'MOTION_DEVIATIONS', 'SafetyMonitor',
           'VELOCITY_DEVIATIONS']

#: The encoder has moved when the position differs from the anchor by more than this many
#: deviations of the position noise (the estimate's ``noise_std``, which is at least
#: q / sqrt(12) behind an encoder of step q). The difference of two samples has sqrt(2)
#: deviations, so this is 5.7 of them: white noise crosses it about once in 1e8 samples,
#: and behind an encoder it is 2.3 counts.
ENCODER_DEVIATIONS = 8.0
#: The model's drive is trusted to this many of A's relative deviations (the estimator
#: identifies mu to about A's relative deviation, so the margin is applied to
#: |A V - c| + mu): ten, as the estimator's own test of a creep from rest.
MOTION_DEVIATIONS = 10.0
#: The velocity check compares the estimate less this many of its deviations: the estimate
#: is beyond the limit with a one-sided probability of about 1e-3 at most by its noise.
VELOCITY_DEVIATIONS = 3.0


def _number(estimate: Any, name: str, default: float) -> float:
    """Attribute ``name`` of the estimate as a float (``default`` if missing or None)."""
    value = getattr(estimate, name, default) if estimate is not None else default
    if value.__class__ is float:
        return value
    try:
        return float(value)
    except (TypeError, ValueError):
        return default


class SafetyMonitor:
    r"""The checks of :class:`SafetySettings`, sample by sample; a breach latches a fault.

    Parameters
    ----------
    settings : SafetySettings, optional
        The limits; ``SafetySettings()`` by default.
    voltage_limit : float
        The amplifier's range, V, > 0 (``stall_timeout`` counts the time at or
        beyond half of it). Default 10 V.

    Notes
    -----
    **Motion check** (a dead encoder). The measured position is compared with an anchor,
    the position where the encoder last moved: it has moved when it differs from the anchor
    by more than :math:`D` = ``ENCODER_DEVIATIONS`` deviations of the position noise
    (the estimate's ``noise_std``; the larger of that now and at the anchor), and then
    the anchor moves to it. From the anchor on, a
    cautious model of the motor is run under the applied voltages: the exact
    response of :math:`\ddot\theta = d_c - B_c\dot\theta - \mu_c\,
    \mathrm{sign}(\dot\theta)` with stiction, where the drive :math:`d = A V - c` is trusted
    only to a relative margin :math:`m` = max(``motion_margin``, ``MOTION_DEVIATIONS``
    :math:`\sigma_A/|A|`), :math:`\mu_c = (1 + m)\mu`, :math:`B_c = (1 + m)\max(B, 0)`.
    Along the model's motion s, :math:`d_c` is the least favourable of
    :math:`s d - m|d|` for the voltage of the interval and for the one before (a drive
    late by up to a sample, or an electrical lag shorter than one, gives the motor either
    or a mix); from rest it is :math:`(1 - m)` times the smaller of the two when both have
    one sign (else 0), and the model breaks away only beyond ``motion_breakaway_ratio``
    :math:`\mu_c`.

    The model starts at the anchor with a speed :math:`v_0` the motor must have there, in
    the direction s of the encoder's last move (the estimate's velocity at the first
    anchor), or from rest. The estimate's velocity near a stop or a start is the output of
    the estimator's model, and off that model (an electrical lag, a command a sample late,
    a real drive's friction) it can be off by hundreds of its deviations, so it is used
    only where the encoder allows it. Over the interval :math:`\tau` since the anchor the
    encoder moved by :math:`\Delta`, the truth by :math:`|\Delta| \mp D`, so its mean speed
    along s is within :math:`[w_-, w_+] = (|\Delta| \mp D)/\tau`. With the largest drive
    :math:`\bar d = (1 + m)(|A|\bar V + |c|)` (:math:`\bar V` the largest \|command\| of the
    interval and of the sample before it), the motor decelerates at most at
    :math:`a = \bar d + (1 + m)(r\mu + B\bar v)` (:math:`r` = ``motion_breakaway_ratio``,
    friction the identification does not see, :math:`\bar v` the largest speed) and
    accelerates along s at most at :math:`g = \max(\bar d - (1 - m)\mu, 0)`. So its speed
    is at least :math:`w_- - a\tau/2` and at most
    :math:`U = \max(w_+ + g\tau/2, g\tau)` (the latter for a start or a turn within the
    interval). The estimate less three deviations, :math:`v_e = s\hat v - 3\sigma_v`, is
    used where :math:`v_e \le U`, less :math:`a h` (h the sample step: the motor may have
    stopped within the last sample, which the estimate's velocity at the sample does not
    show):

    .. math:: v_0 = \max(0,\ w_- - a\tau/2,\ v_e - a h \text{ if } v_e \le U).

    Behind fine encoders the encoder's bound rules out the estimate's velocity at a stop
    (the electrical lag of 0.05 ms behind an exact encoder: 7.6e-4 rad/s against a
    true -3.6e-4 rad/s, with a deviation of 3e-6 rad/s; the EMPS drive: 1.2e-3 m/s
    against the encoder's 3.9e-4 m/s at most); behind noise (:math:`D` = 8 mrad) its
    bounds are wide and the estimate's velocity, whose deviation there covers its error,
    decides.

    The real motor moves at least as far as this model. When the model's displacement
    exceeds :math:`D` and the encoder's (from the anchor) by more than :math:`D` in the
    model's direction, the encoder is dead (an encoder that moved against a model that
    itself stays within the band is not): the noise would have to hide :math:`D`, 5.7
    deviations of the difference of two samples, for a moving encoder to look like this.
    Behind a dead encoder the estimator's noise falls to its floor, and :math:`D` with it
    (faster), while the band that moves the anchor does not shrink (a frozen reading stays
    within it). It is armed only while the estimate is ready, with a finite deviation of A
    and a known noise (``A_std`` finite and ``noise_std`` > 0).

    The time this takes follows from the model: under a constant net drive
    :math:`n = (1 - m)|A V - c| - (1 + m)\mu > 0` from rest (where the drive also exceeds
    the breakaway level) or from a slow start, the model's displacement is
    :math:`x(t) = (n/B_c)(t - (1 - e^{-B_c t})/B_c) \approx n t^2/2` while
    :math:`B_c t \ll 1`, so the fault comes after

    .. math:: T = \sqrt{2 (D + \max(d, 0)) / n}

    plus at most one sample, where :math:`d \le D` is the frozen reading's offset from the
    anchor in the model's direction (its noise at the freeze); a motor moving at
    :math:`v_0` (above: the estimate's speed less three deviations and less :math:`a h`,
    0.1 rad/s for the paper's motor at 0.67 V and 0.5 rad/s, where the encoder allows it)
    gets there sooner, after at most :math:`(D + \max(d, 0))/v_0`. For the paper's motor
    (A = 61.13, mu = 34.74, m = 0.02) under the 1.6 V of the issue's dead-encoder run
    (\|A V\| = 98 rad/s^2, n = 60.6 rad/s^2) from rest, at most :math:`\sqrt{4D/n}`:
    23 ms with 1e-3 rad of noise (D = 8 mrad), 3.1 ms behind 2000 counts at the output
    (D = 1.45e-4 rad), one sample on exact data (D = 8e-9 rad). The true motor travels
    during T at most its speed at the freeze times T plus :math:`|A V|_{max} T^2/2`, and
    then coasts; :class:`Fault` reports the model's displacement and that bound.

    Its blind spot: a drive between (1 + m)/(1 - m) mu and the breakaway level on a motor
    whose speed :math:`v_0` is 0 (the estimate within three deviations and :math:`a h` of
    0, or ruled out by the encoder), where a motor with stiction can be stuck. Behind a
    dead encoder at the end of the paper's noisy move (1.1 s) the motor crept on at
    0.1 rad/s under 1.05 mu and no check fired.

    The model is trusted only once the estimator is ready (A, B, mu certified): before,
    its running mu can be far off (0 for a motor with mu = 547 rad/s^2 in the sweep, whose
    running A was half the truth), and so can its velocity. Before that, and at any time, a
    model-free check watches the encoder: a command at or beyond half the voltage limit
    for ``stall_timeout`` in all while the encoder stays within the larger of
    ``first_motion_distance`` and D of where it last moved is a fault too (a dead encoder
    before the switch or from the start, or a motor that cannot move).

    **First motion** (the sign of A). From the first sample's position the monitor waits
    until the position has moved by the larger of ``first_motion_distance`` and
    ``ENCODER_DEVIATIONS`` noise deviations. Friction only opposes motion, so a motor
    starting from rest under voltages of one sign s moves in the direction of s sign(A):
    the sign of A is the direction of that first motion times s. While the position has
    not moved that far a voltage of the other sign starts the count of s again (the motor
    is still at rest, to within the distance). It assumes no external force stronger than
    the drive (a hanging load that falls against a weak command). Exposed as
    :attr:`first_motion_sign`; the controller's ``sign_policy`` acts on it, and
    :attr:`first_motion_brake` gives what stops that motion soonest without the model: the
    opposite of the largest command of the run, for as long as the motion lasted (from the
    last sample still at the origin, to the noise: 3 deviations of a difference). Friction
    opposes the motion in both phases, so under that voltage the motor decelerates at least
    as fast as it accelerated, and stops within that time.

    **Inputs.** :meth:`check` takes the voltage applied over the interval that ends at the
    sample (the previous command, held), and never raises: non-finite inputs skip the
    checks that need them.
    """

    def __init__(self, settings: Optional[SafetySettings] = None,
                 voltage_limit: float = 10.0) -> None:
        self._settings = settings if settings is not None else SafetySettings()
        if not isinstance(self._settings, SafetySettings):
            raise ValueError(f'settings must be a SafetySettings, got {self._settings!r}')
        _check('voltage_limit', voltage_limit, 'V', 0.0, True)
        self._voltage_limit = float(voltage_limit)
        self.clear()

    @property
    def settings(self) -> SafetySettings:
        """The limits in use."""
        return self._settings

    @property
    def fault(self) -> Optional[Fault]:
        """The latched fault, or None."""
        return self._fault

    @property
    def first_motion_sign(self) -> int:
        """Sign of A from the first motion: +1, -1, or 0 while undecided."""
        return self._first_sign

    @property
    def first_motion_brake(self) -> tuple[float, float]:
        """Voltage [V] and duration [s] that stop the first motion (0, 0 while undecided)."""
        return self._brake

    @property
    def first_motion_reason(self) -> str:
        """How the first motion went, for a person ('' while undecided)."""
        return self._first_reason

    def clear(self) -> None:
        """Clear the fault and start every check over (anchors, reference range, sign)."""
        self._fault: Optional[Fault] = None
        self._last_t = math.nan
        self._reference_low = math.inf
        self._reference_high = -math.inf
        # Motion check: anchor position, time, and the cautious model from rest there.
        self._anchor = math.nan
        self._anchor_t = math.nan
        self._model_velocity = 0.0
        self._model_travel = 0.0
        self._anchor_speed = 0.0
        self._anchor_band = 0.0
        self._largest_voltage = 0.0
        # |voltage| over the sample that ended at the anchor, and the last voltage, V.
        self._voltage_before = math.inf
        self._last_voltage = math.nan
        # First motion: the first position, the sign of the voltage since, the decision.
        self._origin = math.nan
        self._run_sign = 0.0
        self._first_sign = 0
        self._first_reason = ''
        # The largest |command| of the run [V], the last time still at the origin [s], and
        # the brake (voltage [V], duration [s]) once the first motion is decided.
        self._run_peak = 0.0
        self._still_t = math.nan
        self._brake = (0.0, 0.0)
        # Stall check: where the encoder last moved, and the time under a strong command.
        self._stall_anchor = math.nan
        self._driven_time = 0.0

    def latch(self, fault: Fault) -> None:
        """Latch ``fault`` unless one is latched already (the first one is kept)."""
        if self._fault is None:
            self._fault = fault

    def check(self, t: float, position: float, reference_position: float,
              applied_voltage: float, estimate: Any) -> Optional[Fault]:
        """Run the checks on one sample; return the latched fault (None if there is none).

        Parameters
        ----------
        t : float
            Time of the sample, s.
        position : float
            Measured position, rad.
        reference_position : float
            theta*(t), rad.
        applied_voltage : float
            Voltage applied over the interval that ends at ``t``, V.
        estimate : EstimateLike or None
            The estimator's latest output: ``A``, ``B``, ``mu``, ``velocity`` and, where it
            has them, ``A_std``, ``velocity_std``, ``noise_std``, ``c``.

        Returns
        -------
        Fault or None
            The latched fault.
        """
        s = self._settings
        if self._fault is not None or not s.enabled:
            return self._fault
        if not (math.isfinite(t) and math.isfinite(position)):
            return None
        step = t - self._last_t if math.isfinite(self._last_t) else math.nan
        if math.isfinite(step) and step <= 0.0:
            return None  # a repeated or older sample: nothing new to judge
        self._last_t = t
        noise = _number(estimate, 'noise_std', 0.0)
        noise = noise if math.isfinite(noise) and noise > 0.0 else 0.0
        fault = (self._position(t, position, reference_position)
                 or self._velocity(t, estimate)
                 or self._motion(t, step, position, applied_voltage, estimate, noise))
        if fault is None:
            fault = self._stall(t, step, position, applied_voltage, noise)
        if fault is None:
            fault = self._first_motion(t, step, position, applied_voltage, noise)
        if fault is not None:
            self.latch(fault)
        return self._fault

    def _position(self, t: float, position: float,
                  reference: float) -> Optional[Fault]:
        """Check the position window, the absolute range and the tracking error."""
        s = self._settings
        if math.isfinite(reference):
            self._reference_low = min(self._reference_low, reference)
            self._reference_high = max(self._reference_high, reference)
            error = reference - position
            if abs(error) > s.tracking_error_limit:
                return Fault('tracking', t, (
                    f'tracking error {error:.4g} rad (reference {reference:.6g} rad, '
                    f'position {position:.6g} rad) beyond tracking_error_limit = '
                    f'{s.tracking_error_limit:g} rad'), (
                    ('error', error), ('reference_position', reference),
                    ('position', position), ('tracking_error_limit', s.tracking_error_limit)))
        low = self._reference_low - s.position_margin
        high = self._reference_high + s.position_margin
        if math.isfinite(self._reference_low) and not low <= position <= high:
            return Fault('position', t, (
                f'position {position:.6g} rad outside the window [{low:.6g}, {high:.6g}] rad: '
                f'position_margin = {s.position_margin:g} rad around the reference range '
                f'[{self._reference_low:.6g}, {self._reference_high:.6g}] rad'), (
                ('position', position), ('window_low', low), ('window_high', high),
                ('position_margin', s.position_margin)))
        if not s.position_min <= position <= s.position_max:
            return Fault('position', t, (
                f'position {position:.6g} rad outside [position_min, position_max] = '
                f'[{s.position_min:g}, {s.position_max:g}] rad'), (
                ('position', position), ('position_min', s.position_min),
                ('position_max', s.position_max)))
        return None

    def _velocity(self, t: float, estimate: Any) -> Optional[Fault]:
        """Check the velocity limit on the estimate less three of its deviations."""
        s = self._settings
        velocity = _number(estimate, 'velocity', math.nan)
        std = _number(estimate, 'velocity_std', 0.0)
        if not (math.isfinite(velocity) and math.isfinite(std) and std >= 0.0):
            return None
        if abs(velocity) - VELOCITY_DEVIATIONS * std > s.velocity_limit:
            return Fault('velocity', t, (
                f'velocity {velocity:.4g} rad/s (deviation {std:.2g} rad/s) beyond '
                f'velocity_limit = {s.velocity_limit:g} rad/s'), (
                ('velocity', velocity), ('velocity_std', std),
                ('velocity_limit', s.velocity_limit)))
        return None

    def _motion(self, t: float, step: float, position: float, voltage: float,
                estimate: Any, noise: float) -> Optional[Fault]:
        """Check that the encoder moves where the model says it must (see the class notes)."""
        s = self._settings
        distance = ENCODER_DEVIATIONS * noise
        moved = position - self._anchor
        model = self._model(estimate) if noise > 0.0 else None
        # The command of the interval before: the motor may feel it up to a sample late.
        previous, self._last_voltage = self._last_voltage, voltage
        if not math.isfinite(previous):
            previous = voltage
        if (not math.isfinite(self._anchor) or abs(moved) > max(distance, self._anchor_band)
                or not math.isfinite(step) or not s.motion_check):
            self._reanchor(t, step, position, voltage, estimate, model,
                           max(distance, self._anchor_band))
            self._anchor_band = distance
            return None
        if math.isfinite(voltage):
            self._largest_voltage = max(self._largest_voltage, abs(voltage))
        if model is None or not math.isfinite(voltage) or model[4] >= 1.0:
            # No model to trust: the motor may have slowed meanwhile, so the model goes on
            # from rest, from the same anchor.
            self._model_velocity = 0.0
            return None
        A, B, mu, offset, margin = model
        drive = self._cautious_drive(A * voltage - offset, A * previous - offset, margin)
        friction = (1.0 + margin) * max(mu, 0.0)
        viscous = (1.0 + margin) * max(B, 0.0)
        self._model_velocity, travel = rest_step(
            self._model_velocity, drive, friction, viscous, step, s.motion_breakaway_ratio)
        self._model_travel += travel
        # The motion of the model that the encoder has not shown, in the model's direction.
        unseen = math.copysign(1.0, self._model_travel) * (self._model_travel - moved)
        if abs(self._model_travel) <= distance or unseen <= distance:
            # The model must move the motor beyond the noise band itself: an encoder that
            # moved against a model at rest (within the band) is no dead encoder.
            return None
        elapsed = t - self._anchor_t
        bound = self._travel_bound(elapsed, abs(A) * self._largest_voltage + abs(offset),
                                   mu, offset, max(B, 0.0))
        return Fault('motion', t, (
            f'the encoder does not move: the model has the motor move '
            f'{self._model_travel:.3g} rad in {elapsed:.4g} s since it last moved (at least, '
            f'with the drive trusted to {100.0 * margin:.3g} %: |A V - c| = '
            f'{abs(A * voltage - offset):.4g} rad/s^2 against mu = {mu:.4g} rad/s^2 at '
            f'V = {voltage:.4g} V), the encoder {position - self._anchor:.3g} rad, within '
            f'its noise band of {distance:.3g} rad; by the model the motor travels at most '
            f'{bound:.3g} rad beyond the last position the encoder showed, until it rests at '
            f'0 V'), (
            ('model_travel', self._model_travel), ('encoder_travel', position - self._anchor),
            ('elapsed', elapsed), ('voltage', voltage), ('A', A), ('mu', mu),
            ('noise_band', distance), ('margin', margin), ('travel_bound', bound)))

    def _cautious_drive(self, drive: float, before: float, margin: float) -> float:
        r"""Return the drive the model moves under: the least favourable, trusted to m.

        ``drive`` is A V - c of the command over the interval, ``before`` that of the one
        before, rad/s^2 (a drive late by up to a sample, or an electrical lag shorter than
        one, gives the motor one of them or a mix). Along the model's motion s each is
        trusted to s d - m \|d\| and the smaller is taken; from rest only a drive of one
        sign in both moves the model, at the smaller (1 - m) \|d\|.
        """
        velocity = self._model_velocity
        if velocity != 0.0:
            direction = math.copysign(1.0, velocity)
            along = min(direction * drive - margin * abs(drive),
                        direction * before - margin * abs(before))
            return direction * along
        if drive * before <= 0.0:
            return 0.0
        return math.copysign((1.0 - margin) * min(abs(drive), abs(before)), drive)

    def _travel_bound(self, elapsed: float, drive: float, mu: float, offset: float,
                      viscous: float) -> float:
        """Most the motor can have travelled since the anchor, and coast at 0 V, rad.

        From the estimate's speed at the anchor (plus three deviations) v_a and the largest
        drive since, n = |A| max |V| + |c| (friction and damping only slow it):
        v_a T + n T^2 / 2 to now; then at 0 V from v = v_a + n T the coast, against the
        friction mu - |c| (v^2 / (2 (mu - |c|))) or the damping B alone (v / B), whichever
        is shorter.
        """
        speed = self._anchor_speed + drive * elapsed
        travel = self._anchor_speed * elapsed + 0.5 * drive * elapsed ** 2
        braking = max(mu, 0.0) - abs(offset)
        coast = speed * speed / (2.0 * braking) if braking > 0.0 else math.inf
        if viscous > 0.0:
            coast = min(coast, speed / viscous)
        return travel + coast

    def _model(self, estimate: Any) -> Optional[tuple[float, float, float, float, float]]:
        """Return the ready estimate's (A, B, mu, c) and the drive's margin m, or None."""
        if not bool(getattr(estimate, 'ready', False)):
            return None
        A = _number(estimate, 'A', math.nan)
        a_std = _number(estimate, 'A_std', math.inf)
        B = _number(estimate, 'B', math.nan)
        mu = _number(estimate, 'mu', math.nan)
        offset = _number(estimate, 'c', 0.0)
        isfinite = math.isfinite
        if not (A != 0.0 and isfinite(A) and isfinite(a_std) and a_std >= 0.0
                and isfinite(B) and isfinite(mu) and isfinite(offset)):
            return None
        margin = max(self._settings.motion_margin, MOTION_DEVIATIONS * a_std / abs(A))
        return A, B, mu, offset, margin

    def _reanchor(self, t: float, step: float, position: float, voltage: float,
                  estimate: Any, model: Optional[tuple[float, float, float, float, float]],
                  band: float) -> None:
        """Anchor the model at the encoder's new position, with a speed the motor must have.

        In the direction s of the encoder's last move (of the estimate's velocity at the
        first anchor) the model starts with the larger of the encoder's least speed and the
        estimate's (see the class notes), or from rest.
        """
        moved = position - self._anchor
        velocity = _number(estimate, 'velocity', 0.0)
        spread = VELOCITY_DEVIATIONS * _number(estimate, 'velocity_std', 0.0)
        known = math.isfinite(velocity) and math.isfinite(spread) and spread >= 0.0
        estimated = abs(velocity) + spread if known else math.inf
        low, high, deceleration = self._encoder_speeds(t, position, voltage, model, band,
                                                       estimated)
        self._voltage_before = abs(voltage) if math.isfinite(voltage) else math.inf
        direction = math.copysign(1.0, moved if math.isfinite(moved) else velocity)
        self._anchor = position
        self._anchor_t = t
        # The most it can be, by whichever bound is larger (the encoder's covers an
        # estimate off the model; it is inf without an anchor or a model).
        self._anchor_speed = max(estimated, high) if math.isfinite(high) else estimated
        self._largest_voltage = 0.0
        speed = 0.0
        if model is not None:
            speed = max(speed, low)
            estimated_low = direction * velocity - spread if known else -math.inf
            if estimated_low <= high and math.isfinite(step):
                speed = max(speed, estimated_low - deceleration * step)
        self._model_velocity = direction * speed
        self._model_travel = 0.0

    def _encoder_speeds(self, t: float, position: float, voltage: float,
                        model: Optional[tuple[float, float, float, float, float]],
                        band: float, estimated: float) -> tuple[float, float, float]:
        r"""Return the least and most speed at ``t`` by the encoder, and the deceleration.

        With V the largest \|command\| over the interval tau since the anchor and the sample
        before it (a drive late by up to a sample), the drive is at most
        d = (1 + m)(\|A\| V + \|c\|). The largest deceleration the motor can have had is
        a = d + (1 + m)(r mu + B v), r = ``motion_breakaway_ratio`` (friction the
        identification does not see), v the largest speed; the largest acceleration along
        its motion g = max(d - (1 - m) mu, 0). The encoder moved by Delta, the truth by
        \|Delta\| -+ D at most (D: ``band``), so its mean speed along Delta is within
        [w_lo, w_hi] = (\|Delta\| -+ D) / tau. Then the speed at the end is at least
        w_lo - a tau / 2, and at most w_hi + g tau / 2, or g tau if the motor started (or
        turned) within the interval. (0, inf) without an anchor, and a = inf without a
        model; v is ``estimated`` at the first anchor.
        """
        if model is None:
            return 0.0, math.inf, math.inf
        A, B, mu, offset, margin = model
        largest = max(self._largest_voltage, self._voltage_before,
                      abs(voltage) if math.isfinite(voltage) else math.inf)
        drive = (1.0 + margin) * (abs(A) * largest + abs(offset))
        friction = max(mu, 0.0)
        forces = drive + (1.0 + margin) * self._settings.motion_breakaway_ratio * friction
        viscous = (1.0 + margin) * max(B, 0.0)
        tau = t - self._anchor_t
        travel = abs(position - self._anchor)
        if not (tau > 0.0 and math.isfinite(travel)):
            return 0.0, math.inf, forces + (viscous * estimated if viscous > 0.0 else 0.0)
        mean_low, mean_high = (travel - band) / tau, (travel + band) / tau
        deceleration = forces + viscous * (mean_high + 0.5 * forces * tau)
        gain = max(drive - (1.0 - margin) * friction, 0.0)
        high = max(mean_high + 0.5 * gain * tau, gain * tau)
        return mean_low - 0.5 * deceleration * tau, high, deceleration

    def _stall(self, t: float, step: float, position: float, voltage: float,
               noise: float) -> Optional[Fault]:
        """Check that a strong command moves the encoder within ``stall_timeout``."""
        distance = max(self._settings.first_motion_distance, ENCODER_DEVIATIONS * noise)
        moved = position - self._stall_anchor
        if not abs(moved) <= distance:  # also the first sample, anchored at nan
            self._stall_anchor = position
            self._driven_time = 0.0
            return None
        if math.isfinite(step) and abs(voltage) >= 0.5 * self._voltage_limit:
            self._driven_time += step
        timeout = self._settings.stall_timeout
        if self._driven_time < timeout:
            return None
        return Fault('motion', t, (
            f'the encoder does not move under a strong command: at or beyond half the '
            f'voltage limit ({0.5 * self._voltage_limit:g} V) for {self._driven_time:.4g} s '
            f'in all (stall_timeout = {timeout:g} s) the encoder moved {moved:+.3g} rad, '
            f'within {distance:.3g} rad: a dead encoder, or a motor that cannot move'), (
            ('driven_time', self._driven_time), ('encoder_travel', moved),
            ('distance', distance), ('stall_timeout', timeout)))

    def _first_motion(self, t: float, step: float, position: float, voltage: float,
                      noise: float) -> Optional[Fault]:
        """Decide the sign of A from the first motion (see the class notes)."""
        if self._first_sign != 0:
            return None
        if not math.isfinite(self._origin):
            self._origin = position
            self._still_t = t
            return None
        if not math.isfinite(voltage):
            return None
        moved = position - self._origin
        distance = max(self._settings.first_motion_distance, ENCODER_DEVIATIONS * noise)
        sign = math.copysign(1.0, voltage) if voltage != 0.0 else 0.0
        if abs(moved) <= distance:
            if sign != 0.0:
                if sign != self._run_sign:
                    self._run_peak = 0.0
                self._run_sign = sign
                self._run_peak = max(self._run_peak, abs(voltage))
            if abs(moved) <= 3.0 * math.sqrt(2.0) * noise:
                self._still_t = t
            return None
        if self._run_sign == 0.0 or sign == -self._run_sign:
            # Moved with no voltage yet (pushed, or a motion from before), or under voltages
            # of both signs: nothing to tell the sign from; count from here.
            self._origin = position
            self._still_t = t
            self._run_sign = sign
            self._run_peak = abs(voltage)
            return None
        self._run_peak = max(self._run_peak, abs(voltage))
        self._brake = (-self._run_sign * self._run_peak, t - self._still_t)
        self._first_sign = 1 if moved * self._run_sign > 0.0 else -1
        self._first_reason = (
            f'the position moved {moved:+.3g} rad from {self._origin:.6g} rad under a '
            f'{"positive" if self._run_sign > 0.0 else "negative"} command')
        return None
