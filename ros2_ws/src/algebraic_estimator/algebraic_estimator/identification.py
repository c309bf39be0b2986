"""Identification across windows: direction of motion, readiness, changes of the motor.

The windows' bookkeeping of :class:`~algebraic_estimator.AlgebraicEstimator`: the delayed
classification of each sample's direction of motion, one identification window per
direction, the windows' information pooled, readiness (the predicted deviations,
consistency, a stalled identification), a confirmed change of the motor, and the optional
output-error stage (``docs/derivation.md``, sections 5-7). The friction of each direction is
in :mod:`algebraic_estimator.friction`.
"""

from dataclasses import replace
import math
from typing import Optional, Tuple

import numpy as np

from .base import POOLED_WINDOWS
from .estimates import Published
from .friction import direction_index, DirectionFriction
from .kernels import FloatArray
from .noise import DIRECTION_DEVIATIONS, MISFIT_FLOOR
from .pooling import one_step_between, pool_windows
from .window_solution import (
    gamma_moments,
    IdentifierSolution,
    solve_normal,
    WindowInformation,
)

#: Readiness: the rows' misfit may be at most this many times the noise variance (per degree
#: of freedom); a window whose misfit exceeds MODEL_VIOLATION times it is restarted. Under the
#: model the misfit is chi-square with the window's redundant rows as degrees of freedom (two
#: with the four default rows): beyond 9 per degree it has the probability exp(-9) = 1.2e-4,
#: a window that fits the noise alone is not held back; beyond 100 exp(-100) = 4e-44, nothing
#: the noise does (docs/derivation.md, section 9).
CHI2_READY = 9.0
MODEL_VIOLATION = 100.0


