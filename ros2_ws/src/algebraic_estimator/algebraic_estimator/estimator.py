"""The on-line algebraic estimator of a DC motor: parameters, states, friction, readiness.

Pure numpy; the ROS node in ``node.py`` only converts messages. One call of
:meth:`AlgebraicEstimator.update` per sample, at a cost that does not depend on how long the
estimator has run.

The model is the paper's eq. (4) with Coulomb friction, and optionally a constant offset c
(``friction_offset``: a real drive's gravity, cable or preload force),

    theta'' + B theta' + mu sign(theta') + c = A V,

theta in rad (or whatever unit the position has: nothing here assumes radians), V in V.
"""

from collections import deque
from dataclasses import dataclass, fields, replace
import math
from typing import Any, Deque, Dict, Optional, Sequence, Tuple

from dc_motor_common.parameters import parameter
import numpy as np

from .hybrid import acceleration_at, hybrid_step, VelocityEnvelope
from .identifier import (
    gamma_from_moments, gamma_moments, IdentifierSolution, ParameterIdentifier, solve_normal,
    WindowInformation)
from .kernels import FloatArray
from .numerical import NumericalDifferentiator
from .output_error import OutputErrorStage
from .states import model_free_states, StateObserver

STATE_METHODS = ('algebraic', 'numerical')
INITIAL_STATE_MODELS = ('model-free', 'A0B0')
MISFIT_POLICIES = ('reject', 'scale')
#: Readiness: the rows' misfit may be at most this many times the noise variance (per degree
#: of freedom); a window whose misfit exceeds MODEL_VIOLATION times it is restarted.
CHI2_READY = 9.0
MODEL_VIOLATION = 100.0
#: Standstill is possible while |A V| <= mu (1 + STANDSTILL_MARGIN): the compensation at rest
#: holds |A V| a few 1e-5 of mu above mu noise-free, where the motor creeps too slowly for the
#: positions to show it; with 1e-3 rad noise the controller's dead zone of three noise
#: deviations lets the PD command at rest reach about 0.03 V, 2-5 % of mu over A, and the
#: motor creeps in stick-slip there (a few mrad/s). At 1 % those samples were not standstill,
#: and the window filters misread the stick-slip by up to 0.3 rad/s (noisy closed loop,
#: 12 seeds: velocity RMS after the switch 0.065 rad/s median; 0.026 at 3 %, 0.038 at 5 %;
#: noise-free and quantized unchanged; over the move's end, ready to 1.2 s, the bench's
#: figure went from 0.037 to 0.046). Wider is worse: at 10 % a motor still moving at
#: 0.2 rad/s near the end of a move passed for stuck within the 0.4 rad/s the noisy slope
#: cannot resolve.
STANDSTILL_MARGIN = 0.03

#: How many of its deviations the drive beyond the friction, |A V - c| - mu, must clear for
#: the model to trust it near rest (a creep, a stop). The identification's deviations are a
#: random-error estimate; with three the weaker motor's noisy loop (A = 12, B = 3, mu = 4,
#: six seeds) ended 0.25 mrad off the target in the median (0.58 worst) against 0.10 (0.21)
#: with ten, the paper's about the same either way (velocity after the switch 0.026 against
#: 0.027 rad/s median, ten seeds). A measured choice, not derived.
CREEP_DEVIATIONS = 10.0

#: The velocity of an estimate of the window filters is taken to lie within this many of its
#: deviations when the model carries it on (a Gaussian error beyond three: 0.27 %).
ENVELOPE_DEVIATIONS = 3.0

