"""The state the algebraic estimator keeps between samples, and what its parts share.

:class:`EstimatorBase` holds the samples, the models and the windows' bookkeeping, and the
helpers that the identification (``identification.py``), the states near rest
(``near_rest.py``) and the sample's handling (``estimator.py``) all use.
"""

from collections import deque
from dataclasses import replace
from itertools import islice
import math
from typing import Any, Deque, Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from .estimates import Estimate, Published
from .estimator_settings import EstimatorSettings
from .hybrid import VelocityEnvelope
from .identifier import ParameterIdentifier
from .kernels import FloatArray
from .noise import least_squares_slope, least_squares_slope_reference, NoiseMonitor
from .numerical import NumericalDifferentiator
from .output_error import OutputErrorStage
from .pooling import PoolIteration
from .states import StateObserver
from .window_solution import IdentifierSolution, WindowInformation

#: Windows kept for pooling under model error (misfit_policy 'scale', or 'auto' once the model
#: is found not to fit): a memory bound; beyond it the oldest windows are forgotten (256
#: windows are minutes of a real drive's strokes).
POOLED_WINDOWS = 256
#: The estimator's counters (``counters``), in order.
COUNTERS = ('samples', 'rejected_non_finite', 'rejected_duplicate', 'rejected_out_of_order',
            'time_reversals', 'gaps', 'identifications', 'parameter_changes', 'windows',
            'model_violations', 'bridged')


class Reported(NamedTuple):
    """What the estimates report of the identification until the next sample is identified.

    Attributes
    ----------
    A, B, mu, c : float
        rad/(s^2 V), 1/s, rad/s^2, rad/s^2.
    A_std, B_std : float
        Their predicted deviations, same units (``UNKNOWN_STD`` where unknown).
    duration : float
        Length of the data of the identification, s.
    status, mismatch : str
        The estimate's ``status`` and ``model_mismatch``.
    ready : bool
        Whether the identification is reported (published).
    """

    A: float
    B: float
    mu: float
    c: float
    A_std: float
    B_std: float
    duration: float
    status: str
    mismatch: str
    ready: bool


