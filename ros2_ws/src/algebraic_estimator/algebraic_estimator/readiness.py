"""Readiness and the reported identification: when an estimate is certified, refined, changed.

The judgement of :class:`~algebraic_estimator.AlgebraicEstimator` on the windows'
identification (``identification.py``): the relative deviations readiness compares with
``ready_rel_std``, the consistency of the last estimates, a stalled identification, a
confirmed change of the motor, the output-error stage's readiness, and the reported estimate
with its refinements (``docs/derivation.md``, sections 6 and 10).
"""

import math
from typing import Optional, Tuple

from .estimates import Published
from .friction import DirectionFriction
from .noise import DIRECTION_DEVIATIONS, MISFIT_FLOOR
from .window_solution import IdentifierSolution

#: Readiness: the rows' misfit may be at most this many times the noise variance (per degree
#: of freedom); a window whose misfit exceeds MODEL_VIOLATION times it is restarted. Under the
#: model the misfit is chi-square with the window's redundant rows as degrees of freedom (two
#: with the four default rows): beyond 9 per degree it has the probability exp(-9) = 1.2e-4,
#: a window that fits the noise alone is not held back; beyond 100 exp(-100) = 4e-44, nothing
#: the noise does (docs/derivation.md, section 9).
CHI2_READY = 9.0
MODEL_VIOLATION = 100.0
#: An identification stalls where the worst relative deviation of A and B has not fallen by
#: this fraction for ``stall_time`` (dimensionless): the information, which grows like the
#: inverse square of the deviations, has grown by less than 1 / (1 - 0.05)^2 - 1 = 11 %.
STALL_PROGRESS = 0.05
#: The output-error stage starts once A's algebraic relative deviation is within
#: ``output_error_prior_rel_std`` over this and B's within ``output_error_prior_rel_std``
#: (dimensionless): the record's output is nearly linear in A and mu, so A's start sets how
#: far the first pass has to go; B comes the slowest from the windows.
PRIOR_A_RATIO = 3.0


