"""What the algebraic estimator reports: the estimate of a sample, and its parts.

Pure Python dataclasses.
"""

from dataclasses import dataclass, fields, MISSING
import math
from typing import Any, Dict

#: Standard deviation reported while it is not known yet (the noise or the window is not
#: estimated): large and finite, so that nothing non-finite is ever reported, and a consumer
#: that divides by it gets a gain of about zero.
UNKNOWN_STD = 1e9


@dataclass(frozen=True)
class Estimate:
    """What the estimator says after a sample.

    Attributes
    ----------
    t : float
        Time of the sample, s.
    A, B, mu : float
        Gain rad/(s^2 V), viscous coefficient 1/s, Coulomb coefficient rad/s^2. Once ready,
        the identified values; before, the most precise running values: the output-error
        stage's converged fit where its relative variance of A and B is the smaller
        (``status`` then says '(output-error fit)'), else the windows' (or A0, B0, 0).
    c : float
        Constant offset of the friction, rad/s^2 (0 unless ``friction_offset``, and until
        both directions of motion have been seen).
    velocity, acceleration : float
        Estimated states at t, rad/s and rad/s^2 (from the left: the acceleration under the
        voltage held over the interval that ends at t).
    ready : bool
        True when A and B are known to be right (see :class:`EstimatorSettings`).
    A_std, B_std : float
        Predicted standard deviations of A and B, same units (``UNKNOWN_STD`` = 1e9 while
        unknown). Before ready, those of the values reported: the stage's fit's, at least
        the windows' plus a third of the difference between the two, or the noise's scaled
        by the rows' misfit and widened by the windows' scatter with Student's small-sample
        factor, from the second window on (unknown with one window: ``docs/derivation.md``
        sections 9 and 10).
    velocity_std : float
        Predicted standard deviation of ``velocity`` from the position noise, rad/s
        (``UNKNOWN_STD`` while the noise or the window is not known yet; 0 at a standstill
        decision, where the velocity is the model's 0, not a filter's output, and during a
        start from rest the model's error from the identification's deviation).
    noise_std : float
        Estimated standard deviation of the position noise, rad.
    identification_time : float
        Length of the window the reported A, B come from, s.
    status : str
        A short human-readable state.
    accepted : bool
        False when the sample was rejected (the previous values are repeated).
    position : float
        Estimated position at t, rad: the measurement itself (or the prediction that bridged
        a missing one) while the motor moves; from a standstill decision until the window
        filters take over again, the rest position (the mean of the last measured samples
        since the stop, at most ``state_window``, each less the model's displacement since)
        plus the model's displacement from rest.
    position_std : float
        Predicted standard deviation of ``position`` from the position noise, rad:
        ``noise_std``, or ``noise_std / sqrt(n)`` for the mean of n samples from rest
        (``UNKNOWN_STD`` while the noise is not known yet).

    model_mismatch : str
        Why the model does not explain the data to the position noise ('' while it does),
        and ``status`` says 'model mismatch'. Before ready: the misfit of the windows so far
        is beyond the noise (``docs/derivation.md`` section 9); the deviations then include
        the model error the rows and the windows' scatter show. Once the windows are found
        not to fit (``misfit_policy``): the identification pools them with the empirical
        covariance of their estimates.

    """

    t: float
    A: float
    B: float
    mu: float
    velocity: float
    acceleration: float
    ready: bool
    A_std: float
    B_std: float
    noise_std: float
    identification_time: float
    status: str
    accepted: bool = True
    velocity_std: float = UNKNOWN_STD
    c: float = 0.0
    position: float = math.nan
    position_std: float = UNKNOWN_STD
    model_mismatch: str = ''


def make_estimate(**values: Any) -> Estimate:
    """Return the Estimate of ``values`` (the fields without a default at least).

    The same object as ``Estimate(**values)``, built without the frozen dataclass's
    __init__, which sets each field through object.__setattr__ and costs a sizeable share
    of an estimator update.
    """
    state = object.__new__(Estimate)
    state.__dict__.update(_ESTIMATE_DEFAULTS)
    state.__dict__.update(values)
    return state


_ESTIMATE_DEFAULTS: Dict[str, Any] = {
    field.name: field.default for field in fields(Estimate) if field.default is not MISSING}


@dataclass(frozen=True)
class DirectionEstimates:
    """Direction-dependent friction: one B and one Coulomb level per direction of motion.

    From the same windows as the estimate, with A shared: theta'' + B_pos theta' + mu_pos = A V
    while theta' > 0 and theta'' + B_neg theta' - mu_neg = A V while theta' < 0 (an offset c is
    not separable from asymmetric Coulomb levels; it is inside mu_pos and mu_neg).

    Attributes
    ----------
    A : float
        Gain, rad/(s^2 V).
    B_pos, B_neg : float
        Viscous coefficient moving forward and backward, 1/s.
    mu_pos, mu_neg : float
        Constant friction moving forward and backward, rad/s^2 (both > 0 for a dissipative
        friction).
    """

    A: float
    B_pos: float
    B_neg: float
    mu_pos: float
    mu_neg: float


@dataclass(frozen=True)
class Published:
    """The latched identification that is reported once ready."""

    A: float
    B: float
    mu: float
    c: float
    var: float
    A_std: float
    B_std: float
    duration: float
    stalled: bool = False
