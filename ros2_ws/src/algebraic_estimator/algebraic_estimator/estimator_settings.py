"""Settings of the algebraic estimator's core: one frozen dataclass, validated on construction.

Pure Python; every field is a read-only ROS parameter of the node (``settings.py`` declares them).
"""

from dataclasses import dataclass, fields
import math

from dc_motor_common.parameters import parameter

STATE_METHODS = ('algebraic', 'numerical')
INITIAL_STATE_MODELS = ('model-free', 'A0B0')
MISFIT_POLICIES = ('auto', 'reject', 'scale')


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings of :class:`AlgebraicEstimator`; every field is a ROS parameter of the node.

    Attributes
    ----------
    sample_time : float
        Sampling period h of the position and voltage samples, s; 0 (the default): taken from
        the samples' stamps (``StampedEstimator``; :class:`AlgebraicEstimator` needs it set).
        Samples are expected every h; a gap of more than 1.5 h restarts the windows (the
        voltage over it is unknown).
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
        must both be below this (dimensionless). 0.0035 puts 2 % at 5.7 standard
        deviations.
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
        larger (3.5 % at three deviations for B = 3). For identification alone, set it low.
    stall_time : float
        Readiness when the data stop bringing information: if the predicted relative
        deviations of A and B have not fallen by 5 % for this long, s (0: never), the
        identification is ready once both are within ``stall_rel_std``. Before the switch the
        controller does not compensate the Coulomb friction, and a motor with a lot of it
        stops short of the reference once the move ends: nothing more is learnt there.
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
        'reject': an event the model does not hold, a reversal the slope missed or a changed
        motor; such a window is not used (beyond 9 times the noise variance) or restarted
        (beyond 100 times). 'scale': model error (a real motor, whose unmodelled dynamics
        exceed the encoder noise by orders of magnitude); every window is used, each with its
        own misfit as its error variance, and the windows are pooled with the empirical
        covariance of their estimates (``docs/derivation.md``, section 9); a changed motor is
        not detected (restart identification instead). 'auto' (the default): 'reject' until
        two windows in a row within one motion (no reversal or stop between them, and a
        drive that kept the motor moving over each: a voltage of one sign, and once
        identified a drive beyond the friction; otherwise the motor may have stopped or
        reversed unseen inside the window) are restarted as model violations with no window
        that fits between them (one event explains one violation: the restarted window
        begins after it), then 'scale' until the identification restarts, with the status
        saying 'model mismatch'.
    output_error : bool
        Follow the algebraic start with the output-error stage (``output_error.py``):
        Gauss-Newton passes that fit (theta(0), A, B, mu) to the whole record from the first
        sample, through reversals and stops, on the exact sampled model with stiction
        (``docs/derivation.md``, section 10). It assumes the motor at rest at the first sample
        (and after a reset), and is dropped after a gap or a detected change of the motor.
        Its own deviations decide readiness (``output_error_ready_rel_std``) while the
        spread of the record's blocks agrees with them (a model error the fit absorbs pulls
        the blocks apart, and the stage then decides nothing), and its estimate is reported
        whenever its predicted variance is below the reported one's and it does not differ
        from it (``change_tolerance``). On by default. Not used with
        ``friction_offset`` (its model has no offset) nor with ``misfit_policy`` 'scale' (a
        model error is not white noise); dropped when 'auto' finds a model mismatch.
    output_error_ready_rel_std : float
        Readiness from the output-error stage: its predicted deviations of A and B, relative
        to |A| and to max(|B|, 1/t) (t the length of the record, s), must both be within this
        (dimensionless). 0.005 puts 1 % at two deviations, the calibration's criterion of the
        benchmark (``scripts/switch_bench.py``). B shows in a record of length t through
        exp(-B t): for B t < 1 what the record determines is B t, so B's deviation is taken
        relative to 1/t there.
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
        0.0, 'Sampling period of the position and voltage samples, 0: from their stamps (a set '
        'value that the stamps contradict is an ERROR on /diagnostics); a gap of more than 1.5 '
        'periods restarts the windows', 's', lower=0.0, upper=math.inf,
        constraints='>= 0, 0: from the stamps')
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
        'auto', "Windows whose rows disagree beyond the noise: 'reject' (an event: not used), "
        "'scale' (model error: used, pooled with the empirical covariance of their "
        "estimates, no change detection) or 'auto' ('reject' until two in a row within one "
        "motion violate the model, then 'scale', status 'model mismatch')",
        constraints="one of 'auto', 'reject', 'scale'")
    output_error: bool = parameter(
        True, 'Follow the algebraic start with the output-error stage, a Gauss-Newton fit of '
        '(theta(0), A, B, mu) to the whole record; the motor at rest at the first sample; '
        "not used with friction_offset or misfit_policy 'scale'",
        constraints='true or false')
    output_error_ready_rel_std: float = parameter(
        0.005, 'Readiness from the output-error stage: its deviations of A and B relative to '
        '|A| and max(|B|, 1/t), t the record length, must both be within this',
        'dimensionless', lower=0.0, upper=math.inf, constraints='> 0')
    output_error_prior_rel_std: float = parameter(
        0.3, 'The output-error stage starts from the algebraic estimates with prior relative '
        'deviations of this, once A is within a third of it and B within it', 'dimensionless',
        lower=0.0, upper=math.inf, constraints='> 0')

    @property
    def uses_output_error(self) -> bool:
        """Whether the output-error stage runs: ``output_error`` where its model applies."""
        return self.output_error and not self.friction_offset and self.misfit_policy != 'scale'

    def __post_init__(self) -> None:
        """Validate every field; raise ValueError naming the first bad one."""
        for field in fields(self):
            value = getattr(self, field.name)
            if field.type in (float, 'float'):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f'{field.name} must be a number, got {value!r}')
                if not math.isfinite(value):
                    raise ValueError(f'{field.name} must be finite, got {value!r}')
        positive = ('state_window', 'initial_state_window', 'ready_rel_std',
                    'consistency_tol', 'max_window', 'change_tolerance', 'noise_floor',
                    'time_restart_threshold', 'viscous_scale', 'stall_rel_std',
                    'output_error_ready_rel_std', 'output_error_prior_rel_std')
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('sample_time', 'min_identification_time', 'change_confirm_time',
                     'speed_threshold',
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
