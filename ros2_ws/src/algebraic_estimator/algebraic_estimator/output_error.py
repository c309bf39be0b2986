"""Recursive output-error identification on the exact hybrid model of the motor.

Pure numpy. The algebraic identifier's windows each carry one direction of motion and their own
initial conditions, so every reversal and every stop closes one and throws its boundary
information away. This stage instead follows the whole record with one set of initial
conditions, through reversals and stops, on the exact sampled model of

    theta'' + B theta' + mu sign(theta') = A V,    at rest while |A V| <= mu,

under the voltage V held over each sample interval (zero-order hold), and estimates
x = (theta, theta', A, B, mu) by an extended Kalman filter without process noise: a recursive
Gauss-Newton fit of the positions with the exact sensitivities of the model's output to the
unknowns (``docs/derivation.md``, section "The output-error stage"). Its covariance
approximates the inverse Fisher information of the record, the Cramer-Rao bound, and the
readiness of the estimator is judged from it.

The predicted covariance holds while the model does. A model error the fit absorbs into
(A, B, mu) (a command a sample late, an electrical lag) leaves residuals that follow the motion,
correlated over many samples, so the covariance of white noise understates the error. The
record is therefore also cut into blocks, and the spread of the blocks' contributions to the
fit (the sandwich covariance of a misspecified fit) is compared with the prediction
(:meth:`OutputErrorStage.deviations`).

One step costs the same whatever the record's length: the exact step and its 2x5 Jacobian in
plain floats, the sensitivities, and the 4x4 normal equations' update; reading the fit solves
them (a 4x4 Cholesky factorization). All of it is in plain floats, so that the fit is the same
whatever BLAS kernel numpy would use.
"""

from array import array
import math
from typing import Optional, Tuple

from .estimates import Published
from .output_error_filter import OutputErrorFilter, OutputErrorState