class EstimatorBase:
    """Samples, models and bookkeeping of :class:`~algebraic_estimator.AlgebraicEstimator`.

    Parameters
    ----------
    settings : EstimatorSettings, optional
        All settings; keyword arguments override its fields (or build it from the defaults).
    reference : bool, optional
        Compute with the plain formulation of the identifier and the state filters instead
        of the batched one (the same estimates to rounding; slower). The tests run both on
        the same samples.

    """

    def __init__(self, settings: Optional[EstimatorSettings] = None, *,
                 reference: bool = False, **overrides: Any) -> None:
        if settings is None:
            settings = EstimatorSettings(**overrides)
        elif overrides:
            settings = replace(settings, **overrides)
        if not settings.sample_time > 0.0:
            raise ValueError('sample_time = 0 (from the stamps) needs the StampedEstimator, '
                             'which takes it from them; AlgebraicEstimator needs it > 0 [s]')
        self._settings = settings
        h = settings.sample_time
        self._h = h
        self._state_n = max(2, int(round(settings.state_window / h)))
        self._initial_n = max(2, int(round(settings.initial_state_window / h)))
        self._observer = StateObserver(h, max(self._state_n, self._initial_n),
                                       reference=reference)
        self._numerical = NumericalDifferentiator(h)
        self._reference = reference
        self._least_squares_slope = (least_squares_slope_reference if reference
                                     else least_squares_slope)
        self._identifier = ParameterIdentifier(h, reference=reference)
        self._consistency_n = settings.consistency_window
        self._change_n = max(1, int(round(settings.change_confirm_time / h)))
        self.counters: Dict[str, int] = {}
        self.last_rejection = ''
        # Identification state (set by reset()).
        self._window_info: Optional[WindowInformation] = None
        self._window_solution: Optional[IdentifierSolution] = None
        # The sign of the current window's first non-zero voltage, and whether the drive may
        # have let the motor stop inside the window (a voltage of the other sign has followed,
        # or the identified drive was within the friction).
        self._window_voltage_sign = 0.0
        self._window_turned = False
        # rad/s: disagreement of the window filters with the positions near standstill.
        self._model_doubt = 0.0
        # The current window's own error covariance under model error (see _solve).
        self._window_covariance: Optional[FloatArray] = None
        # Closed windows' (A, B) and own error covariances for pool_windows, their
        # between-window covariance T and the sums of (V_i + T)^-1 and (V_i + T)^-1 x_i.
        self._pooled: Deque[Tuple[FloatArray, FloatArray]]
        self._between: FloatArray
        self._pool_information: FloatArray
        self._pool_moment: FloatArray
        # The re-fit of T in progress after a window closed (identification._pool_window).
        self._pool_fit: Optional[PoolIteration]
        # The information of the closed windows (set by _clear_archive()).
        self._archive_normal: FloatArray
        self._archive_moment: FloatArray
        self._archive_duration: float
        self._archive_chi2: float
        self._archive_dof: int
        self._archive_sign_normal: FloatArray
        self._archive_sign_moment: FloatArray
        self._archive_gamma: FloatArray
        self._archive_gamma_weight: FloatArray
        self._clear_archive()
        self._reset_counters()
        self.reset()

    @property
    def settings(self) -> EstimatorSettings:
        """The settings in use."""
        return self._settings

    def _reset_counters(self) -> None:
        for key in COUNTERS:
            self.counters[key] = 0

    def reset(self) -> None:
        """Restart identification from scratch (A0, B0 again); the counters are kept."""
        s = self._settings
        self._model: Tuple[float, float] = (s.A0, s.B0)
        self._observer.set_model(s.A0, s.B0)
        self._identified = False
        self._published: Optional[Published] = None
        self._last: Optional[Estimate] = None
        # The newest sample's identification is due (AlgebraicEstimator.finish), and what the
        # estimates report of the identification (None: worked out at the next sample).
        self._pending = False
        self._reported: Optional[Reported] = None
        self._window_sign = 0
        self._window_info = None
        self._window_ok = False
        self._solution: Optional[IdentifierSolution] = None
        # Model error (misfit_policy 'auto'): windows restarted as model violations within the
        # current motion since the last window that fitted, whether the model was found not
        # to fit, and why.
        self._violations_in_row = 0
        self._mismatched = s.misfit_policy == 'scale'
        self._mismatch = ''
        self._clear_archive()
        self._noise = NoiseMonitor()
        self._restart_windows()
        # The output-error stage follows the record from this sample, the motor at rest.
        self._stage: Optional[OutputErrorStage] = (
            OutputErrorStage(self._h) if s.uses_output_error else None)

    def _restart_windows(self) -> None:
        """Forget the samples (after a reset, a gap or a time reversal), not the results."""
        # The output-error stage needs the whole record from rest: a gap ends it.
        self._stage = None
        # Closing the window below may refine the identification.
        self._reported = None
        self._last_t: Optional[float] = None
        self._observer.reset()
        self._numerical.reset()
        # The sensor's noise goes on across a gap (its differences restart with the samples).
        self._last_measured: Optional[float] = None
        # Recent samples for the delayed identifier: (theta, voltage, omega2), oldest first.
        size = 2 * self._settings.sign_window + 1
        self._recent: Deque[Tuple[float, float, float, bool]] = deque(maxlen=size)
        self._omega1 = 0.0
        self._omega2 = 0.0
        self._since_origin = 0
        # Intervals since the first sample of the current motion in one direction, as the
        # delayed identifier classified it before identification (None: at rest, not known
        # yet, or a motion that began once identified), and the direction of the last
        # classified sample.
        self._segment_age: Optional[int] = None
        self._center_direction = 0
        # From rest (see _from_rest): the model's velocity and the samples since the last
        # standstill decision (None outside a rest, and once the window filters have a window
        # wholly in the motion), the model's displacement since the rest began, and the
        # measured positions since then, less that displacement.
        self._launch: Optional[Tuple[float, int]] = None
        # Samples left until the window filters' window is wholly after a rest whose model
        # from rest the samples disagreed with (see _states).
        self._straddle = 0
        self._displacement = 0.0
        self._rest: Deque[float] = deque(maxlen=self._state_n)
        # The velocities the model allows since the last estimate of the window filters
        # wholly in the motion (see _follow_envelope); None while they are not in charge.
        self._envelope: Optional[VelocityEnvelope] = None
        # The measured positions since that estimate, less the model's nominal displacement.
        self._carried: Deque[float] = deque(maxlen=4 * self._state_n)
        self._close_window(archive=True)

    def _clear_archive(self) -> None:
        """Forget the information of closed windows (a reset or a changed motor)."""
        self._archive_normal = np.zeros((2, 2))
        self._archive_moment = np.zeros(2)
        self._archive_duration = 0.0
        self._archive_chi2 = 0.0
        self._archive_dof = 0
        # Per direction of motion (index 0 forward, 1 backward): the normal equations, and
        # the pooled friction terms of gamma_moments with their weights.
        self._archive_sign_normal = np.zeros((2, 2, 2))
        self._archive_sign_moment = np.zeros((2, 2))
        self._archive_gamma = np.zeros((2, 7))
        self._archive_gamma_weight = np.zeros(2)
        self._pooled = deque(maxlen=POOLED_WINDOWS)
        self._between = np.zeros((2, 2))
        self._pool_information = np.zeros((2, 2))
        self._pool_moment = np.zeros(2)
        self._pool_fit = None
        # Evidence on the model before ready (identification._record_evidence): the summed
        # misfit and redundancy of every closed window, and their (A, B, V_AA, V_AB, V_BB)
        # (at most POOLED_WINDOWS, the latest).
        self._evidence_chi2 = 0.0
        self._evidence_dof = 0
        self._evidence_fit_chi2 = 0.0  # of the windows that held one motion by the model
        self._evidence_fit_dof = 0
        self._evidence: List[Tuple[float, float, float, float, float]] = []
        self._history: Deque[Tuple[float, float]] = deque(maxlen=self._consistency_n)
        self._solution = None
        # The stall of the identification (see _check_stall): the best of max(relative
        # deviation of A, of B), and when it last fell by 5 %.
        self._stall_best = math.inf
        self._stall_since = math.nan

    def _close_window(self, archive: bool = False) -> None:
        """End the current identification window (``identification.WindowIdentification``)."""
        raise NotImplementedError

    def _current_gain(self) -> float:
        if self._published is not None:
            return self._published.A
        if self._solution is not None:
            return self._solution.A
        return self._model[0]

    def _current_viscous(self) -> float:
        if self._published is not None:
            return self._published.B
        if self._solution is not None:
            return self._solution.B
        return self._model[1]

    def noise_std(self) -> float:
        """Return the position noise used for the predicted deviations, rad."""
        std = self._noise.std
        if not math.isfinite(std):
            return math.inf
        # max(std, quantization, floor) as the builtin compares, which costs ten times as
        # much on floats; it runs a few times per sample.
        quantization = self._noise.quantization
        floor = self._settings.noise_floor
        std = quantization if quantization > std else std
        return floor if floor > std else std

    def _slope(self, lo: int, hi: int) -> Tuple[float, float]:
        """Least-squares slope (rad/s) of the recent samples lo..hi and its noise gain (1/s)."""
        return self._least_squares_slope(
            [sample[0] for sample in islice(self._recent, lo, hi + 1)], self._h)

    def _centered_slope(self, center: int) -> Tuple[float, float]:
        """Least-squares slope (rad/s) of the samples around ``center`` and its noise gain."""
        d = self._settings.sign_window
        lo, hi = center - d, center + d
        newest = len(self._recent) - 1
        # Clamped to the samples there are, by comparison (cheaper than max and min).
        return self._slope(lo if lo > 0 else 0, hi if hi < newest else newest)