#: The misfit test never assumes less position error than this, rad: on exact data the rows
#: still disagree by rounding that grows with the window (about 1e-9 rad after 0.3 s).
MISFIT_FLOOR = 1e-8
#: Standard deviation reported while it is not known yet (the noise or the window is not
#: estimated): large and finite, so that nothing non-finite is ever reported, and a consumer
#: that divides by it gets a gain of about zero.
UNKNOWN_STD = 1e9
#: Robust scale of the fourth difference of white noise: sqrt(1 + 16 + 36 + 16 + 1).
_DIFF4_GAIN = math.sqrt(70.0)
#: Median of |N(0, 1)|.
_MAD_SCALE = 0.6744897501960817


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings of :class:`AlgebraicEstimator`; every field is a ROS parameter of the node.

    Attributes
    ----------
    sample_time : float
        Sampling period h of the position and voltage samples, s. Samples are expected every
        h; a gap of more than 1.5 h restarts the windows (the voltage over it is unknown).
    A0 : float
        Arbitrary initial gain, rad/(s^2 V), used by the state estimates until A is
        identified (paper, note 1). Must be non-zero.
    B0 : float
        Arbitrary initial viscous coefficient, 1/s.
    state_method : str
        'algebraic' (this package) or 'numerical' (the paper's comparison: fifth-order
        backward differences of the position for velocity and acceleration).
    initial_state_model : str
        What the state estimates use before A and B are identified: 'A0B0' (the paper's
        note 1: the exact window filters for the arbitrary A0, B0) or 'model-free' (a fit
        that is exact for any A and B to first order; the default, because with A0 = 1 the
        paper's formula is biased whenever the voltage moves, and in closed loop that bias
        times the initial velocity gain makes the voltage chatter between the rails).
    state_window : float
        Window of the velocity and acceleration estimates once A and B are identified, s.
        Longer is less noisy (the noise gain falls like window^-1.5) but reacts later to a
        reversal of the motion, where the friction changes sign inside the window.
    initial_state_window : float
        The same window while the model is still A0, B0, s. A wrong model biases the
        estimate in proportion to how much the voltage varies over the window, so it is kept
        short.
    sign_window : int
        Half-width D of the centered, model-free slope that decides the direction of motion,
        samples. The identifier runs D samples behind the newest sample so that a reversal or a
        stop is known before the samples around it are integrated.
    ready_rel_std : float
        Readiness: the predicted standard deviations of A and B, relative to their values,
        must both be below this (dimensionless). 0.0035 puts 2 % at 5.7 standard deviations
        (0.0025 switched the noisy closed loop later and on fewer seeds; README, "What has
        been measured").
    consistency_window : int
        Readiness: the estimates of the last this many samples must agree, samples.
    consistency_tol : float
        Readiness: their relative spread must be below this (dimensionless). This guards the
        noise-free case, where the predicted deviation is zero but the quadrature is not.
    min_identification_time : float
        Readiness: the window must be at least this long, s.
    max_window : float
        An identification window is restarted after this long, s (a receding schedule that
        bounds the moments and lets a slowly changing motor be followed).
    change_tolerance : float
        Relative difference between a new confident window and the published estimate above
        which the motor is taken to have changed (dimensionless), provided it is also more
        than five combined standard deviations and persists for ``change_confirm_time``.
    change_confirm_time : float
        How long a change must persist before the estimator re-identifies, s.
    speed_threshold : float
        Speeds below this are treated as standstill whatever the noise, rad/s. Default 0:
        standstill is decided by the hybrid model and by the position noise alone, and on
        exact data a creep of any speed is a motion.
    noise_floor : float
        Lower bound of the position noise used in the predicted deviations, rad: noise-free
        data still carries rounding and quadrature errors.
    time_restart_threshold : float
        A sample older than the previous one by more than this is a restart of the time base
        (a restarted simulator): identification restarts. A smaller step back is an
        out-of-order sample and is dropped, s.
    viscous_scale : float
        Floor of |B| when its deviation is made relative, 1/s (a motor with B = 0 is legal).
        Default 10, the controller's closed-loop pole a (1/s): B's deviation then has to be
        ``ready_rel_std`` of max(|B|, a), which keeps the error it makes in the model's
        velocity over one closed-loop time constant 1/a, and in the PD's damping
        coefficient 2a, within that fraction. Below B = a, B's relative error at ready may be
        larger (3.5 % at three deviations for B = 3): with 0.1 a noisy closed loop on a motor
        with B of a few 1/s waited for B to 0.35 % of itself, and where the pre-switch loop
        stopped short of its target (no compensation yet) it never got there (18 of 75
        noisy runs on 25 random motors at 1e-3 rad; 7 with 10, and B more than 1 % off at
        the switch in 7 of the 68 switches, all with B < 10, largest 5.4 % for B = 0.85,
        against 1 of 57). For identification alone, set it low (``config/emps.yaml``: 0.1).
    stall_time : float
        Readiness when the data stop bringing information: if the predicted relative
        deviations of A and B have not fallen by 5 % for this long, s (0: never), the
        identification is ready once both are within ``stall_rel_std``. Before the switch the
        controller does not compensate the Coulomb friction, and on a motor with a lot of it
        (mu/A of 2.7-4 V) under 1e-3 rad of noise the initial loop stops 0.05-0.1 rad short of
        the reference once the move ends, with B known to 0.4-0.5 %, not to
        ``ready_rel_std``: it never switched (5 of 60 random motors with noise,
        ``scripts/motor_sweep.py``; with this, 1, whose deviations are 8 % and 43 % there).
    stall_rel_std : float
        The relative deviations of A and B within which a stalled identification is ready
        (dimensionless). 0.01: 3 % at three deviations, ample for the pole placement, and the
        controller follows the later, better estimates (``refine_tolerance``).
    friction_offset : bool
        Also identify a constant offset c (rad/s^2) besides the Coulomb friction: the model
        becomes theta'' + B theta' + mu sign(theta') + c = A V. Each window of one direction
        of motion gives its constant friction Gamma = mu sign + c; mu and c are separated once
        both directions have been seen (c is 0 until then).
    misfit_policy : str
        What a window whose rows disagree by more than the position noise explains means.
        'reject' (a simulated or well-modelled motor): something the model does not hold, a
        reversal the slope missed or a changed motor; such a window is not used (beyond 9
        times the noise variance) or restarted (beyond 100 times). 'scale' (a real motor, whose
        unmodelled dynamics exceed the encoder noise by orders of magnitude): every window is
        used, and the predicted deviations are scaled by the square root of the pooled misfit,
        the ordinary least-squares estimate of the error variance; a changed motor is not
        detected (restart identification instead), and once ready the reported estimate is the
        pooled one of all windows so far whenever that is confident.
    output_error : bool
        Follow the algebraic start with the output-error stage (``output_error.py``):
        Gauss-Newton passes that fit (theta(0), A, B, mu) to the whole record from the first
        sample, through reversals and stops, on the exact sampled model with stiction
        (``docs/derivation.md``, section 10). It assumes the motor at rest at the first sample
        (and after a reset), and is dropped after a gap or a detected change of the motor.
        Its own deviations decide readiness (``output_error_ready_rel_std``), and its
        estimate is reported whenever its predicted variance is below the reported one's.
        Needs ``misfit_policy`` 'reject' and no ``friction_offset``.
    output_error_ready_rel_std : float
        Readiness from the output-error stage: its predicted deviations of A and B, relative
        as for ``ready_rel_std``, must both be within this (dimensionless). 0.005 puts 1 % at
        two deviations, the calibration's criterion of the benchmark
        (``scripts/switch_bench.py``).
    output_error_prior_rel_std : float
        The stage starts once the algebraic relative deviation of A is within a third of this
        and that of B within this, from the algebraic estimates with prior deviations of this
        fraction of |A|, max(|B|, ``viscous_scale``) and max(mu, |A| times the largest
        voltage so far, the friction the drive could show at most) (dimensionless). Wide
        against the start's error, so that the record, not the start (which comes from the
        same record), decides.

    """

    # The ROS parameters of the estimator node (dc_motor_common.parameters): one line for a
    # user, unit and the descriptor's inclusive range; the checks are in __post_init__.
    sample_time: float = parameter(
        0.001, 'Sampling period of the position and voltage samples; a gap of more than 1.5 '
        'periods restarts the windows', 's', lower=0.0, upper=math.inf, constraints='> 0')
    A0: float = parameter(
        1.0, 'Initial (arbitrary) gain of the state estimates until A is identified (paper, '
        'note 1)', 'rad/(s^2 V)', lower=-math.inf, upper=math.inf, constraints='finite, non-zero')
    B0: float = parameter(
        1.0, 'Initial (arbitrary) viscous coefficient of the state estimates until B is '
        'identified', '1/s', lower=-math.inf, upper=math.inf, constraints='finite')
    state_method: str = parameter(
        'algebraic', "Velocity and acceleration estimates: 'algebraic' (the window filters) "
        "or 'numerical' (fifth-order backward differences, the paper's comparison)",
        constraints="one of 'algebraic', 'numerical'")
    initial_state_model: str = parameter(
        'model-free', "State estimates before A and B are identified: 'model-free' (exact "
        "for any A and B to first order) or 'A0B0' (the paper's filters for A0, B0)",
        constraints="one of 'model-free', 'A0B0'")
    state_window: float = parameter(
        0.05, 'Window of the velocity and acceleration estimates once A and B are identified; '
        'longer is less noisy but sees a reversal later', 's', lower=0.0, upper=math.inf,
        constraints='>= 2 sample_time')
    initial_state_window: float = parameter(
        0.04, 'Window of the state estimates while the model is still A0, B0 (short: a wrong '
        'model biases them as the voltage varies)', 's', lower=0.0, upper=math.inf,
        constraints='>= 2 sample_time')
    sign_window: int = parameter(
        10, 'Half-width of the centered slope that decides the direction of motion; the '
        'identifier runs this far behind the newest sample', 'samples', lower=1,
        upper=1_000_000, constraints='integer >= 1')
    ready_rel_std: float = parameter(
        0.0035, 'Readiness: the predicted deviations of A and B relative to their values must '
        'both be below this', 'dimensionless', lower=0.0, upper=math.inf, constraints='> 0')
    consistency_window: int = parameter(
        10, 'Readiness: the estimates of the last this many samples must agree', 'samples',
        lower=1, upper=1_000_000, constraints='integer >= 1')
    consistency_tol: float = parameter(
        0.002, 'Readiness: the relative spread of those estimates must be below this (guards '
        'noise-free data)', 'dimensionless', lower=0.0, upper=math.inf, constraints='> 0')
    min_identification_time: float = parameter(
        0.004, 'Readiness: the identification window must be at least this long', 's',
        lower=0.0, upper=math.inf, constraints='>= 0')
    max_window: float = parameter(
        2.0, 'An identification window restarts after this long, so that a slowly changing '
        'motor is followed', 's', lower=0.0, upper=math.inf,
        constraints='> min_identification_time')
    change_tolerance: float = parameter(
        0.03, 'Relative difference between a new confident window and the published estimate '
        'above which the motor has changed (also beyond five deviations, for '
        'change_confirm_time)', 'dimensionless', lower=0.0, upper=math.inf, constraints='> 0')
    change_confirm_time: float = parameter(
        0.05, 'How long a change must persist before the estimator identifies again', 's',
        lower=0.0, upper=math.inf, constraints='>= 0')
    speed_threshold: float = parameter(
        0.0, 'Speeds below this are standstill whatever the noise; 0: standstill is decided '
        'by the model and the position noise alone', 'rad/s', lower=0.0, upper=math.inf,
        constraints='>= 0')
    noise_floor: float = parameter(
        1e-9, 'Least position noise in the predicted deviations (noise-free data still have '
        'rounding and quadrature errors)', 'rad', lower=0.0, upper=math.inf, constraints='> 0')
    time_restart_threshold: float = parameter(
        0.01, 'A sample older than the previous one by more than this restarts '
        'identification (a restarted time base); a smaller step back is dropped', 's',
        lower=0.0, upper=math.inf, constraints='> 0')
    viscous_scale: float = parameter(
        10.0, 'Floor of |B| when its deviation is made relative for readiness (the default is '
        "the controller's pole a); low for identification alone", '1/s', lower=0.0,
        upper=math.inf, constraints='> 0')
    stall_time: float = parameter(
        0.3, 'If the relative deviations of A and B have not fallen by 5 % for this long, '
        'identification is ready once both are within stall_rel_std; 0 never', 's',
        lower=0.0, upper=math.inf, constraints='>= 0 (0: off)')
    stall_rel_std: float = parameter(
        0.01, 'Relative deviations of A and B within which a stalled identification is ready',
        'dimensionless', lower=0.0, upper=math.inf, constraints='> 0')
    friction_offset: bool = parameter(
        False, 'Also identify a constant friction offset c besides the Coulomb friction (mu '
        'and c separate once both directions of motion are seen)',
        constraints='true or false')
    misfit_policy: str = parameter(
        'reject', "Windows whose rows disagree beyond the noise: 'reject' (a well-modelled "
        "motor: not used) or 'scale' (a real motor: used, deviations scaled by the misfit, "
        'no change detection)', constraints="one of 'reject', 'scale'")
    output_error: bool = parameter(
        False, 'Follow the algebraic start with the output-error stage, a Gauss-Newton fit of '
        '(theta(0), A, B, mu) to the whole record; the motor at rest at the first sample',
        constraints="true or false; true needs misfit_policy 'reject' and no "
        'friction_offset')
    output_error_ready_rel_std: float = parameter(
        0.005, 'Readiness from the output-error stage: its relative deviations of A and B '
        'must both be within this', 'dimensionless', lower=0.0, upper=math.inf,
        constraints='> 0')
    output_error_prior_rel_std: float = parameter(
        0.3, 'The output-error stage starts from the algebraic estimates with prior relative '
        'deviations of this, once A is within a third of it and B within it', 'dimensionless',
        lower=0.0, upper=math.inf, constraints='> 0')

    def __post_init__(self) -> None:
        """Validate every field; raise ValueError naming the first bad one."""
        for field in fields(self):
            value = getattr(self, field.name)
            if field.type in (float, 'float'):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f'{field.name} must be a number, got {value!r}')
                if not math.isfinite(value):
                    raise ValueError(f'{field.name} must be finite, got {value!r}')
        positive = ('sample_time', 'state_window', 'initial_state_window', 'ready_rel_std',
                    'consistency_tol', 'max_window', 'change_tolerance', 'noise_floor',
                    'time_restart_threshold', 'viscous_scale', 'stall_rel_std',
                    'output_error_ready_rel_std', 'output_error_prior_rel_std')
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('min_identification_time', 'change_confirm_time', 'speed_threshold',
                     'stall_time'):
            if getattr(self, name) < 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')
        if self.A0 == 0.0:
            raise ValueError('A0 must be non-zero (rad/(s^2 V)), got 0.0')
        if self.initial_state_model not in INITIAL_STATE_MODELS:
            raise ValueError(f'initial_state_model must be one of {INITIAL_STATE_MODELS}, '
                             f'got {self.initial_state_model!r}')
        if self.misfit_policy not in MISFIT_POLICIES:
            raise ValueError(f'misfit_policy must be one of {MISFIT_POLICIES}, '
                             f'got {self.misfit_policy!r}')
        if not isinstance(self.friction_offset, bool):
            raise ValueError(f'friction_offset must be a bool, got {self.friction_offset!r}')
        if not isinstance(self.output_error, bool):
            raise ValueError(f'output_error must be a bool, got {self.output_error!r}')
        if self.output_error and (self.friction_offset or self.misfit_policy != 'reject'):
            raise ValueError(f'output_error needs misfit_policy {"reject"!r} and friction_offset '
                             f'false, got {self.misfit_policy!r} and {self.friction_offset!r}')
        if self.state_method not in STATE_METHODS:
            raise ValueError(
                f'state_method must be one of {STATE_METHODS}, got {self.state_method!r}')
        for name in ('sign_window', 'consistency_window'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'{name} must be an integer >= 1, got {value!r}')
        if self.state_window < 2 * self.sample_time:
            raise ValueError(
                f'state_window must be >= 2 sample times ({2 * self.sample_time} s), '
                f'got {self.state_window!r}')
        if self.initial_state_window < 2 * self.sample_time:
            raise ValueError(
                f'initial_state_window must be >= 2 sample times ({2 * self.sample_time} s), '
                f'got {self.initial_state_window!r}')
        if self.max_window <= self.min_identification_time:
            raise ValueError(
                f'max_window must be > min_identification_time, got {self.max_window!r}')


@dataclass(frozen=True)
class Estimate:
    """What the estimator says after a sample.

    Attributes
    ----------
    t : float
        Time of the sample, s.
    A, B, mu : float
        Gain rad/(s^2 V), viscous coefficient 1/s, Coulomb coefficient rad/s^2. Once ready,
        the identified values; before, the current window's running values (or A0, B0, 0).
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
        unknown).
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
class _Published:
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