class Readiness(DirectionFriction):
    """Readiness, the reported estimate and its refinements, and a changed motor."""

    #: Confident windows in a row that differ from the reported estimate (``_judge``).
    _change_count: int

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
        elif (rel_a ** 2 + rel_b ** 2 < pub.var and not self._stage_in_charge()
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

        The worst of the relative deviations of A and B must not have fallen by
        ``STALL_PROGRESS`` for ``stall_time``, and be within ``stall_rel_std``; the rest is as
        for readiness: A non-zero (of either sign), the last estimates consistent, the window
        long enough.
        """
        s = self._settings
        if s.stall_time <= 0.0 or not math.isfinite(noise):
            return
        deviations = self._relative_std(sol, noise)
        worst = max(deviations[2], deviations[3])
        if not math.isfinite(worst):
            return
        if worst <= (1.0 - STALL_PROGRESS) * self._stall_best:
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
            # in A and mu, and B is the slowest to come from the windows. A start the model
            # cannot have is no start: B < 0 (a motor that gains energy) or more friction
            # than the largest drive so far.
            mu, _ = self._friction(sol)
            drive = abs(sol.A) * stage.largest_voltage
            if rel_a > prior / PRIOR_A_RATIO or rel_b > prior or sol.B < 0.0 or mu > drive:
                return
            scales = (abs(sol.A), max(abs(sol.B), s.viscous_scale), max(mu, drive))
            if not stage.start((sol.A, sol.B, mu), (prior * scales[0], prior * scales[1],
                                                    prior * scales[2]), stage_noise):
                return
        state = stage.advance(stage_noise)
        stage.fit = None
        if state is None:
            return  # a pass catching up: the latest fit was the record's (stage.follows)
        a_std, b_std = stage.deviations(state)
        stage.follows = (state.A * s.A0 > 0.0 and state.mu >= 0.0 and math.isfinite(a_std)
                         and math.isfinite(b_std) and math.isfinite(state.B))
        if not stage.follows:
            return
        rel_a = a_std / abs(state.A)
        # Compared with the reported identification in its own measure (the windows': B
        # relative to max(|B|, viscous_scale)), or a window's estimate would replace a better
        # one of the stage whenever |B| < viscous_scale.
        rel_b = b_std / max(abs(state.B), s.viscous_scale)
        candidate = Published(A=state.A, B=state.B, mu=state.mu, c=0.0,
                              var=rel_a ** 2 + rel_b ** 2, A_std=a_std, B_std=b_std,
                              duration=state.t)
        # Before ready the estimate reports it where it is more precise than the windows'
        # running solution (:meth:`_unready_fit`).
        stage.fit = candidate
        # B acts on a record of length t through exp(-B t): for B t < 1 the record
        # determines B t, and B's deviation is relative to 1/t (output_error_ready_rel_std).
        ready_b = b_std / max(abs(state.B), 1.0 / state.t)
        ready = s.output_error_ready_rel_std
        if not (rel_a <= ready and ready_b <= ready):
            return
        pub = self._published
        if pub is None:
            self._publish(candidate)
        elif candidate.var < pub.var and not self._differs(pub, state.A, state.B, a_std, b_std):
            # As for the windows: a better estimate of the same motor refines the reported
            # one; one that differs from it beyond the change tolerance and
            # DIRECTION_DEVIATIONS combined deviations is no refinement of it.
            self._refine(candidate)

    def _stage_in_charge(self) -> bool:
        """Whether the output-error stage alone refines the reported identification.

        While it follows the record with a fit whose deviations are known (the spread of
        the record's blocks agrees with the model; also while a new pass catches up), that
        fit is the maximum-likelihood estimate of the whole record, whose covariance is the
        Cramer-Rao bound: no subset of the same samples, the windows' rows, is more
        precise, and a window's deviations below the fit's understate its error (in the
        fast motor's closed loop a window that ends where the motor comes to rest was 2 %
        off at deviations of 0.2 %).
        """
        stage = self._stage
        return stage is not None and stage.follows and not stage.failed

    def _unready_fit(self, sol: IdentifierSolution, a_std: float,
                     b_std: float) -> Optional[Published]:
        """Return the stage's fit where the estimate reports it before ready, else None.

        Before ready the estimate reports the most precise values there are: the stage's
        converged fit, with its deviations (``OutputErrorStage.deviations``: finite only
        while the spread of the record's blocks agrees with the model), where its relative
        variance of A and B is below that of the windows' running solution ``sol``
        (deviations ``a_std``, ``b_std``, both relative as for refinement), or the windows'
        deviations are not known (with one window). Readiness is not changed by it: the fit
        is reported, not certified, and with the deviations of ``_covering_fit_deviations``.
        """
        stage = self._stage
        fit = stage.fit if stage is not None else None
        if fit is None:
            return None
        windows = ((a_std / abs(sol.A)) ** 2
                   + (b_std / max(abs(sol.B), self._settings.viscous_scale)) ** 2
                   if sol.A != 0.0 else math.inf)
        return fit if not fit.var >= windows else None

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
        """Whether (a_val, b_val) is another motor than ``pub``: a two-sided test.

        A or B differs by more than ``change_tolerance`` (relative) and by more than
        ``DIRECTION_DEVIATIONS`` of the two estimates' combined deviation, the level of a
        decision whose false alarm enters the identification (here: forgets it).
        """
        s = self._settings
        for old_v, new_v, old_sd, new_sd, scale in (
                (pub.A, a_val, pub.A_std, a_std, abs(pub.A)),
                (pub.B, b_val, pub.B_std, b_std, max(abs(pub.B), s.viscous_scale))):
            diff = abs(new_v - old_v)
            if (diff > s.change_tolerance * scale
                    and diff > DIRECTION_DEVIATIONS * math.hypot(old_sd, new_sd)):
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
