"""Identification across windows: direction of motion, the windows, their evidence.

The windows' bookkeeping of :class:`~algebraic_estimator.AlgebraicEstimator`: the delayed
classification of each sample's direction of motion, one identification window per
direction, the windows' information pooled (under model error as random effects), and the
evidence on the model before ready (``docs/derivation.md``, sections 5, 7 and 9). Readiness,
the reported estimate and a changed motor are in :mod:`algebraic_estimator.readiness`, the
friction of each direction in :mod:`algebraic_estimator.friction`.
"""

from dataclasses import replace
import math
from typing import Optional, Tuple

import numpy as np

from .base import POOLED_WINDOWS
from .estimates import Published
from .friction import direction_index
from .kernels import FloatArray
from .noise import DIRECTION_DEVIATIONS, MISFIT_FLOOR
from .pooling import (
    COVER_DEVIATIONS,
    one_step_between,
    PoolIteration,
    small_sample_factor,
    window_dispersion,
)
from .readiness import CHI2_READY, MODEL_VIOLATION, Readiness
from .window_solution import (
    gamma_moments,
    IdentifierSolution,
    solve_normal,
    WindowInformation,
)


class WindowIdentification(Readiness):
    """The identification of A, B, mu (and c) from the windows of one direction of motion."""

    def _close_window(self, archive: bool = False) -> None:
        """End the current identification window; keep its information if ``archive``."""
        if not self._identified and self._window_info is not None and self._window_sign != 0:
            self._record_evidence(self._window_info, self._window_solution)
        if archive and self._window_info is not None and self._window_ok:
            info = self._window_info
            k = direction_index(self._window_sign)
            self._violations_in_row = 0
            own = self._window_solution
            if own is not None and self._window_covariance is not None and self._poolable(
                    own.A, self._window_covariance):
                self._pool_window(np.array([own.A, own.B]), self._window_covariance)
            self._archive_normal = self._archive_normal + info.normal
            self._archive_moment = self._archive_moment + info.moment
            self._archive_duration += info.duration
            self._archive_chi2 += info.chi2
            self._archive_dof += info.dof
            self._archive_sign_normal[k] += info.normal
            self._archive_sign_moment[k] += info.moment
            moments, weight = gamma_moments(info.gamma_terms, self._current_viscous())
            self._archive_gamma[k] += moments
            self._archive_gamma_weight[k] += weight
        if self._window_sign != 0:
            self.counters['windows'] += 1
        self._window_sign = 0
        self._window_info = None
        self._window_ok = False
        self._window_voltage_sign = 0.0
        self._window_turned = False
        self._window_solution = None
        self._window_covariance = None
        self._change_count = 0

    def _poolable(self, gain: float, covariance: FloatArray) -> bool:
        """Whether a closed window's own A, ``gain`` (rad/(s^2 V)), is evidence on the motor.

        Its A must have the sign of the identified one (the reported A, else the current
        estimate) beyond ``DIRECTION_DEVIATIONS`` of its own deviation (``covariance``, the
        window's V_i). Where the drive is within the friction the motor sticks over part of
        the window, the friction there equals the drive, and the acceleration no longer
        follows the voltage: the rows read A = 0, or of the other sign where the stick-slip
        follows the command, with the precision of the voltage's moments. That error lies
        along the A column, so the window's misfit does not show it; pooled, such a window
        alone sets the between-window scatter and pulls the mean towards 0. A window that
        cannot tell its motor from one with no drive or a reversed one is no motor of the
        model; the few moving windows that cannot either weigh little.
        """
        reference = self._published.A if self._published is not None else (
            self._solution.A if self._solution is not None else gain)
        return gain * math.copysign(1.0, reference) > DIRECTION_DEVIATIONS * math.sqrt(
            max(float(covariance[0, 0]), 0.0))

    def _identify_delayed(self) -> None:
        self._advance_pool()
        s = self._settings
        d = s.sign_window
        # The sample D back from the newest, once D samples after it are known; right after
        # an origin the first samples are decided with the samples there are.
        count = len(self._recent)
        if self._since_origin <= d:
            return
        center = count - 1 - d
        slope, gain = self._centered_slope(center)
        noise = self.noise_std()
        threshold = max(s.speed_threshold, DIRECTION_DEVIATIONS * noise * gain) \
            if math.isfinite(noise) else math.inf
        direction = 0
        if slope > threshold:
            direction = 1
        elif slope < -threshold:
            direction = -1
        if direction != 0 and self._mismatched:
            # The friction changes sign at a reversal, so the deceleration before it differs
            # from the acceleration after it: the centered slope keeps the old sign for a few
            # samples past the reversal (about mu D h / 2 of speed), and those samples would
            # put a reversal inside the window. Under 'reject' the window's misfit shows it
            # and the window is dropped; under 'scale' nothing would, so each half of the
            # stencil must agree: the later half has turned as soon as the reversal is at or
            # before the center, the earlier half only once it is behind. (Not under 'reject':
            # with noise, the halves' slopes disagree often at low speed in closed loop, and
            # the noisy paper scenario then switches later.)
            later, _ = self._slope(center, min(count - 1, center + d))
            earlier, _ = self._slope(max(0, center - d), center)
            if later * direction <= 0.0 or earlier * direction <= 0.0:
                direction = 0
        # The motion the window filters may not reach back before (see _states): only one
        # that began before identification, where the model tracked no rest. Once identified,
        # the model itself decides rests, stops and starts (the standstill decision, the
        # motion from rest, the velocity envelope); there a classification of 0 is only a
        # slope within DIRECTION_DEVIATIONS of its deviation, a slow motion as often as a
        # rest, and cutting the filters' window to it would multiply their noise by
        # (state_window / (D h))^1.5.
        if direction != self._center_direction:
            if not self._identified:
                self._segment_age = None
            # A reversal or a stop is an event of its own: violations in a row are counted
            # within one motion.
            self._violations_in_row = 0
        self._center_direction = direction
        if (direction != 0 and self._segment_age is None and not self._identified
                and self._moving_before(center, direction)):
            self._segment_age = d
        theta, volt, _, measured = self._recent[center]
        if not measured:
            # A predicted (bridged) sample: identify from measurements only.
            if self._window_sign != 0:
                self._close_window(archive=True)
            return
        if self._window_sign != 0:
            too_long = self._identifier.duration >= s.max_window - 0.5 * self._h
            if direction != self._window_sign or too_long:
                self._close_window(archive=True)
            else:
                # Whether the drive may have let the motor stop inside the window (see
                # _solve): a voltage of both signs (whatever A), or, once identified, a drive
                # that does not exceed the friction in the direction of the motion.
                if volt != 0.0:
                    if self._window_voltage_sign == 0.0:
                        self._window_voltage_sign = math.copysign(1.0, volt)
                    elif volt * self._window_voltage_sign < 0.0:
                        self._window_turned = True
                pub = self._published
                if pub is not None and self._window_sign * (pub.A * volt - pub.c) <= pub.mu:
                    self._window_turned = True
                self._identifier.add(theta, volt)
                self._solve()
                return
        if direction != 0 and self._moving_before(center, direction):
            # Open a window with this sample as its origin.
            self._identifier.restart(theta)
            self._window_sign = direction

    def _moving_before(self, center: int, direction: int) -> bool:
        """Whether the samples up to ``center`` move in ``direction``: a window's origin.

        The centered slope turns as soon as the later half of its stencil moves, so right
        after a rest it would put the origin a few samples before the start, and the window
        would hold stuck intervals. A start from rest with static friction is then exactly
        the response of another motor: under a voltage step V at the start, A' = (A V -
        mu) / V with no friction fits every sample, and a window that holds the stuck
        intervals identifies that motor. The earlier half's slope must have the direction as
        well: on exact data that puts the origin at the first sample of the motion.
        """
        d = self._settings.sign_window
        earlier, _ = self._slope(max(0, center - d), center)
        return earlier * direction > 0.0

    def _solve(self) -> None:
        """Update the current window, combine it with the closed ones, and judge."""
        s = self._settings
        b_guess = self._solution.B if self._solution is not None else self._model[1]
        info = self._identifier.information(b_guess)
        if info is None:
            return
        noise = self.noise_std()
        if not math.isfinite(noise):
            return
        misfit_noise = max(noise, MISFIT_FLOOR)
        misfit = info.chi2 / (info.dof * misfit_noise ** 2) if info.dof > 0 else 0.0
        scale = self._mismatched
        if (not scale and misfit > MODEL_VIOLATION
                and info.duration >= s.min_identification_time):
            # The window holds something the model does not (a reversal the slope missed, a
            # change of the motor): everything it would say from now on is biased, and so
            # is its information. Drop it. The restarted window begins after that event: a
            # second violation within the same motion with no window that fits in between is
            # the model's own. Not where the drive let the motor stop inside the window: a
            # voltage of both signs (the drive A V opposed the motion over part of it,
            # whatever the sign of A; the rail-to-rail command before the switch on a motor
            # with much friction stops or reverses it every few samples), or, once
            # identified, a drive s (A V - c) within the friction mu (the compensated command
            # at rest, where the motor creeps and sticks). It may then have stopped or
            # reversed any number of times within the slope's resolution: events, as many as
            # the window holds, not evidence against the model.
            self.counters['model_violations'] += 1
            self._violations_in_row = 0 if self._window_turned else self._violations_in_row + 1
            if s.misfit_policy == 'auto' and self._violations_in_row >= 2:
                self._mismatched = True
                self._mismatch = (f'{self._violations_in_row} windows in a row disagree with '
                                  f'the model by {misfit:.3g} times the noise variance')
                self._stage = None  # the output-error stage assumes the model
            self._close_window(archive=False)
            return
        self._window_info = info
        self._window_ok = scale or misfit <= CHI2_READY
        own = self._window_solution = info.solve()
        # With no closed window archived the combined problem is the window's own.
        combined = own if self._archive_duration == 0.0 else solve_normal(
            self._archive_normal + info.normal, self._archive_moment + info.moment, info.chi2,
            info.dof, self._archive_duration + info.duration, info.gamma_terms)
        if combined is None or not (math.isfinite(combined.A) and math.isfinite(combined.B)):
            return
        if not scale:
            self._solution = combined
            self._history.append((combined.A, combined.B))
            self._judge(combined, misfit, noise, noise)
            return
        # Model error: each window's own misfit is its error variance, and the windows are
        # pooled with the empirical covariance of their estimates (pool_windows).
        dof = self._archive_dof + info.dof
        pooled = (self._archive_chi2 + info.chi2) / (dof * misfit_noise ** 2) \
            if dof > 0 else 1.0
        if pooled > CHI2_READY:
            self._mismatch = (f'the rows disagree with the model by {pooled:.3g} times the '
                              'noise variance')
        # A window's own error variance is its own misfit, and at least the pooled one: a
        # short window fits its few rows well and still carries the model error that the
        # longer ones show (the kernels of a short window weigh the fast dynamics most).
        own_noise = noise * math.sqrt(max(misfit, pooled, 1.0))
        information, moment = self._pool_information, self._pool_moment
        if own is not None and math.isfinite(own.A) and math.isfinite(own.B):
            self._window_covariance = own.cov_unit * own_noise ** 2
            weight = np.linalg.inv(self._window_covariance + self._between)
            information = information + weight
            moment = moment + weight @ np.array([own.A, own.B])
        if np.linalg.det(information) > 0.0:
            covariance = np.asarray(np.linalg.inv(information), dtype=np.float64) / noise ** 2
            mean = covariance @ moment * noise ** 2
            combined = replace(combined, A=float(mean[0]), B=float(mean[1]),
                               cov_unit=covariance)
        self._solution = combined
        self._history.append((combined.A, combined.B))
        self._judge(combined, 0.0, noise, own_noise)

    def _record_evidence(self, info: WindowInformation,
                         own: Optional[IdentifierSolution]) -> None:
        """Keep a closing window's misfit and estimate as evidence on the model before ready.

        Every window of the identification counts, archived or not: one whose rows disagree
        with the model is the evidence. Its estimate (:meth:`_window_evidence`) joins the
        between-window covariance that :meth:`_identifying_deviations` adds to the published
        deviations. The misfit of a window over which the drive may have let the motor stop
        (a voltage of both signs, see ``_identify_delayed``) may be events, stops and
        reversals within the slope's resolution, as much as the model's: it widens the
        deviations, and only the windows that held one motion by the model as well say that
        the model does not fit.
        """
        self._evidence_chi2 += info.chi2
        self._evidence_dof += info.dof
        if not self._window_turned:
            self._evidence_fit_chi2 += info.chi2
            self._evidence_fit_dof += info.dof
        estimate = self._window_evidence(info, own, self.noise_std())
        if estimate is not None:
            self._evidence.append(estimate)
            if len(self._evidence) > POOLED_WINDOWS:
                del self._evidence[0]

    @staticmethod
    def _window_evidence(info: WindowInformation, own: Optional[IdentifierSolution],
                         noise: float) -> Optional[Tuple[float, float, float, float, float]]:
        """Return a window's (A, B, V_AA, V_AB, V_BB) for :func:`one_step_between`, or None.

        V is the noise's covariance scaled by the window's own misfit per degree of freedom
        where that exceeds 1 (``docs/derivation.md`` section 9, step 2).
        """
        if (own is None or not (math.isfinite(own.A) and math.isfinite(own.B))
                or not math.isfinite(noise)):
            return None
        misfit_noise = max(noise, MISFIT_FLOOR)
        own_misfit = info.chi2 / (info.dof * misfit_noise ** 2) if info.dof > 0 else 0.0
        scale = noise * noise * max(own_misfit, 1.0)
        (c00, c01), (c10, c11) = own.cov_unit.tolist()
        v00, v01, v11 = c00 * scale, 0.5 * (c01 + c10) * scale, c11 * scale
        if not (math.isfinite(v00) and math.isfinite(v01) and math.isfinite(v11)
                and v00 * v11 - v01 * v01 > 0.0):
            return None
        return own.A, own.B, v00, v01, v11

    @staticmethod
    def _covering_fit_deviations(fit: Published, sol: IdentifierSolution, a_std: float,
                                 b_std: float) -> Tuple[float, float]:
        """Return the deviations of a fit reported before ready that cover its error.

        ``a_std``, ``b_std`` are those of the windows' running solution ``sol``
        (:meth:`_identifying_deviations`): the model error that the windows' scatter shows is
        in them, not in the fit's own (the noise's and its record's blocks'), which under a
        lag or a delay that its residuals absorb into A and B claim a tenth of B's error.
        Since |fit - truth| <= |fit - sol| + |sol - truth|, where ``COVER_DEVIATIONS`` of the
        windows' deviations cover their error, as many of sigma + |fit - sol| /
        ``COVER_DEVIATIONS`` cover the fit's: each deviation is the larger of that and the
        fit's own. NaN while the windows' are unknown (one window).
        """
        if not (math.isfinite(a_std) and math.isfinite(b_std)):
            return math.nan, math.nan
        return (max(fit.A_std, a_std + abs(fit.A - sol.A) / COVER_DEVIATIONS),
                max(fit.B_std, b_std + abs(fit.B - sol.B) / COVER_DEVIATIONS))

    def _identifying_deviations(self, sol: IdentifierSolution,
                                noise: float) -> Tuple[float, float, str, str]:
        """Return the deviations of A and B reported before ready, and how the model fits.

        The noise's deviations of ``sol`` hold where the model does (``docs/derivation.md``,
        section 9): its covariance is scaled by the misfit of the rows per degree of freedom
        in units of the noise variance, the larger of the current window's and that pooled
        over every window of this identification, where it exceeds 1, and the between-window
        covariance of the windows' estimates (the closed ones and the open one) is added;
        the sum is scaled by the windows' dispersion about their mean (at least 1) and by
        the square of Student's small-sample factor for 2 (k - 1) degrees of freedom, k
        windows. With one window the deviations are unknown: its rows may absorb a model
        error into A and B that nothing in one window shows.

        Returns
        -------
        (A_std, B_std, mismatch, unfit)
            The deviations (rad/(s^2 V), 1/s; NaN while the noise is unknown or fewer than
            two windows have an estimate). ``mismatch``:
            why the model does not fit, where the misfit pooled over the windows that held
            one motion (:meth:`_record_evidence`) exceeds ``CHI2_READY`` ('' otherwise, and
            under ``misfit_policy`` 'reject', which takes every misfit for an event).
            ``unfit``: where only the misfit of all the windows exceeds it, that they do not
            fit the model within the noise, by model error or by stops inside them.
        """
        if not math.isfinite(noise):
            return math.nan, math.nan, '', ''
        unit = max(noise, MISFIT_FLOOR) ** 2
        chi2, dof = self._evidence_chi2, self._evidence_dof
        fit_chi2, fit_dof = self._evidence_fit_chi2, self._evidence_fit_dof
        current = 0.0
        windows = self._evidence
        info = self._window_info
        if info is not None and self._window_sign != 0 and info.dof > 0:
            chi2 += info.chi2
            dof += info.dof
            current = info.chi2 / (info.dof * unit)
            if not self._window_turned:
                fit_chi2 += info.chi2
                fit_dof += info.dof
            estimate = self._window_evidence(info, self._window_solution, noise)
            if estimate is not None:
                windows = windows + [estimate]
        pooled = chi2 / (dof * unit) if dof > 0 else 0.0
        a_std = b_std = math.nan
        if len(windows) >= 2:
            # The one-step estimate of T: this runs at every sample before ready.
            between = one_step_between(windows)
            covariance = sol.cov_unit * (noise ** 2 * max(pooled, current, 1.0)) + between
            covariance = covariance * (max(window_dispersion(windows, between), 1.0)
                                       * small_sample_factor(2 * (len(windows) - 1)) ** 2)
            a_std = math.sqrt(max(float(covariance[0, 0]), 0.0))
            b_std = math.sqrt(max(float(covariance[1, 1]), 0.0))
        misfit = fit_chi2 / (fit_dof * unit) if fit_dof > 0 else 0.0
        mismatch = unfit = ''
        if misfit > CHI2_READY and self._settings.misfit_policy != 'reject':
            mismatch = (f'the rows of the windows of one motion so far disagree with the '
                        f'model by {misfit:.3g} times the noise variance')
        elif pooled > CHI2_READY:
            unfit = (f'the windows so far do not fit the model within the noise, by '
                     f'{pooled:.3g} times its variance: model error or stops inside them')
        return a_std, b_std, mismatch, unfit

    def _pool_window(self, estimate: FloatArray, covariance: FloatArray) -> None:
        """Add a closed window to the pool of model error and start the re-fit of T.

        The window joins the sums at once, weighted by (V_i + T)^-1 at the current T (and
        the window the full pool drops leaves them). The between-window covariance T of the
        pool with it, :func:`~algebraic_estimator.pooling.pool_windows`' fixed-point
        iterations from T = 0, then runs one iteration per sample (:meth:`_advance_pool`),
        the first on this one: where T needs n iterations, T, the sums weighted by it and
        the pooled estimate take effect n - 1 samples after the window closed (at once
        where the windows agree or T converges in one; at most ``ITERATIONS`` - 1 samples
        later), the same sample in lock-step and in real time. A window that closes
        meanwhile restarts the re-fit over the pool with it.
        """
        if len(self._pooled) == self._pooled.maxlen:
            old_estimate, old_covariance = self._pooled[0]
            weight = np.linalg.inv(old_covariance + self._between)
            self._pool_information = self._pool_information - weight
            self._pool_moment = self._pool_moment - weight @ old_estimate
        self._pooled.append((estimate, covariance))
        weight = np.linalg.inv(covariance + self._between)
        self._pool_information = self._pool_information + weight
        self._pool_moment = self._pool_moment + weight @ estimate
        self._pool_fit = PoolIteration([w[0] for w in self._pooled],
                                       [w[1] for w in self._pooled])
        self._advance_pool()

    def _advance_pool(self) -> None:
        """One iteration of the pending re-fit of T; after its last, its result takes effect.

        Once per sample (:meth:`_identify_delayed`), so a sample's work is at most two
        passes over the pooled windows (this one and that of a window closing on it), not
        ``ITERATIONS`` of them.
        """
        fit = self._pool_fit
        if fit is None or not fit.step():
            return
        self._pool_fit = None
        self._between = fit.between
        weights = np.linalg.inv(np.array([w[1] for w in self._pooled]) + self._between)
        self._pool_information = weights.sum(axis=0)
        self._pool_moment = np.einsum('kij,kj->i', weights,
                                      np.array([w[0] for w in self._pooled]))
        sol, pub = self._solution, self._published
        if sol is None or pub is None:
            return
        # Once ready, the estimate pooled over the closed windows is the best one, with the
        # covariance of their scatter, whether or not that is within ready_rel_std: a
        # smaller covariance is no test here, since the scatter of the first windows of
        # one direction understates the model error. The open window is left out: its
        # estimate still moves with every sample.
        pooled_covariance = np.asarray(np.linalg.inv(self._pool_information), dtype=np.float64)
        mean = pooled_covariance @ self._pool_moment
        if not (all(math.isfinite(v) for v in mean) and mean[0] * pub.A > 0.0):
            return
        pooled = replace(sol, A=float(mean[0]), B=float(mean[1]), cov_unit=pooled_covariance)
        a_std, b_std, rel_a, rel_b = self._relative_std(pooled, 1.0)
        candidate = self._candidate(pooled, (a_std, b_std, rel_a, rel_b))
        self._refine(candidate)