class _NoiseMonitor:
    """Robust running estimate of the white position noise from fourth differences."""

    def __init__(self, capacity: int = 256, every: int = 8, minimum: int = 4) -> None:
        self._values: Deque[float] = deque(maxlen=capacity)
        self._every = every
        self._minimum = minimum
        self._since = 0
        self.std = float('nan')
        self._quantum = math.inf
        self._lattice = True

    def reset(self) -> None:
        self._values.clear()
        self._since = 0
        self.std = float('nan')
        self._quantum = math.inf
        self._lattice = True

    def step(self, change: float) -> None:
        """Follow whether the measured positions lie on a lattice (an encoder's counts).

        ``change`` is the difference between two successive measured positions. On a lattice
        of step q every change is a whole number of q: q is the greatest common step of the
        changes seen. Noise or continuous exact data have none (it would be a thousandth of
        a change, or less), and that decides it for good.
        """
        size = abs(change)
        if size == 0.0 or not self._lattice:
            return
        if not math.isfinite(self._quantum):
            self._quantum = size
            return
        common = _common_step(self._quantum, size)
        if common == 0.0:
            self._lattice = False
        else:
            self._quantum = common

    @property
    def quantization(self) -> float:
        """Quantization noise q / sqrt(12) on a lattice of step q (else 0), rad.

        The fourth differences do not see it where the motor rests or crawls behind an
        encoder: the counts stand still, most differences are exactly 0, and their median
        is 0. A positions' error of up to q/2 is there all the same, and the deviations
        predicted from a noise of 0 made a window of creeping counts, 2.8 % off in A,
        look exact enough to replace a right identification (2000 counts per revolution).
        """
        if self._lattice and math.isfinite(self._quantum):
            return self._quantum / math.sqrt(12.0)
        return 0.0

    def push(self, diff4: float) -> None:
        self._values.append(abs(diff4))
        self._since += 1
        # Every sample while there are few values, then every ``every`` samples.
        due = self._since >= self._every or len(self._values) < 4 * self._every
        if len(self._values) >= self._minimum and due:
            self._since = 0
            self.std = float(np.median(np.fromiter(self._values, float))) / (
                _MAD_SCALE * _DIFF4_GAIN)