class WindowIdentification(DirectionFriction):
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
        follows the command, with the precision of the voltage's moments (a window of 0.15 s
        creeping at 2 mrad/s near rest behind a one-sample command delay: A = -0.29 +- 0.37
        for 60). That error lies along the A column, so the window's misfit does not show
        it; pooled, such a window alone sets the between-window scatter and pulls the mean
        towards 0. A window that cannot tell its motor from one with no drive or a reversed
        one is no motor of the model; the few moving windows that cannot either weigh little.
        """
        reference = self._published.A if self._published is not None else (
            self._solution.A if self._solution is not None else gain)
        return gain * math.copysign(1.0, reference) > DIRECTION_DEVIATIONS * math.sqrt(
            max(float(covariance[0, 0]), 0.0))

    def _identify_delayed(self) -> None:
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
        # slope within five of its deviations, a slow motion as often as a rest, and cutting
        # the filters' window to it multiplied their noise by (state_window / (D h))^1.5.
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
        mu) / V with no friction fits every sample (on exact data the estimator was ready
        with A 83 % low). The earlier half's slope must have the direction as well: on exact
        data that puts the origin at the first sample of the motion.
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

    def _identifying_deviations(self, sol: IdentifierSolution,
                                noise: float) -> Tuple[float, float, str, str]:
        """Return the deviations of A and B reported before ready, and how the model fits.

        The noise's deviations of ``sol`` hold where the model does (``docs/derivation.md``,
        section 9): its covariance is scaled by the misfit of the rows per degree of freedom
        in units of the noise variance, the larger of the current window's and that pooled
        over every window of this identification, where it exceeds 1, and the between-window
        covariance of the windows' estimates (the closed ones and the open one) is added.

        Returns
        -------
        (A_std, B_std, mismatch, unfit)
            The deviations (rad/(s^2 V), 1/s; NaN while the noise is unknown). ``mismatch``:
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
        covariance = sol.cov_unit * (noise ** 2 * max(pooled, current, 1.0))
        if len(windows) >= 2:
            # The one-step estimate of T: this runs at every sample before ready.
            covariance = covariance + one_step_between(windows)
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
        """Add a closed window to the pool of model error and update its sums."""
        self._pooled.append((estimate, covariance))
        _, _, self._between = pool_windows([w[0] for w in self._pooled],
                                           [w[1] for w in self._pooled])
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

    def _relative_std(self, sol: IdentifierSolution,
                      noise: float) -> Tuple[float, float, float, float]:
        s = self._settings
        a_std = noise * math.sqrt(max(sol.cov_unit[0, 0], 0.0))
        b_std = noise * math.sqrt(max(sol.cov_unit[1, 1], 0.0))
        rel_a = a_std / abs(sol.A) if sol.A != 0.0 else math.inf
        rel_b = b_std / max(abs(sol.B), s.viscous_scale)
        return a_std, b_std, rel_a, rel_b

    def _judge(self, sol: IdentifierSolution, misfit: float, noise: float,
               own_noise: float) -> None:
        """Readiness, latching of the best estimate, and detection of a changed motor.

        ``noise`` scales the combined solution's deviations, ``own_noise`` the current
        window's (they differ under misfit_policy 'scale', where each is its own misfit).
        """
        s = self._settings
        a_std, b_std, rel_a, rel_b = self._relative_std(sol, noise)
        confident = (sol.A != 0.0 and sol.duration >= s.min_identification_time
                     and rel_a <= s.ready_rel_std and rel_b <= s.ready_rel_std
                     and misfit <= CHI2_READY and self._consistent(sol))
        pub = self._published
        own = self._window_solution
        # Under misfit_policy 'scale' a window that disagrees with the others is model error
        # as much as a change (a real drive's friction differs between the directions by far
        # more than the noise): no change detection, every window is pooled.
        detect = not self._mismatched
        if detect and pub is not None and own is not None and own.A != 0.0:
            # A change of the motor shows in the current window alone, once it is confident
            # by itself; the combined estimate would average it away.
            own_a, own_b, own_ra, own_rb = self._relative_std(own, own_noise)
            if own_ra <= s.ready_rel_std and own_rb <= s.ready_rel_std and misfit <= CHI2_READY:
                if self._differs(pub, own.A, own.B, own_a, own_b):
                    self._change_count += 1
                    if self._change_count >= self._change_n:
                        self._parameter_change()
                    return
                self._change_count = 0
        if pub is not None and not detect:
            return  # model error: refined as each window closes (_pool_window)
        if not confident:
            return
        deviations = (a_std, b_std, rel_a, rel_b)
        if pub is None:
            self._publish(self._candidate(sol, deviations))
        elif (rel_a ** 2 + rel_b ** 2 < pub.var
              and not self._differs(pub, sol.A, sol.B, a_std, b_std)):
            # The candidate's var (see _candidate), before its friction is worked out.
            self._refine(self._candidate(sol, deviations))

    def _parameter_change(self) -> None:
        """Handle a change of the motor: forget all but the current window, and re-identify."""
        self.counters['parameter_changes'] += 1
        self._published = None
        self._identified = False
        self._change_count = 0
        self._stage = None  # its record is the old motor's
        info, ok, sign = self._window_info, self._window_ok, self._window_sign
        self._clear_archive()
        self._window_info, self._window_ok, self._window_sign = info, ok, sign

    def _check_stall(self, t: float, sol: IdentifierSolution, noise: float) -> None:
        """Publish an identification that no longer improves, if within ``stall_rel_std``.

        The worst of the relative deviations of A and B must not have fallen by 5 % for
        ``stall_time``, and be within ``stall_rel_std``; the rest is as for readiness: A
        non-zero (of either sign), the last estimates consistent, the window long enough.
        """
        s = self._settings
        if s.stall_time <= 0.0 or not math.isfinite(noise):
            return
        deviations = self._relative_std(sol, noise)
        worst = max(deviations[2], deviations[3])
        if not math.isfinite(worst):
            return
        if worst <= 0.95 * self._stall_best:
            self._stall_best, self._stall_since = worst, t
            return
        if not (t - self._stall_since >= s.stall_time and worst <= s.stall_rel_std
                and sol.A != 0.0 and sol.duration >= s.min_identification_time
                and self._consistent(sol)):
            return
        self._publish(self._candidate(sol, deviations, stalled=True))

    def _candidate(self, sol: IdentifierSolution,
                   deviations: Tuple[float, float, float, float],
                   stalled: bool = False) -> Published:
        """Return the identification ``sol`` as it would be reported.

        ``deviations`` are those of :meth:`_relative_std`: A's and B's, and relative.
        """
        a_std, b_std, rel_a, rel_b = deviations
        mu, offset = self._friction(sol)
        return Published(A=sol.A, B=sol.B, mu=mu, c=offset, var=rel_a ** 2 + rel_b ** 2,
                         A_std=a_std, B_std=b_std, duration=sol.duration, stalled=stalled)

    def _output_error(self, noise: float) -> None:
        """Start, advance and judge the output-error stage (``output_error`` setting).

        The stage's deviations are those of ``OutputErrorStage.deviations``: the predicted
        ones, scaled by the residuals' own noise where it exceeds the assumed one, and the
        spread of the record's blocks where that shows a model error. Noise-free, the noise is
        floored at ``MISFIT_FLOOR``, the rounding the exact model still leaves.
        """
        s = self._settings
        stage = self._stage
        assert stage is not None
        stage_noise = max(noise, MISFIT_FLOOR)
        if not stage.started:
            sol = self._solution
            if sol is None or sol.A * s.A0 <= 0.0:
                return
            _, _, rel_a, rel_b = self._relative_std(sol, noise)
            prior = s.output_error_prior_rel_std
            # A within a third of its prior, B within its prior: the output is nearly linear
            # in A and mu, and B is the slowest to come from the windows (30 % until 0.3 s on
            # the noisy loop at a = 20). A start the model cannot have is no start: B < 0 (a
            # motor that gains energy) or more friction than the largest drive so far.
            mu, _ = self._friction(sol)
            drive = abs(sol.A) * stage.largest_voltage
            if rel_a > prior / 3.0 or rel_b > prior or sol.B < 0.0 or mu > drive:
                return
            scales = (abs(sol.A), max(abs(sol.B), s.viscous_scale), max(mu, drive))
            if not stage.start((sol.A, sol.B, mu), (prior * scales[0], prior * scales[1],
                                                    prior * scales[2]), stage_noise):
                return
        state = stage.advance(stage_noise)
        if state is None or state.A * s.A0 <= 0.0 or not state.mu >= 0.0:
            return
        a_std, b_std = stage.deviations(state)
        rel_a = a_std / abs(state.A)
        # B acts on a record of length t through exp(-B t): for B t < 1 the record
        # determines B t, and B's deviation is relative to 1/t (output_error_ready_rel_std).
        ready_b = b_std / max(abs(state.B), 1.0 / state.t)
        ready = s.output_error_ready_rel_std
        if not (rel_a <= ready and ready_b <= ready and math.isfinite(state.B)):
            return
        # Compared with the reported identification in its own measure (the windows': B
        # relative to max(|B|, viscous_scale)), or a window's estimate would replace a better
        # one of the stage whenever |B| < viscous_scale.
        rel_b = b_std / max(abs(state.B), s.viscous_scale)
        candidate = Published(A=state.A, B=state.B, mu=state.mu, c=0.0,
                              var=rel_a ** 2 + rel_b ** 2, A_std=a_std, B_std=b_std,
                              duration=state.t)
        pub = self._published
        if pub is None:
            self._publish(candidate)
        elif candidate.var < pub.var and not self._differs(pub, state.A, state.B, a_std, b_std):
            # As for the windows: a better estimate of the same motor refines the reported
            # one; one that differs from it beyond the change tolerance and five combined
            # deviations is no refinement of it.
            self._refine(candidate)

    def _consistent(self, sol: IdentifierSolution) -> bool:
        s = self._settings
        if len(self._history) < self._consistency_n:
            return False
        gains = [a_val for a_val, _ in self._history]
        viscous = [b_val for _, b_val in self._history]
        return bool(max(gains) - min(gains) <= s.consistency_tol * abs(sol.A)
                    and max(viscous) - min(viscous)
                    <= s.consistency_tol * max(abs(sol.B), s.viscous_scale))

    def _differs(self, pub: Published, a_val: float, b_val: float, a_std: float,
                 b_std: float) -> bool:
        s = self._settings
        for old_v, new_v, old_sd, new_sd, scale in (
                (pub.A, a_val, pub.A_std, a_std, abs(pub.A)),
                (pub.B, b_val, pub.B_std, b_std, max(abs(pub.B), s.viscous_scale))):
            diff = abs(new_v - old_v)
            if diff > s.change_tolerance * scale and diff > 5.0 * math.hypot(old_sd, new_sd):
                return True
        return False

    def _publish(self, candidate: Published) -> None:
        self._identified = True
        self.counters['identifications'] += 1
        self._refine(candidate)

    def _refine(self, candidate: Published) -> None:
        """Report a better identification of the same motor: the estimate and every model.

        The model of the state estimates near rest (a start, a creep, a stop, the standstill
        margin) is this one too: near rest the drive beyond the friction is a small
        difference of two large terms, and the best identification judges it best.
        """
        self._published = candidate
        self._model = (candidate.A, candidate.B)
        self._observer.set_model(candidate.A, candidate.B)
