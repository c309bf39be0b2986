"""The states near rest: standstill, the motion from rest, and stops, by the hybrid model.

The velocity, acceleration and position of :class:`~algebraic_estimator.AlgebraicEstimator`
at the newest sample. In motion they are the window filters' (``states.py``); where a change
of the friction may lie inside the filters' window (a stop, a rest, a start from rest) they
are the hybrid model's (``hybrid.py``), carried from a known state under the known voltages,
and the position at rest is the mean of the samples since the stop
(``docs/derivation.md``, section 8).
"""

import math
from typing import Optional, Tuple

from .base import EstimatorBase
from .hybrid import acceleration_at, hybrid_step, VelocityEnvelope
from .noise import DIRECTION_DEVIATIONS, MISFIT_FLOOR, MOTION_DEVIATIONS
from .states import model_free_states, StateObserver

#: Standstill is possible while |A V - c| <= mu (1 + STANDSTILL_MARGIN), dimensionless. At
#: rest under compensation the controller's command is the compensation mu / A plus a PD
#: command inside its dead zone of three noise deviations; with 1e-3 rad of noise that PD
#: command reaches a few hundredths of mu / A, where the motor sticks and slips by less than
#: the noisy slope resolves. The margin covers that command; a wider one would take a motor
#: still coasting at the end of a move for stuck. A choice of the method, not derived: the
#: estimator does not know the controller's dead zone.
STANDSTILL_MARGIN = 0.03


