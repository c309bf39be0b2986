"""The on-line algebraic estimator of a DC motor: parameters, states, friction, readiness.

Pure numpy; the ROS node in ``node.py`` only converts messages. One call of
:meth:`AlgebraicEstimator.update` per sample, at a cost that does not depend on how long the
estimator has run.

The model is the paper's eq. (4) with Coulomb friction, and optionally a constant offset c
(``friction_offset``: a real drive's gravity, cable or preload force),

    theta'' + B theta' + mu sign(theta') + c = A V,

theta in rad (or whatever unit the position has: nothing here assumes radians), V in V.
"""

from dataclasses import replace
import math
from typing import Optional

from .base import Reported
from .estimates import DirectionEstimates, Estimate, make_estimate, UNKNOWN_STD
from .estimator_settings import (
    EstimatorSettings, INITIAL_STATE_MODELS, MISFIT_POLICIES, STATE_METHODS)
from .identification import WindowIdentification
from .near_rest import NearRestStates
from .states import StateObserver

__all__ = ['AlgebraicEstimator', 'DirectionEstimates', 'Estimate', 'EstimatorSettings',
           'INITIAL_STATE_MODELS', 'MISFIT_POLICIES', 'STATE_METHODS', 'UNKNOWN_STD']


class AlgebraicEstimator(WindowIdentification, NearRestStates):
    """On-line algebraic estimation of A, B, mu, velocity and acceleration.

    Parameters
    ----------
    settings : EstimatorSettings, optional
        All settings; keyword arguments override its fields (or build it from the defaults).
    reference : bool, optional
        The plain (slower) formulation of the same arithmetic, for the tests that compare.

    Notes
    -----
    Per sample, in this order (``docs/derivation.md`` has the mathematics); 1 and 2 are
    :meth:`update`, which returns the estimate, 3 to 5 :meth:`finish`, which runs after it:

    1. The sample is checked: non-finite values, duplicate and out-of-order times are
       rejected; a large step back in time restarts everything; a gap restarts the windows.
    2. The state estimates (velocity, acceleration, friction) come from exact sliding-window
       filters designed for the current model: A0, B0 before identification and the
       identified A, B after (paper, note 1). At standstill (the motor cannot move because
       |A V| <= mu and the estimated speed is within the noise) they are exactly zero (paper,
       eq. 40), and the position is the mean of the samples since the stop: at rest the
       position noise averages out, which a controller needs to decide the direction of
       breakaway. From rest the motor starts at zero velocity under known voltages: until
       the filters have a window wholly in the motion, velocity and position are the
       model's response from rest (``docs/derivation.md``, section 8).
    3. The identifier integrates the sample D = ``sign_window`` samples back, once a
       centered slope has told the direction of motion there. A window holds one direction of
       motion only: a reversal or a stop closes it and motion opens a new one, because the
       identity assumes constant friction (the paper's eq. 4 with constant Gamma).
    4. A, B come from the generalized least-squares solution of four rows of the identity,
       with predicted standard deviations from the estimated noise. The estimator is ready when
       both are within ``ready_rel_std``, the last estimates agree, and the window is long
       enough; from then on the reported values only change for a more precise, consistent
       estimate, or after a confirmed change of the motor (then ready falls and rises again).
    5. mu is the friction of the same window: the weighted mean of A V - theta'' - B theta'
       over it (eqs. 39-41 integrated against a weight, so that no derivative is taken).

    The estimate of a sample therefore reports the identification of the samples before it
    (and its states use that model): the paper's estimator updates the parameters at the
    sample itself, one sample (``sample_time``) sooner. On line the identification's work
    (0.1-0.5 ms a sample at 1 kHz in CPython) then runs after the command went out instead
    of between the sample and the command.

    Departures from the paper: rows without point evaluations of theta (the paper's first row
    has t^3 theta(t)), a generalized least-squares solution of four rows instead of a 2x2
    solve, an exact treatment of the held voltage in the quadrature, sliding windows for the
    states, windows that never straddle a reversal, and a readiness rule instead of a fixed
    switching time t1, and the parameters one sample later (above).

    """

    def update(self, t: float, position: float, voltage: float) -> Estimate:
        """Take one sample and return the estimate at its time.

        Parameters
        ----------
        t : float
            Time of the sample, s.
        position : float
            Measured position at t, rad (or m: any unit, consistently).
        voltage : float
            Voltage applied over the interval that ends at t (zero-order hold), V.

        Returns
        -------
        Estimate
            With ``accepted`` False and the previous values when the sample is rejected.

        Notes
        -----
        Only what the estimate needs runs here: the checks of the sample, its buffers and
        the state estimates. The identification from the sample (the window's update and
        solve, readiness, a closed window, the output-error stage) is left to
        :meth:`finish`, which this call runs first if the previous sample's is still due.
        So A, B, mu, their deviations, ``ready`` and ``status`` are those identified from
        the samples before this one, and the state estimates use that model: a change of
        the parameters reaches the estimate one sample after the sample it came from. The
        estimates are the same whether or not :meth:`finish` is called between samples.

        A sample whose position alone is missing (non-finite) but whose time is the next
        sample time and whose voltage is known is bridged: its position is predicted from
        the current state estimates, the state estimates go on, and the identifier closes
        its window before that sample (nothing predicted is identified from). Dropping it
        instead would leave a gap and restart the windows, and the velocity would be unknown
        for a whole window.

        """
        if self._pending:
            self.finish()
        if not (math.isfinite(t) and math.isfinite(voltage)):
            return self._reject('rejected_non_finite', f'non-finite sample t={t!r} '
                                f'position={position!r} voltage={voltage!r}', t)
        s = self._settings
        measured = math.isfinite(position)
        if not measured:
            step = t - self._last_t if self._last_t is not None else math.nan
            if not (self._last is not None and 0.5 * self._h < step < 1.5 * self._h
                    and self._recent):
                return self._reject('rejected_non_finite', f'non-finite position '
                                    f'{position!r} at t={t!r} (nothing to bridge it from)', t)
            self.counters['bridged'] += 1
            self.last_rejection = f'position {position!r} at t={t!r} bridged by prediction'
            last = self._last
            position = (self._recent[-1][0] + last.velocity * step
                        + 0.5 * last.acceleration * step * step)
        if self._last_t is not None:
            step = t - self._last_t
            if step <= -s.time_restart_threshold:
                self.counters['time_reversals'] += 1
                self.reset()
            elif step == 0.0:
                return self._reject('rejected_duplicate', f'duplicate sample at t={t!r}', t)
            elif step < 0.5 * self._h:
                return self._reject('rejected_out_of_order',
                                    f'sample at t={t!r} is not after t={self._last_t!r}', t)
            elif step > 1.5 * self._h:
                self.counters['gaps'] += 1
                self._restart_windows()
        self.counters['samples'] += 1
        first = self._last_t is None
        self._last_t = t
        self._push(position, voltage, first, measured)
        estimate = self._estimate(t, voltage)
        self._last = estimate
        self._pending = True
        return estimate

    def finish(self) -> None:
        """Identify from the newest sample: the work its estimate did not wait for.

        The delayed identifier's step (the window's moments, its solve, readiness and a
        change of the motor, or a closed window and its pooling), the stall of the
        identification, the output-error stage's passes, the parameters the next estimate
        reports, and the window filters the next state estimates will use. A node calls it
        right after the estimate (or the command it answers) went out; :meth:`update` calls it
        first when it was not, so the estimates never depend on whether or when it ran
        between two samples. Nothing happens if there is nothing to do.
        """
        if not self._pending:
            return
        self._pending = False
        self._identify_delayed()
        sol = self._solution
        noise = self.noise_std()
        if self._published is None and sol is not None:
            assert self._last_t is not None
            self._check_stall(self._last_t, sol, noise)
        if self._stage is not None and math.isfinite(noise):
            self._output_error(noise)
        self._reported = self._parameters(noise)
        self._prepare_states()

    def direction_estimates(self) -> Optional[DirectionEstimates]:
        """Return the friction per direction of motion (``DirectionFriction``), up to date.

        The newest sample's identification (:meth:`finish`) is done first.
        """
        self.finish()
        return super().direction_estimates()

    def _reject(self, counter: str, reason: str, t: float) -> Estimate:
        self.counters[counter] += 1
        self.last_rejection = reason
        if self._last is None:
            s = self._settings
            return Estimate(t=t if math.isfinite(t) else 0.0, A=s.A0, B=s.B0, mu=0.0,
                            velocity=0.0, acceleration=0.0, ready=False, A_std=UNKNOWN_STD,
                            B_std=UNKNOWN_STD, noise_std=0.0, identification_time=0.0,
                            status=f'rejected: {reason}', accepted=False)
        return replace(self._last, accepted=False)

    def _push(self, position: float, voltage: float, first: bool, measured: bool) -> None:
        h = self._h
        if self._segment_age is not None:
            self._segment_age += 1
        if first:
            voltage = 0.0  # nothing is known about the interval before the first sample
            self._omega1 = 0.0
            self._omega2 = 0.0
        else:
            self._omega2 += self._omega1 * h + voltage * h * h / 2.0
            self._omega1 += voltage * h
        if measured:
            if self._last_measured is not None:
                self._noise.step(position - self._last_measured)
            self._last_measured = position
        self._observer.push(position, voltage)
        self._numerical.push(position)
        if self._stage is not None:
            self._stage.push(position if measured else None, voltage)
        self._recent.append((position, voltage, self._omega2, measured))
        self._since_origin += 1
        if len(self._recent) >= 5:
            samples = list(self._recent)[-5:]
            diff4 = (samples[4][0] - 4.0 * samples[3][0] + 6.0 * samples[2][0]
                     - 4.0 * samples[1][0] + samples[0][0])
            om = (samples[4][2] - 4.0 * samples[3][2] + 6.0 * samples[2][2]
                  - 4.0 * samples[1][2] + samples[0][2])
            # Remove the kinks the held voltage puts in theta'' (known up to A).
            self._noise.push(diff4 - self._current_gain() * om)

    def _parameters(self, noise: float) -> Reported:
        """Return what the estimates report of the identification now (see ``Reported``).

        ``noise`` is the position noise, rad (``noise_std``).
        """
        sol = self._solution
        pub = self._published
        # Why the model does not explain the data ('' while it does), see below.
        mismatch = self._mismatch
        if pub is not None:
            a_val, b_val, mu, offset = pub.A, pub.B, pub.mu, pub.c
            a_std, b_std, duration = pub.A_std, pub.B_std, pub.duration
            status = 'ready (information stalled)' if pub.stalled else 'ready'
        elif sol is not None:
            a_val, b_val = sol.A, sol.B
            mu, offset = self._friction(sol)
            a_std, b_std, misfit, unfit = self._identifying_deviations(sol, noise)
            duration = sol.duration
            # Before ready, a misfit of the windows so far beyond the noise is a model
            # mismatch of its own (the deviations then include the model error the data show).
            status = f'identifying ({unfit})' if unfit else 'identifying'
            if misfit and not mismatch:
                status = f'model mismatch: {misfit}'
            mismatch = mismatch or misfit
            fit = self._unready_fit(sol, a_std, b_std) if self._stage is not None else None
            if fit is not None:
                a_val, b_val, mu, offset = fit.A, fit.B, fit.mu, fit.c
                a_std, b_std = self._covering_fit_deviations(fit, sol, a_std, b_std)
                duration = fit.duration
                status = f'{status} (output-error fit)'
        else:
            a_val, b_val = self._model
            mu, offset = 0.0, 0.0
            a_std = b_std = math.nan
            duration = 0.0
            status = 'identifying' if self._window_sign else 'waiting for motion'
        if self._mismatch:
            status = (f'{status} (model mismatch: {self._mismatch})' if pub is not None
                      else f'model mismatch: {self._mismatch}')
        return Reported(A=a_val, B=b_val, mu=mu, c=offset,
                        A_std=a_std if math.isfinite(a_std) else UNKNOWN_STD,
                        B_std=b_std if math.isfinite(b_std) else UNKNOWN_STD,
                        duration=duration, status=status, mismatch=mismatch,
                        ready=pub is not None)

    def _prepare_states(self) -> None:
        """Design the window filters the next sample's state estimates will use.

        The design for a new model costs about 0.2 ms; done here, after the estimate went
        out, it is off the path from the next sample to its estimate. Where the next sample
        needs other filters (the window still filling, a motion that begins), they are
        designed when it comes, the same filters.
        """
        s = self._settings
        if s.state_method == 'numerical' or (
                not self._identified and s.initial_state_model == 'model-free'):
            return
        limit = self._state_n if self._identified else self._initial_n
        age = self._segment_age
        if self._identified and age is not None and age + 1 >= StateObserver.MIN_WINDOW:
            limit = min(limit, age + 1)  # the next sample's push counts it on
        self._observer.noise_gain(limit)

    def _estimate(self, t: float, voltage: float) -> Estimate:
        noise = self.noise_std()
        reported = self._reported
        if reported is None:
            # After a reset or a gap: what the identification holds now.
            reported = self._reported = self._parameters(noise)
        a_val, b_val, mu, offset = reported.A, reported.B, reported.mu, reported.c
        a_std, b_std, status = reported.A_std, reported.B_std, reported.status
        velocity, acceleration, gain = self._states(
            voltage, (mu, offset) if reported.ready else None, noise)
        position, position_gain = self._position()
        velocity_std = noise * gain if math.isfinite(noise * gain) else UNKNOWN_STD
        position_std = noise * position_gain if math.isfinite(noise) else UNKNOWN_STD
        velocity_std = max(velocity_std, self._model_doubt)
        isfinite = math.isfinite
        if not (isfinite(a_val) and isfinite(b_val) and isfinite(mu) and isfinite(offset)
                and isfinite(velocity) and isfinite(acceleration) and isfinite(position)):
            # Never report a non-finite number: fall back to the model and zero states.
            a_val, b_val = self._model
            mu, offset, velocity, acceleration = 0.0, 0.0, 0.0, 0.0
            position, position_std = self._recent[-1][0], UNKNOWN_STD
            status = 'numerical failure'
        return make_estimate(t=t, A=a_val, B=b_val, mu=mu, velocity=velocity,
                             acceleration=acceleration, ready=reported.ready, A_std=a_std,
                             B_std=b_std, noise_std=noise if math.isfinite(noise) else 0.0,
                             identification_time=reported.duration, status=status,
                             velocity_std=velocity_std, c=offset, position=position,
                             position_std=position_std, model_mismatch=reported.mismatch)