class OutputErrorStage:
    """The whole record from its start, and the Gauss-Newton passes that catch up with it.

    Parameters
    ----------
    sample_time : float
        h, s.
    catch_up : int
        Samples of the record a pass processes per new sample while behind (>= 2): the cost
        per sample stays bounded, and a pass reaches the newest sample after
        backlog / (catch_up - 1) samples.

    Notes
    -----
    Gauss-Newton iterates on a fixed stretch of data; the record grows while a pass catches
    up. So each pass is judged at the sample where the one before it was begun (for the first,
    where it was begun itself, from the algebraic estimates): there both saw the same samples,
    and if the pass's fit there is within ``CONVERGED`` of its deviations of its own nominal
    values for A, B and mu, it was linearized at its result: converged. If not, the next pass
    starts at once, linearized at that fit, and is judged at the same sample. A converged pass
    goes on through the rest of the record and then follows each new sample as it comes; its
    fit is reported. New samples move the fit away from the linearization; where any of A, B,
    mu moves by more than ``RELINEARIZE`` of its prior deviation, or so far that the
    second-order error of the move exceeds ``CONVERGED`` of its own deviation, a new pass is
    begun (judged at the newest sample), and the old one goes on following the new samples,
    and is reported, until the new one has converged and caught up: one more step a sample
    meanwhile. After ``MAX_PASSES`` passes in a row without convergence the model does not
    explain the record, and the stage gives up (:attr:`failed`). The record (two floats a
    sample) is kept up to ``MAX_RECORD`` samples; beyond, the current pass follows the samples
    on its linearization and no new pass starts.
    """

    #: A pass has converged when its fit of A, B and mu is each within this many of their
    #: deviations of its nominal values (dimensionless), on the samples its nominal values came
    #: from: the neglected second-order terms are then a fraction of that.
    CONVERGED = 0.5
    #: Relinearize once the fit moves by this fraction of the prior deviations (with the
    #: estimator's 30 % priors: 1 % of A, B, mu), or sooner once the second-order error of
    #: the move exceeds ``CONVERGED`` of the fit's own deviation (:meth:`_drifted`: on exact
    #: data, where the deviations are 1e-9 of the values). The output is linear in A and mu
    #: for a given pattern of stops and reversals and nearly so in B; a 1 % correction leaves
    #: a second-order error of about 1e-4, a few hundredths of the deviations a switch needs
    #: (0.5 %).
    RELINEARIZE = 1.0 / 30.0
    #: Passes in a row without convergence before the stage gives up: Gauss-Newton from a
    #: start within the prior converges in one to three on the motor's records.
    MAX_PASSES = 6
    #: Samples of the record kept for new passes: 2^20, 17 min at 1 kHz, 16 MB.
    MAX_RECORD = 1 << 20

    #: One-sided normal quantile of the test that the blocks spread beyond the prediction:
    #: 2.326, a level of 1 % (the spread of blocks of white noise exceeds the bound once in
    #: a hundred reads).
    SPREAD_QUANTILE = 2.326

    def __init__(self, sample_time: float, catch_up: int = 4) -> None:
        if catch_up < 2:
            raise ValueError(f'catch_up must be an integer >= 2, got {catch_up!r}')
        self._h = sample_time
        self._catch_up = catch_up
        self._voltages = array('d')
        self._positions = array('d')
        self._next = 0
        self._check = 0
        self._origin: Optional[float] = None
        self._filter: Optional[OutputErrorFilter] = None
        # The converged pass that is reported while a relinearized one catches up.
        self._follower: Optional[OutputErrorFilter] = None
        self._follower_next = 0
        self._prior: Tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._prior_std: Tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._noise = 0.0
        self._unconverged = 0
        self.passes = 0
        #: The latest fit the estimator judged (converged, with finite deviations), as it
        #: would be reported; None while there is none (set by the estimator).
        self.fit: Optional[Published] = None
        #: Whether the latest fit the estimator judged had known deviations (set by it): the
        #: stage then follows the record, also while a new pass catches up.
        self.follows = False
        self.converged = False
        self.failed = False
        self.largest_voltage = 0.0

    @property
    def started(self) -> bool:
        """Whether the passes have begun (or given up)."""
        return self._filter is not None or self.failed

    @property
    def backlog(self) -> int:
        """Samples of the record the current pass has not processed yet."""
        return len(self._voltages) - self._next

    def push(self, position: Optional[float], voltage: float) -> None:
        """Add a sample: position at its time (None: not measured), rad; voltage before it, V.

        The first sample's voltage is unknown and unused: it is the origin.
        """
        if self._origin is None:
            self._origin = position if position is not None else math.nan
            return
        self.largest_voltage = max(self.largest_voltage, abs(voltage))
        if self.failed:
            return
        if len(self._voltages) >= self.MAX_RECORD and self._filter is not None and \
                self.converged and self.backlog == 0:
            # Full: the converged pass follows on its linearization, without the record.
            self._filter.step(voltage, position, self._noise)
            return
        self._voltages.append(voltage)
        self._positions.append(position if position is not None else math.nan)

    def start(self, parameters: Tuple[float, float, float],
              parameter_std: Tuple[float, float, float], noise_std: float) -> bool:
        """Start the first pass at the origin; False if there is no measured origin."""
        if self._origin is None or not math.isfinite(self._origin):
            return False
        self._prior, self._prior_std = parameters, parameter_std
        self._noise = noise_std
        self._begin_pass(parameters, len(self._voltages), noise_std)
        return True

    def _begin_pass(self, nominal: Tuple[float, float, float], check: int,
                    noise_std: float) -> None:
        assert self._origin is not None
        self.passes += 1
        self._unconverged += 1
        self.converged = False
        self._next = 0
        self._check = check
        self._filter = OutputErrorFilter(self._h, self._origin, nominal, self._prior,
                                         self._prior_std, noise_std)

    def advance(self, noise_std: float) -> Optional[OutputErrorState]:
        """Process up to ``catch_up`` samples; return the fit while a converged pass is current.

        Parameters
        ----------
        noise_std : float
            Position noise, rad (> 0), for the samples processed now.
        """
        filt = self._filter
        if filt is None:
            return None
        self._noise = noise_std
        follower = self._follower
        if follower is not None:
            for index in range(self._follower_next, len(self._voltages)):
                follower.step(*self._sample(index), noise_std)
            self._follower_next = len(self._voltages)
        state = self._advance_pass(filt, noise_std)
        if state is not None:
            self._follower = None
            return state
        follower = self._follower  # a relinearization may have begun just now
        if follower is None:
            return None
        # The old pass is a Gauss-Newton step from its own nominal values: its fit is the
        # record's only while the second-order error of that step is within its deviations
        # (a new pass begins at half of them, so that it is there before the old one is
        # off). A pass that converged early (judged where its deviations were wide) and then
        # moved far (on a plant off the model: 26 % of B) is not reported.
        state = follower.state()
        return state if self._linearized_closely(state, follower.nominal, 1.0) else None

    @classmethod
    def deviations(cls, state: OutputErrorState) -> Tuple[float, float]:
        """Return the deviations of A and B the fit is judged by, rad/(s^2 V) and 1/s.

        The predicted ones, scaled by the root of the mean squared normalized innovation
        where that exceeds 1 (the residuals' own estimate of the noise when larger than the
        assumed one); infinite where the spread of the record's blocks exceeds the
        prediction over the same samples (both read where the last block closed) for A, B
        or mu beyond what blocks of white noise give at the level of ``SPREAD_QUANTILE``.
        There the model does not explain the record: a model error absorbed into (A, B,
        mu) biases them by many deviations, a bias that no covariance
        of the fit measures (the sandwich is the spread about the misspecified model's best
        fit, not about the motor), so the fit has no deviation to be judged by. While the
        model holds, the ratio of the spread's variance to the prediction is about
        chi2(k) / k for k blocks, whose quantile is the Wilson-Hilferty form
        (1 - 2/(9k) + z sqrt(2/(9k)))^3.
        """
        inflation = math.sqrt(max(state.innovation_chi2, 1.0))
        predicted = (inflation * state.A_std, inflation * state.B_std)
        spread = (state.A_spread_std, state.B_spread_std, state.mu_spread_std)
        # The spread is that of the closed blocks, read where the last one closed: it is
        # compared with the prediction read there, over the same samples.
        at_spread = (state.A_spread_predicted, state.B_spread_predicted,
                     state.mu_spread_predicted)
        k = state.blocks
        if k < OutputErrorFilter.MIN_BLOCKS or not all(
                math.isfinite(v) for v in spread + at_spread):
            return predicted
        bound = math.sqrt((1.0 - 2.0 / (9.0 * k)
                           + cls.SPREAD_QUANTILE * math.sqrt(2.0 / (9.0 * k))) ** 3)
        if any(wide > bound * narrow for wide, narrow in zip(spread, at_spread)):
            return math.inf, math.inf
        return predicted

    def _sample(self, index: int) -> Tuple[float, Optional[float]]:
        position = self._positions[index]
        return self._voltages[index], position if math.isfinite(position) else None

    def _advance_pass(self, filt: OutputErrorFilter,
                      noise_std: float) -> Optional[OutputErrorState]:
        """Advance the current pass; return its fit once converged and caught up."""
        end = min(self._next + self._catch_up, len(self._voltages))
        if not self.converged:
            end = min(end, max(self._check, self._next))
        for index in range(self._next, end):
            filt.step(*self._sample(index), noise_std)
        self._next = end
        if not self.converged:
            if end < self._check:
                return None
            state = filt.state()
            if not all(math.isfinite(v) for v in (state.A, state.B, state.mu)):
                self._give_up()
                return None
            if self._moved(state, filt.nominal) <= self.CONVERGED:
                self.converged = True
                self._unconverged = 0
            elif self._unconverged >= self.MAX_PASSES:
                self._give_up()
                return None
            else:
                self._begin_pass((state.A, state.B, max(state.mu, 0.0)), self._check,
                                 noise_std)
                return None
        if self._next < len(self._voltages):
            return None
        state = filt.state()
        if self._drifted(state, filt.nominal) and len(self._voltages) < self.MAX_RECORD:
            self._unconverged = 0
            self._follower, self._follower_next = filt, len(self._voltages)
            self._begin_pass((state.A, state.B, max(state.mu, 0.0)), len(self._voltages),
                             noise_std)
            return None
        return state

    def _drifted(self, state: OutputErrorState, nominal: Tuple[float, float, float]) -> bool:
        """Whether the fit has moved so far from its linearization that it needs a new one.

        A move of u prior deviations (u = |fit - nominal| / prior_std) leaves a second-order
        error of about prior_std u^2 (the output is linear in A and mu for a given pattern
        of stops and reversals; in B the relative curvature is of order one, and the prior
        deviation is 30 % of the value). The fit is reported as the solution of the
        record only while that error is within ``CONVERGED`` of its own deviation, and while
        u is within ``RELINEARIZE``.
        """
        for value, start, prior in zip((state.A, state.B, state.mu), nominal, self._prior_std):
            if not (prior > 0.0 and abs(value - start) <= self.RELINEARIZE * prior):
                return True
        return not self._linearized_closely(state, nominal, self.CONVERGED)

    def _linearized_closely(self, state: OutputErrorState, nominal: Tuple[float, float, float],
                            share: float) -> bool:
        """Whether the fit's move leaves a second-order error within its deviations.

        prior_std u^2 within ``share`` of the fit's deviation, for each of A, B and mu (see
        :meth:`_drifted`).
        """
        for value, start, prior, std in zip(
                (state.A, state.B, state.mu), nominal, self._prior_std,
                (state.A_std, state.B_std, state.mu_std)):
            if not prior > 0.0:
                return False
            moved = abs(value - start) / prior
            if not prior * moved * moved <= share * std:
                return False
        return True

    @staticmethod
    def _moved(state: OutputErrorState, nominal: Tuple[float, float, float]) -> float:
        """Largest |fit - nominal| of A, B, mu in units of the fit's deviations."""
        return max(abs(value - start) / std if std > 0.0 else 0.0
                   for value, start, std in zip((state.A, state.B, state.mu), nominal,
                                                (state.A_std, state.B_std, state.mu_std)))

    def _give_up(self) -> None:
        self.failed = True
        self._filter = None
        self._follower = None
        self._voltages = array('d')
        self._positions = array('d')
        self._next = 0