class NearRestStates(EstimatorBase):
    """Velocity, acceleration and position: the filters' in motion, the model's near rest."""

    def _position(self) -> Tuple[float, float]:
        """Position at the newest sample and its deviation per unit position noise.

        While the motor moves it is the sample itself (gain 1). From a standstill decision
        of :meth:`_states` on, until the window filters take over again, the model knows the
        motion from rest: none while stuck, its displacement D since the rest began while it
        starts (:meth:`_from_rest`). So each measured sample j gives the rest position
        theta_j - D_j, and the position now is the mean of the last n of those (at most
        ``state_window``) plus D: gain 1/sqrt(n), exact on exact data. A bridged sample is a
        prediction, not a measurement: it is not averaged.
        """
        theta, _, _, measured = self._recent[-1]
        if self._launch is None:
            self._rest.clear()
            return theta, 1.0
        if measured:
            self._rest.append(theta - self._displacement)
        if not self._rest:
            return theta, 1.0
        return (math.fsum(self._rest) / len(self._rest) + self._displacement,
                1.0 / math.sqrt(len(self._rest)))

    def _states(self, voltage: float, friction: Optional[Tuple[float, float]],
                noise: float) -> Tuple[float, float, float]:
        """Velocity, acceleration and the velocity's noise gain (1/s) at the newest sample."""
        s = self._settings
        if friction is None or not math.isfinite(noise):
            self._launch = None  # not identified (any more): no model to start from rest with
            self._straddle = 0
            self._envelope = None
        if s.state_method == 'numerical':
            numerical = self._numerical.estimate()
            if numerical is None:
                return 0.0, 0.0, math.inf
            return numerical[0], numerical[1], self._numerical.velocity_noise_gain
        limit = self._state_n if self._identified else self._initial_n
        if not self._identified and s.initial_state_model == 'model-free':
            window = self._observer.window_samples(limit)
            if window is None or window[1].size < 6:
                return 0.0, 0.0, math.inf
            return model_free_states(window[0], window[1], self._h)
        if (self._identified and self._segment_age is not None
                and self._segment_age >= StateObserver.MIN_WINDOW):
            # The filters' premise, one friction over the window: not before the motion began.
            limit = min(limit, self._segment_age)
        if not self._observer.has_window(limit):
            return 0.0, 0.0, math.inf
        self._model_doubt = 0.0
        slope: Optional[Tuple[bool, float]] = None
        if friction is not None and math.isfinite(noise):
            envelope = self._follow_envelope(voltage, friction)
            if self._launch is None and envelope is not None and envelope.at_rest:
                # The model's stop: a rest from this sample on (as a standstill decision).
                self._envelope = None
                self._straddle = 0
                self._rest.clear()
                self._displacement = 0.0
                self._launch = (0.0, 0)
                return 0.0, 0.0, 0.0
            slope = self._rest_slope(voltage, friction, noise)
            if slope is not None and slope[0]:
                # The model's standstill: 0 whatever the noise, hence no noise gain.
                last = self._last
                if self._launch is None and last is not None and (
                        abs(last.velocity) > MOTION_DEVIATIONS * last.velocity_std):
                    # Right after a motion the filters saw clearly (four deviations) this may
                    # be a slow coast that passed the slope test: no rest to start a motion
                    # from rest with (it would say 0 while the motor coasts on). A real stop
                    # is at rest on the next decision as well, and starts there.
                    return 0.0, 0.0, 0.0
                if self._launch is not None and self._creep_known(voltage, friction):
                    # A rest that goes on: the model from rest carries it where it knows the
                    # drive beyond the friction (see _creep_known), 0 while that drive is
                    # negative, a creep where the compensated command at rest holds it just
                    # above mu, too slow for the slope yet. Restarted from 0 at every such
                    # sample, the model would run a few samples behind the creep, the trend
                    # test would hand the states to window filters straddling the start, and
                    # their velocity would set the sign of the compensation.
                    started = self._from_rest(voltage, friction)
                    if started is not None and self._rest_agrees(noise):
                        return started
                    self._launch = None  # the samples disagree with it: a new rest
                if self._launch is None:
                    self._rest.clear()
                    self._displacement = 0.0
                self._straddle = 0
                self._launch = (0.0, 0)
                return 0.0, 0.0, 0.0
            started = self._from_rest(voltage, friction)
            if started is not None:
                if self._rest_agrees(noise):
                    return started
                # The motor moves otherwise than the model from rest says, and the window
                # filters' window still holds the rest, where the friction was not
                # mu sign(theta'). Until their window is wholly in the motion, the model-free
                # slope of the recent samples, where its noise is below mu h (the velocity
                # one sample of misread friction makes): behind an encoder, or with a lot of
                # friction. Where the slope is noisier than that, the filters.
                assert self._launch is not None
                remaining = self._state_n - self._launch[1]
                self._launch = None
                sloped = self._sloped(voltage, friction)
                if noise * sloped[2] < friction[0] * self._h:
                    self._straddle = remaining - 1
                    return sloped
            if self._straddle > 0:
                self._straddle -= 1
                return self._sloped(voltage, friction)
        # The window filters' states, computed only where the model has not decided the
        # states above (at rest they are a third of a sample's cost, and not reported).
        states = self._observer.estimate(limit)
        assert states is not None  # the window is there (has_window)
        velocity, acceleration, _ = states
        gain = self._observer.noise_gain(limit)
        if friction is not None and math.isfinite(noise):
            if slope is not None:
                # Near standstill the friction may change inside the window (stick, slip):
                # the window filters' premise. Their disagreement with the model-free slope
                # is reported as an uncertainty of the velocity (its sign, above all).
                self._model_doubt = abs(velocity - slope[1])
            envelope = self._envelope
            if (envelope is not None and envelope.may_rest and self._launch is None
                    and self._straddle == 0 and self._model_carries(envelope, noise)):
                # The motor may have stopped since the last estimate the filters made wholly
                # in the motion: their window may straddle the stop, where the friction is
                # not mu sign(theta'). The model's velocity since that estimate instead.
                self._model_doubt = envelope.half_width / MOTION_DEVIATIONS
                mu, offset = friction
                return envelope.nominal, acceleration_at(
                    envelope.nominal, self._model[0] * voltage - offset, mu,
                    self._model[1]), 0.0
            self._envelope = VelocityEnvelope(
                velocity, MOTION_DEVIATIONS * max(noise * gain, self._model_doubt))
            self._carried.clear()
            self._carried.append(self._recent[-1][0])
        return velocity, acceleration, gain

    def _sloped(self, voltage: float,
                friction: Tuple[float, float]) -> Tuple[float, float, float]:
        """Return velocity, acceleration and noise gain (1/s) from the recent samples.

        The velocity is the least-squares slope of the last ``sign_window`` + 1 samples, the
        acceleration the model's at that velocity.
        """
        count = min(len(self._recent), self._settings.sign_window + 1)
        newest = len(self._recent) - 1
        velocity, gain = self._slope(newest - count + 1, newest)
        mu, offset = friction
        a_val, b_val = self._model
        drive = a_val * voltage - offset
        direction = math.copysign(1.0, velocity) if velocity != 0.0 else 0.0
        acceleration = drive - mu * direction - b_val * velocity if direction else 0.0
        return velocity, acceleration, gain

    def _from_rest(self, voltage: float,
                   friction: Tuple[float, float]) -> Optional[Tuple[float, float, float]]:
        """Velocity and acceleration from rest by the model, while the filters cannot tell.

        After a standstill decision the motor starts from theta' = 0 under known voltages:
        its velocity is the model's response from rest (exact ZOH step of theta'' = A V - c
        - B theta' - mu sign), with no noise at all. The window filters instead straddle the
        stop and the start, where the friction is not constant (their premise), and their
        noise (tens of mrad/s at 1e-3 rad) hides a start that crawls at a few mrad/s under a
        compensated PD command, so the controller's compensation would take a random sign
        and keep the motor stuck short of its target. The prediction is used until the
        filters' window lies wholly in the motion (``state_window`` samples), the next
        standstill decision, or until the positions since the rest trend away from it
        (:meth:`_rest_agrees`, checked by the caller). The filters are no check on it:
        straddling the start, they carry the jump of the friction as a bias. Its deviation
        is reported from the identification's relative
        deviation of A (the drive A V - c - mu is off by about that much of mu), times the
        time since the start.
        """
        if self._launch is None:
            return None
        previous, count = self._launch
        if count >= self._state_n:
            self._launch = None
            return None
        mu, offset = friction
        a_val, b_val = self._model
        drive = a_val * voltage - offset
        velocity, step = hybrid_step(previous, drive, mu, b_val, self._h)
        self._displacement += step
        # Samples since the motion began: none while the model holds the motor stuck.
        count = count + 1 if velocity != 0.0 else 0
        acceleration = acceleration_at(velocity, drive, mu, b_val)
        pub = self._published
        relative = pub.A_std / abs(pub.A) if pub is not None and pub.A != 0.0 else 0.0
        self._launch = (velocity, count)
        self._model_doubt = count * self._h * max(mu, abs(drive)) * relative
        return velocity, acceleration, 0.0

    def _drive_deviation(self, drive: float, mu: float) -> Optional[float]:
        """Deviation of |A V - c| - mu, rad/s^2, from the identification (None: none yet).

        A small difference of two large terms near rest, with the error of the
        identification: A's relative deviation times |A V - c| + mu (mu is identified with
        about A's relative deviation, and the two errors are taken as adding up).
        """
        pub = self._published
        if pub is None or pub.A == 0.0:
            return None
        return (abs(drive) + mu) * pub.A_std / abs(pub.A)

    def _model_carries(self, envelope: VelocityEnvelope, noise: float) -> bool:
        """Whether the model's velocity since the filters' last estimate is still the one.

        It is, for at least one filter window (``state_window``), and until the filters'
        window lies wholly after the last rest or reversal of the model's nominal motion:
        their premise, one friction over the window, then holds by the model. It is not once
        the samples since that estimate, less the nominal displacement, trend away from a
        constant by more than four deviations of their slope and the half-width of the
        model's interval of velocities (the same test as the motion from rest's,
        :meth:`_rest_agrees`): the data contradict the model's motion.
        """
        theta, _, _, measured = self._recent[-1]
        if measured:
            self._carried.append(theta - envelope.displacement)
        quiet = envelope.since_nominal_rest
        if envelope.samples >= self._state_n and (quiet is None or quiet >= self._state_n):
            return False
        values = list(self._carried)
        if len(values) < 3:
            return True
        trend, gain = self._least_squares_slope(values, self._h)
        allowed = MOTION_DEVIATIONS * max(noise, MISFIT_FLOOR) * gain + envelope.half_width
        return abs(trend) <= max(self._settings.speed_threshold, allowed)

    def _follow_envelope(self, voltage: float,
                         friction: Tuple[float, float]) -> Optional[VelocityEnvelope]:
        """Carry the velocities the model allows through the interval that ends now.

        From the last estimate of the window filters, within ``MOTION_DEVIATIONS`` of its deviation
        (the acceptance region of the trend test that hands back to them), under the held voltage
        with the drive's deviation (:meth:`_drive_deviation`): by the hybrid model
        (``hybrid.VelocityEnvelope``) the motor is at rest now when both ends of that interval are,
        and it may have stopped when the interval has held 0. None when the filters are not in
        charge (the rest and the motion from rest are the model's already).
        """
        envelope = self._envelope
        if envelope is None:
            return None
        if self._launch is not None:
            self._envelope = None
            return None
        mu, offset = friction
        drive = self._model[0] * voltage - offset
        deviation = self._drive_deviation(drive, mu) or 0.0
        envelope.step(drive, deviation, mu, self._model[1], self._h)
        return envelope

    def _creep_known(self, voltage: float, friction: Tuple[float, float]) -> bool:
        """Whether the model knows that the motor creeps from rest under this voltage.

        From rest the motor moves by the drive beyond the friction, n = |A V - c| - mu, if it is
        positive. The creep is known where n is more than ``DIRECTION_DEVIATIONS`` of its deviation
        (:meth:`_drive_deviation`): a motion the positions do not show yet is the model's claim
        alone, and a false one holds the loop short of its target. Under a compensated command at
        rest with noise n is a few hundredths of mu and mostly not known: the velocity then stays 0
        until the slope, a start from rest or the filters show the motion. Where the motor is stuck
        (n < 0) the rest goes on as it is. On exact data, and behind a fine encoder, the creep is
        known.
        """
        mu, offset = friction
        drive = abs(self._model[0] * voltage - offset)
        deviation = self._drive_deviation(drive, mu)
        return deviation is not None and drive - mu > DIRECTION_DEVIATIONS * deviation

    def _rest_agrees(self, noise: float) -> bool:
        """Whether the samples since the rest agree with the model's motion from rest.

        Each measured sample j since the rest began, less the model's displacement D_j,
        should be the same rest position. A motor that was not at rest (a slow coast passes
        the standstill slope test: up to four slope deviations, 0.4 rad/s at 1e-3 rad) shows
        a trend in those values: their least-squares slope, against four of its deviations,
        ends the motion from rest and hands the states back to the window filters. On exact
        data a right model leaves no trend beyond the drift its identification allows
        (``MOTION_DEVIATIONS`` of the model's velocity, reported as ``velocity_std``) and
        the rounding of the displacement (``MISFIT_FLOOR``).
        """
        theta, _, _, measured = self._recent[-1]
        values = list(self._rest)
        if measured:
            values.append(theta - self._displacement)
        if len(values) < 3:
            return True
        trend, gain = self._least_squares_slope(values, self._h)
        allowed = (MOTION_DEVIATIONS * max(noise, MISFIT_FLOOR) * gain
                   + MOTION_DEVIATIONS * self._model_doubt)
        return abs(trend) <= max(self._settings.speed_threshold, allowed)

    def _rest_slope(self, voltage: float, friction: Tuple[float, float],
                    noise: float) -> Optional[Tuple[bool, float]]:
        """Return (stuck, slope rad/s) where the motor may be at rest, else None.

        Standstill (paper, eq. 40): the motor cannot move while |A V - c| <= mu, nor by more than
        the noise shows while |A V| is barely above mu (the Coulomb compensation at rest holds
        the voltage right there: a margin of ``STANDSTILL_MARGIN``). Whether it does is read
        from the positions alone, the slope of the last ``sign_window`` + 1 samples against
        its noise: the window filters assume a constant friction, and a stuck motor's
        friction follows the voltage, so they would report a motion whenever the voltage
        changes at rest, and the compensation would follow that motion's sign.
        """
        mu, offset = friction
        if abs(self._model[0] * voltage - offset) > mu * (1.0 + STANDSTILL_MARGIN):
            return None
        count = min(len(self._recent), self._settings.sign_window + 1)
        if count < 3:
            return None
        newest = len(self._recent) - 1
        slope, gain = self._slope(newest - count + 1, newest)
        floor = self._settings.speed_threshold
        stuck = abs(slope) <= max(floor, MOTION_DEVIATIONS * noise * gain)
        if stuck and self._launch is None and MOTION_DEVIATIONS * noise * gain > floor:
            # A new rest (not one that goes on), where the noise decides, must also hold over
            # all the recent samples, 2 sign_window + 1: the short slope passes a coast of up
            # to four of its deviations (0.4 rad/s at 1e-3 rad, 11 samples), the long one of
            # 0.14 rad/s. On exact data the short one is exact to speed_threshold, and the
            # long one would only delay the stop by the samples of motion it still holds.
            long_slope, long_gain = self._slope(0, newest)
            stuck = abs(long_slope) <= max(floor, MOTION_DEVIATIONS * noise * long_gain)
        return stuck, slope