class AlgebraicEstimator:
    """On-line algebraic estimation of A, B, mu, velocity and acceleration.

    Parameters
    ----------
    settings : EstimatorSettings, optional
        All settings; keyword arguments override its fields (or build it from the defaults).

    Notes
    -----
    Per sample, in this order (``docs/derivation.md`` has the mathematics):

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

    Departures from the paper: rows without point evaluations of theta (the paper's first row
    has t^3 theta(t)), a generalized least-squares solution of four rows instead of a 2x2
    solve, an exact treatment of the held voltage in the quadrature, sliding windows for the
    states, windows that never straddle a reversal, and a readiness rule instead of a fixed
    switching time t1.

    """

    def __init__(self, settings: Optional[EstimatorSettings] = None, **overrides: Any) -> None:
        if settings is None:
            settings = EstimatorSettings(**overrides)
        elif overrides:
            settings = replace(settings, **overrides)
        self._settings = settings
        h = settings.sample_time
        self._h = h
        self._state_n = max(2, int(round(settings.state_window / h)))
        self._initial_n = max(2, int(round(settings.initial_state_window / h)))
        self._observer = StateObserver(h, max(self._state_n, self._initial_n))
        self._numerical = NumericalDifferentiator(h)
        self._identifier = ParameterIdentifier(h)
        self._consistency_n = settings.consistency_window
        self._change_n = max(1, int(round(settings.change_confirm_time / h)))
        self.counters: Dict[str, int] = {}
        self.last_rejection = ''
        # Identification state (set by reset()).
        self._window_info: Optional[WindowInformation] = None
        self._window_solution: Optional[IdentifierSolution] = None
        # rad/s: disagreement of the window filters with the positions near standstill.
        self._model_doubt = 0.0
        # Factor of the position noise in the predicted deviations (misfit_policy 'scale').
        self._std_scale = 1.0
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
        for key in ('samples', 'rejected_non_finite', 'rejected_duplicate',
                    'rejected_out_of_order', 'time_reversals', 'gaps', 'identifications',
                    'parameter_changes', 'windows', 'model_violations', 'bridged'):
            self.counters[key] = 0

    def reset(self) -> None:
        """Restart identification from scratch (A0, B0 again); the counters are kept."""
        s = self._settings
        self._model: Tuple[float, float] = (s.A0, s.B0)
        self._observer.set_model(s.A0, s.B0)
        self._identified = False
        self._published: Optional[_Published] = None
        self._last: Optional[Estimate] = None
        self._window_sign = 0
        self._window_info = None
        self._window_ok = False
        self._solution: Optional[IdentifierSolution] = None
        self._clear_archive()
        self._restart_windows()
        # The output-error stage follows the record from this sample, the motor at rest.
        self._stage: Optional[OutputErrorStage] = (
            OutputErrorStage(self._h) if s.output_error else None)

    def _restart_windows(self) -> None:
        """Forget the samples (after a reset, a gap or a time reversal), not the results."""
        # The output-error stage needs the whole record from rest: a gap ends it.
        self._stage = None
        self._last_t: Optional[float] = None
        self._observer.reset()
        self._numerical.reset()
        self._noise = _NoiseMonitor()
        self._last_measured: Optional[float] = None
        # Recent samples for the delayed identifier: (theta, voltage, omega2), oldest first.
        size = 2 * self._settings.sign_window + 1
        self._recent: Deque[Tuple[float, float, float, bool]] = deque(maxlen=size)
        self._omega1 = 0.0
        self._omega2 = 0.0
        self._since_origin = 0
        # Intervals since the first sample of the current motion in one direction, as the
        # delayed identifier classified it (None: at rest, or not known yet), and the
        # direction of the last classified sample.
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

    def _close_window(self, archive: bool = False) -> None:
        """End the current identification window; keep its information if ``archive``."""
        if archive and self._window_info is not None and self._window_ok:
            info = self._window_info
            k = _direction_index(self._window_sign)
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
        self._window_solution = None
        self._change_count = 0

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
        self._std_scale = 1.0
        self._history: Deque[Tuple[float, float]] = deque(maxlen=self._consistency_n)
        self._solution = None
        # The stall of the identification (see _check_stall): the best of max(relative
        # deviation of A, of B), and when it last fell by 5 %.
        self._stall_best = math.inf
        self._stall_since = math.nan

    # -- the sample ---------------------------------------------------------------------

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
        A sample whose position alone is missing (non-finite) but whose time is the next
        sample time and whose voltage is known is bridged: its position is predicted from
        the current state estimates, the state estimates go on, and the identifier closes
        its window before that sample (nothing predicted is identified from). Dropping it
        instead would leave a gap and restart the windows, and the velocity would be unknown
        for a whole window.

        """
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
        return estimate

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
        self._identify_delayed()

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
        return max(std, self._noise.quantization, self._settings.noise_floor)

    # -- identification -----------------------------------------------------------------

    def _slope(self, lo: int, hi: int) -> Tuple[float, float]:
        """Least-squares slope (rad/s) of the recent samples lo..hi and its noise gain (1/s)."""
        return _least_squares_slope([self._recent[i][0] for i in range(lo, hi + 1)], self._h)

    def _centered_slope(self, center: int) -> Tuple[float, float]:
        """Least-squares slope (rad/s) of the samples around ``center`` and its noise gain."""
        d = self._settings.sign_window
        return self._slope(max(0, center - d), min(len(self._recent) - 1, center + d))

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
        threshold = max(s.speed_threshold, 5.0 * noise * gain) if math.isfinite(noise) \
            else math.inf
        direction = 0
        if slope > threshold:
            direction = 1
        elif slope < -threshold:
            direction = -1
        if direction != 0 and s.misfit_policy == 'scale':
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
        if direction != self._center_direction:
            self._segment_age = None
        self._center_direction = direction
        if (direction != 0 and self._segment_age is None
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
        scale = s.misfit_policy == 'scale'
        if (not scale and misfit > MODEL_VIOLATION
                and info.duration >= s.min_identification_time):
            # The window holds something the model does not (a reversal the slope missed, a
            # change of the motor): everything it would say from now on is biased, and so
            # is its information. Drop it.
            self.counters['model_violations'] += 1
            self._close_window(archive=False)
            return
        self._window_info = info
        self._window_ok = scale or misfit <= CHI2_READY
        self._window_solution = info.solve()
        combined = solve_normal(self._archive_normal + info.normal,
                                self._archive_moment + info.moment, info.chi2, info.dof,
                                self._archive_duration + info.duration, info.gamma_terms)
        if combined is None or not (math.isfinite(combined.A) and math.isfinite(combined.B)):
            return
        self._solution = combined
        self._history.append((combined.A, combined.B))
        if scale:
            # The pooled misfit per degree of freedom estimates the error variance of the
            # rows (model error and noise together), in units of the noise variance.
            dof = self._archive_dof + info.dof
            pooled = (self._archive_chi2 + info.chi2) / (dof * misfit_noise ** 2) \
                if dof > 0 else 1.0
            self._std_scale = math.sqrt(max(pooled, 1.0))
            own_noise = noise * math.sqrt(max(misfit, 1.0))
            self._judge(combined, 0.0, noise * self._std_scale, own_noise)
        else:
            self._judge(combined, misfit, noise, noise)

    def _pooled_gamma(self) -> Tuple[FloatArray, FloatArray]:
        """Friction terms and weights per direction, closed windows and the current one."""
        moments = self._archive_gamma.copy()
        weights = self._archive_gamma_weight.copy()
        if self._window_info is not None and self._window_sign != 0 and self._window_ok:
            k = _direction_index(self._window_sign)
            extra, weight = gamma_moments(self._window_info.gamma_terms, self._current_viscous())
            moments[k] += extra
            weights[k] += weight
        return moments, weights

    def _friction(self, sol: IdentifierSolution) -> Tuple[float, float]:
        """(mu, c): inverse-variance means of each window's friction (eq. 41 averaged).

        Each window of one direction s gives Gamma = mu s + c. Without an offset, mu is the
        weighted mean of s Gamma over all windows; with one, mu and c are half the difference
        and half the sum of the two directions' means, once both are seen (c = 0 before).
        """
        moments, weights = self._pooled_gamma()
        means = [gamma_from_moments(moments[k], weights[k], sol.A, sol.B)
                 if weights[k] > 0.0 else math.nan for k in (0, 1)]
        forward, backward = means
        both = weights[0] > 0.0 and weights[1] > 0.0
        if both and self._settings.friction_offset:
            mu, offset = 0.5 * (forward - backward), 0.5 * (forward + backward)
        elif both:
            mu = (weights[0] * forward - weights[1] * backward) / (weights[0] + weights[1])
            offset = 0.0
        elif weights[0] > 0.0:
            mu, offset = forward, 0.0
        elif weights[1] > 0.0:
            mu, offset = -backward, 0.0
        else:
            return 0.0, 0.0
        if not (math.isfinite(mu) and math.isfinite(offset)):
            return 0.0, 0.0
        return max(mu, 0.0), offset

    def direction_estimates(self) -> Optional[DirectionEstimates]:
        """Return A with one B and one Coulomb level per direction, from the windows so far.

        None until both directions have been identified from (see :class:`DirectionEstimates`).
        A real drive's friction is often asymmetric; the symmetric model's B and mu are then
        compromises between the two directions, and this says by how much they differ.
        """
        normal = self._archive_sign_normal.copy()
        moment = self._archive_sign_moment.copy()
        info = self._window_info
        if info is not None and self._window_sign != 0 and self._window_ok:
            k = _direction_index(self._window_sign)
            normal[k] += info.normal
            moment[k] += info.moment
        moments, weights = self._pooled_gamma()
        if not (weights[0] > 0.0 and weights[1] > 0.0):
            return None
        # Unknowns (A, B_pos, B_neg): each direction's rows see A and its own B.
        joint = np.zeros((3, 3))
        rhs = np.zeros(3)
        for k in (0, 1):
            index = [0, 1 + k]
            joint[np.ix_(index, index)] += normal[k]
            rhs[index] += moment[k]
        try:
            a_val, b_pos, b_neg = (float(x) for x in np.linalg.solve(joint, rhs))
        except np.linalg.LinAlgError:
            return None
        mu_pos = gamma_from_moments(moments[0], weights[0], a_val, b_pos)
        mu_neg = -gamma_from_moments(moments[1], weights[1], a_val, b_neg)
        values = (a_val, b_pos, b_neg, mu_pos, mu_neg)
        if not all(math.isfinite(v) for v in values):
            return None
        return DirectionEstimates(*values)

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
        detect = s.misfit_policy == 'reject'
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
        if not confident:
            return
        candidate = self._candidate(sol, (a_std, b_std, rel_a, rel_b))
        if pub is None:
            self._publish(candidate)
        elif not detect:
            # misfit_policy 'scale': the deviation follows the pooled model error rather than
            # the amount of data; the longer pooled identification is the better one.
            if candidate.duration > pub.duration:
                self._refine(candidate)
        elif candidate.var < pub.var and not self._differs(pub, sol.A, sol.B, a_std, b_std):
            self._refine(candidate)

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
        deviations = self._relative_std(sol, noise * self._std_scale)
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
                   stalled: bool = False) -> _Published:
        """Return the identification ``sol`` as it would be reported.

        ``deviations`` are those of :meth:`_relative_std`: A's and B's, and relative.
        """
        a_std, b_std, rel_a, rel_b = deviations
        mu, offset = self._friction(sol)
        return _Published(A=sol.A, B=sol.B, mu=mu, c=offset, var=rel_a ** 2 + rel_b ** 2,
                          A_std=a_std, B_std=b_std, duration=sol.duration, stalled=stalled)

    def _output_error(self, noise: float) -> None:
        """Start, advance and judge the output-error stage (``output_error`` setting).

        The stage's predicted deviations are scaled by the root of its mean squared
        normalized innovation where that exceeds 1: the residuals' own estimate of the noise
        when it is larger than the noise monitor's (or the model holds less well than the
        noise says). Noise-free, the noise is floored at ``MISFIT_FLOOR``, the rounding the
        exact model still leaves.
        """
        s = self._settings
        stage = self._stage
        assert stage is not None
        stage_noise = max(noise, MISFIT_FLOOR)
        if not stage.started:
            sol = self._solution
            if sol is None or sol.A * s.A0 <= 0.0:
                return
            _, _, rel_a, rel_b = self._relative_std(sol, noise * self._std_scale)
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
        inflation = math.sqrt(max(state.innovation_chi2, 1.0))
        a_std, b_std = inflation * state.A_std, inflation * state.B_std
        rel_a = a_std / abs(state.A)
        rel_b = b_std / max(abs(state.B), s.viscous_scale)
        ready = s.output_error_ready_rel_std
        if not (rel_a <= ready and rel_b <= ready and math.isfinite(state.B)):
            return
        candidate = _Published(A=state.A, B=state.B, mu=state.mu, c=0.0,
                               var=rel_a ** 2 + rel_b ** 2, A_std=a_std, B_std=b_std,
                               duration=state.t)
        pub = self._published
        if pub is None:
            self._publish(candidate)
        elif candidate.var < pub.var:
            self._refine(candidate)

    def _consistent(self, sol: IdentifierSolution) -> bool:
        s = self._settings
        if len(self._history) < self._consistency_n:
            return False
        values = np.array(self._history)
        spread = values.max(axis=0) - values.min(axis=0)
        return bool(spread[0] <= s.consistency_tol * abs(sol.A)
                    and spread[1] <= s.consistency_tol * max(abs(sol.B), s.viscous_scale))

    def _differs(self, pub: _Published, a_val: float, b_val: float, a_std: float,
                 b_std: float) -> bool:
        s = self._settings
        for old_v, new_v, old_sd, new_sd, scale in (
                (pub.A, a_val, pub.A_std, a_std, abs(pub.A)),
                (pub.B, b_val, pub.B_std, b_std, max(abs(pub.B), s.viscous_scale))):
            diff = abs(new_v - old_v)
            if diff > s.change_tolerance * scale and diff > 5.0 * math.hypot(old_sd, new_sd):
                return True
        return False

    def _publish(self, candidate: _Published) -> None:
        self._identified = True
        self.counters['identifications'] += 1
        self._refine(candidate)

    def _refine(self, candidate: _Published) -> None:
        """Report a better identification of the same motor: the estimate and every model.

        The model of the state estimates near rest (a start, a creep, a stop, the standstill
        margin) is this one too: it had stayed at the first identification while the
        reported one was refined, and on the paper's noisy loop its A was then 0.4 % off
        (seed 1, against 0.13 % reported), enough to misjudge the drive beyond the friction.
        """
        self._published = candidate
        self._model = (candidate.A, candidate.B)
        self._observer.set_model(candidate.A, candidate.B)

    # -- the estimate -------------------------------------------------------------------

    def _estimate(self, t: float, voltage: float) -> Estimate:
        sol = self._solution
        noise = self.noise_std()
        if self._published is None and sol is not None:
            self._check_stall(t, sol, noise)
        if self._stage is not None and math.isfinite(noise):
            self._output_error(noise)
        pub = self._published
        if pub is not None:
            a_val, b_val, mu, offset = pub.A, pub.B, pub.mu, pub.c
            a_std, b_std, duration = pub.A_std, pub.B_std, pub.duration
            status = 'ready (information stalled)' if pub.stalled else 'ready'
        elif sol is not None:
            a_val, b_val = sol.A, sol.B
            mu, offset = self._friction(sol)
            finite_noise = math.isfinite(noise)
            scaled = noise * self._std_scale
            a_std = scaled * math.sqrt(max(sol.cov_unit[0, 0], 0.0)) if finite_noise \
                else math.nan
            b_std = scaled * math.sqrt(max(sol.cov_unit[1, 1], 0.0)) if finite_noise \
                else math.nan
            duration = sol.duration
            status = 'identifying'
        else:
            a_val, b_val = self._model
            mu, offset = 0.0, 0.0
            a_std = b_std = math.nan
            duration = 0.0
            status = 'identifying' if self._window_sign else 'waiting for motion'
        velocity, acceleration, gain = self._states(
            voltage, (mu, offset) if pub is not None else None, noise)
        position, position_gain = self._position()
        velocity_std = noise * gain if math.isfinite(noise * gain) else UNKNOWN_STD
        position_std = noise * position_gain if math.isfinite(noise) else UNKNOWN_STD
        velocity_std = max(velocity_std, self._model_doubt)
        a_std = a_std if math.isfinite(a_std) else UNKNOWN_STD
        b_std = b_std if math.isfinite(b_std) else UNKNOWN_STD
        values = (a_val, b_val, mu, offset, velocity, acceleration, position)
        if not all(math.isfinite(v) for v in values):
            # Never report a non-finite number: fall back to the model and zero states.
            a_val, b_val = self._model
            mu, offset, velocity, acceleration = 0.0, 0.0, 0.0, 0.0
            position, position_std = self._recent[-1][0], UNKNOWN_STD
            status = 'numerical failure'
        return Estimate(t=t, A=a_val, B=b_val, mu=mu, velocity=velocity,
                        acceleration=acceleration, ready=pub is not None, A_std=a_std,
                        B_std=b_std, noise_std=noise if math.isfinite(noise) else 0.0,
                        identification_time=duration, status=status,
                        velocity_std=velocity_std, c=offset, position=position,
                        position_std=position_std)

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
        states = self._observer.estimate(limit)
        if states is None:
            return 0.0, 0.0, math.inf
        velocity, acceleration, _ = states
        gain = self._observer.noise_gain(limit)
        self._model_doubt = 0.0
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
                        abs(last.velocity) > 4.0 * last.velocity_std):
                    # Right after a motion the filters saw clearly (four deviations) this may
                    # be a slow coast that passed the slope test: no rest to start a motion
                    # from rest with (it would say 0 while the motor coasts on). A real stop
                    # is at rest on the next decision as well, and starts there.
                    return 0.0, 0.0, 0.0
                if self._launch is not None and self._creep_known(voltage, friction):
                    # A rest that goes on: the model from rest carries it where it knows the
                    # drive beyond the friction (see _creep_known), 0 while that drive is
                    # negative, a creep where the compensated command at rest holds it just
                    # above mu, too slow for the slope yet. Restarting from 0 at every such
                    # sample instead put the model a few samples behind the creep, the trend
                    # test then handed the states to the window filters straddling the start
                    # (0.9 rad/s off), and the loop stick-slipped millimetres off its target.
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
                # mu sign(theta'): they were off by up to 5 rad/s there (mu = 287, the
                # motor creeping across a count of the encoder at rest). Until their window
                # is wholly in the motion, the model-free slope of the recent samples, where
                # its noise is below mu h, the velocity one sample of that friction makes
                # (behind an encoder, or with a lot of friction). With 1e-3 rad of noise on
                # the paper's motor it is not (0.095 against 0.035 rad/s), and there the
                # slope's noise cost more than the filters' error (the noisy loop's
                # velocity after the switch 0.028 rad/s median against 0.027, ten seeds).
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
                self._model_doubt = envelope.half_width / ENVELOPE_DEVIATIONS
                mu, offset = friction
                return envelope.nominal, acceleration_at(
                    envelope.nominal, self._model[0] * voltage - offset, mu,
                    self._model[1]), 0.0
            self._envelope = VelocityEnvelope(
                velocity, ENVELOPE_DEVIATIONS * max(noise * gain, self._model_doubt))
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
        straddling the start, they were off by 0.15-0.35 rad/s on a crawl from rest under
        1e-3 rad noise. Its deviation is reported from the identification's relative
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
        trend, gain = _least_squares_slope(values, self._h)
        allowed = 4.0 * max(noise, MISFIT_FLOOR) * gain + envelope.half_width
        return abs(trend) <= max(self._settings.speed_threshold, allowed)

    def _follow_envelope(self, voltage: float,
                         friction: Tuple[float, float]) -> Optional[VelocityEnvelope]:
        """Carry the velocities the model allows through the interval that ends now.

        From the last estimate of the window filters, within ``ENVELOPE_DEVIATIONS`` of its
        deviation, under the held voltage with the drive's deviation
        (:meth:`_drive_deviation`): by the hybrid model (``hybrid.VelocityEnvelope``) the
        motor is at rest now when both ends of that interval are, and it may have stopped
        when the interval has held 0. None when the filters are not in charge (the rest and
        the motion from rest are the model's already).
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

        From rest the motor moves by the drive beyond the friction, n = |A V - c| - mu, if it
        is positive. The creep is known where n is more than ``CREEP_DEVIATIONS`` of its
        deviation (:meth:`_drive_deviation`). Mostly not on the paper's noisy loop at rest,
        where n is a few hundredths of mu: where it is not known the velocity stays 0 until
        the slope, a start from rest or the filters show the motion. (With the model carrying
        every creep there, and a model that had stayed at the first identification, the
        model's creep was two to five times the motor's and its damping held the loop
        0.3-0.8 mrad short, against 0.05-0.26 with 0.) Where the motor is stuck (n < 0) the
        rest goes on as it is. On exact data, and behind a fine encoder, the creep is known.
        """
        mu, offset = friction
        drive = abs(self._model[0] * voltage - offset)
        deviation = self._drive_deviation(drive, mu)
        return deviation is not None and drive - mu > CREEP_DEVIATIONS * deviation

    def _rest_agrees(self, noise: float) -> bool:
        """Whether the samples since the rest agree with the model's motion from rest.

        Each measured sample j since the rest began, less the model's displacement D_j,
        should be the same rest position. A motor that was not at rest (a slow coast passes
        the standstill slope test: up to four slope deviations, 0.4 rad/s at 1e-3 rad) shows
        a trend in those values: their least-squares slope, against four of its deviations,
        ends the motion from rest and hands the states back to the window filters. On exact
        data a right model leaves no trend beyond the drift its identification allows
        (three of the deviations of the model's velocity, reported as ``velocity_std``) and
        the rounding of the displacement (``MISFIT_FLOOR``).
        """
        theta, _, _, measured = self._recent[-1]
        values = list(self._rest)
        if measured:
            values.append(theta - self._displacement)
        if len(values) < 3:
            return True
        trend, gain = _least_squares_slope(values, self._h)
        allowed = (4.0 * max(noise, MISFIT_FLOOR) * gain
                   + ENVELOPE_DEVIATIONS * self._model_doubt)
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
        stuck = abs(slope) <= max(floor, 4.0 * noise * gain)
        if stuck and self._launch is None and 4.0 * noise * gain > floor:
            # A new rest (not one that goes on), where the noise decides, must also hold over
            # all the recent samples, 2 sign_window + 1: the short slope passes a coast of up
            # to four of its deviations (0.4 rad/s at 1e-3 rad, 11 samples), the long one of
            # 0.14 rad/s. On exact data the short one is exact to speed_threshold, and the
            # long one would only delay the stop by the samples of motion it still holds.
            long_slope, long_gain = self._slope(0, newest)
            stuck = abs(long_slope) <= max(floor, 4.0 * noise * long_gain)
        return stuck, slope


def _common_step(first: float, second: float) -> float:
    """Greatest common step of two positive steps, to rounding (Euclid's algorithm).

    Two changes of an encoder's position are whole numbers of counts, to the rounding of the
    positions (1e-12 of a count of 6e-5 rad at a few rad; 1e-8 allows positions up to a few
    thousand). 0 where the common step would be below 1e-3 of the smaller one: no lattice.
    Exact, continuous data at a nearly constant speed pass while successive changes agree to
    1e-8, where nothing is identified anyway (a constant voltage leaves A unknown).
    """
    small = min(first, second)
    tolerance = 1e-8 * small
    a, b = max(first, second), small
    while b >= 1e-3 * small:
        r = math.fmod(a, b)
        if r <= tolerance or b - r <= tolerance:
            return b
        a, b = b, r
    return 0.0


def _least_squares_slope(values: Sequence[float], h: float) -> Tuple[float, float]:
    """Least-squares slope of equally spaced ``values`` (per s) and its noise gain (1/s)."""
    theta = np.asarray(values, dtype=float)
    dev = np.arange(theta.size, dtype=float)
    dev -= dev.mean()
    denom = float(dev @ dev)
    if denom <= 0.0:
        return 0.0, math.inf
    return float(dev @ (theta - theta.mean())) / (denom * h), 1.0 / (h * math.sqrt(denom))


def _direction_index(sign: int) -> int:
    """Index of a direction of motion in the per-direction archives: 0 forward, 1 backward."""
    return 0 if sign > 0 else 1
