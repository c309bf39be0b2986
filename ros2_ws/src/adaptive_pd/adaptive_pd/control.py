r"""Adaptive pole-placement PD position control law with Coulomb friction compensation.

Pure Python (``math`` and the pure ``dc_motor_common.parameters``, whose field declarations
carry the unit, range and description of each ROS parameter), no ROS imports: the node adapts
it to rclpy, the tests and the benchmarks call it directly with synthetic time.

Model (paper eq. 4, scaled form):

.. math:: \ddot\theta + B \dot\theta + \mu\,\mathrm{sign}(\dot\theta) = A V,

with the amplifier voltage :math:`V` in V clamped to :math:`\pm` ``voltage_limit``,
:math:`A` in rad/(V s^2), :math:`B` in 1/s and :math:`\mu` in rad/s^2. The paper's motor has
A = 61.13, B = 15.15, mu = 34.74.
"""

from dataclasses import dataclass, fields, replace
import math
from typing import Callable, Optional, Protocol

from dc_motor_common.parameters import parameter

from .breakaway import BreakawayCompensation
from .reference import BezierReference
from .safety import Fault, SafetyMonitor, SafetySettings

__all__ = [
    'AdaptivePD',
    'AdaptivePDParameters',
    'ControllerState',
    'EstimateLike',
    'ReferenceLike',
    'compensation_sign',
    'pole_placement_gains',
]

#: A predicted velocity deviation this large or larger means "unknown", rad/s (the estimator
#: reports 1e9 then): the velocity gain is 0, and kp is not lowered with it.
UNKNOWN_VELOCITY_STD = 1e6
#: Position noise deviations (of one sample) within which a stuck motor is at the target and
#: not pushed (adaptive_pd.breakaway). Above half a count of a quantizing encoder, whose
#: deviation is a count over sqrt(12) (1.73 deviations), so that a motor whose count reads
#: the target rests; below the three deviations of target 1's rest check.
BREAKAWAY_DEVIATIONS = 2.0
#: Values of ``position_source``.
POSITION_SOURCES = ('estimate', 'measured')
#: Values of ``sign_policy``.
SIGN_POLICIES = ('stop', 'adapt')

ReferenceLike = Callable[[float], tuple[float, float]]
"""A position reference: ``t`` in s -> ``(theta*, theta*')`` in rad and rad/s."""


class EstimateLike(Protocol):
    """What :meth:`AdaptivePD.update` reads from the estimator's latest output.

    Any object with these attributes fits (a frozen dataclass, a message wrapper, ...).
    Only ``acceleration`` is not used by the law; it is part of the estimator's output. The
    law also reads, when the object has them, ``noise_std`` and ``velocity_std`` (the bands,
    the noise budget), ``position`` and ``position_std`` (``position_source``) and ``c``
    (the friction offset).
    """

    @property
    def A(self) -> float:
        """Estimated input gain A, rad/(V s^2)."""
        ...

    @property
    def B(self) -> float:
        """Estimated viscous coefficient B, 1/s."""
        ...

    @property
    def mu(self) -> float:
        """Estimated scaled Coulomb friction mu, rad/s^2."""
        ...

    @property
    def velocity(self) -> float:
        """Estimated velocity theta', rad/s."""
        ...

    @property
    def acceleration(self) -> float:
        """Estimated acceleration theta'', rad/s^2 (not used by the law)."""
        ...

    @property
    def ready(self) -> bool:
        """True once the estimator declares A, B and mu identified."""
        ...


def pole_placement_gains(a: float, A: float, B: float) -> tuple[float, float]:
    r"""PD gains that place both closed-loop poles of the linear model at -a.

    Parameters
    ----------
    a : float
        Closed-loop double pole at -a, 1/s; must be > 0 and > B/2.
    A : float
        Input gain of the model, rad/(V s^2); must be > 0.
    B : float
        Viscous coefficient of the model, 1/s; any finite value.

    Returns
    -------
    tuple of float
        ``(kp, kv)``: proportional gain in V/rad and derivative gain in V s/rad, both > 0.

    Raises
    ------
    ValueError
        If an argument is non-finite, ``a <= 0``, ``A <= 0``, ``kv <= 0`` (``a <= B/2``), or
        the gains over- or underflow.

    Notes
    -----
    With :math:`V = k_p e + k_v \dot e` and :math:`G(s) = A / (s (s + B))` the closed-loop
    characteristic polynomial is :math:`s^2 + (k_v A + B) s + k_p A` (paper eq. 43). Equating
    it with :math:`(s + a)^2 = s^2 + 2 a s + a^2` (eq. 44) gives :math:`k_p = a^2/A` and
    :math:`k_v = (2a - B)/A` (eqs. 45, 46). A derivative gain :math:`k_v \le 0` would be a
    valid pole placement on paper but means the controller has to inject energy (negative
    damping) to slow the model's own damping down to 2a; it amplifies velocity noise with the
    wrong sign, so it is refused: choose ``a > B/2``.
    """
    for name, value in (('a', a), ('A', A), ('B', B)):
        if not math.isfinite(value):
            raise ValueError(f'{name} = {value!r} must be finite')
    if not a > 0.0:
        raise ValueError(f'a = {a!r} 1/s must be > 0 (closed-loop double pole at -a)')
    if not A > 0.0:
        raise ValueError(
            f'A = {A!r} rad/(V s^2) must be > 0 (a positive voltage accelerates the motor '
            'forward)')
    kp = a * a / A
    kv = (2.0 * a - B) / A
    if not (math.isfinite(kp) and math.isfinite(kv)):
        raise ValueError(
            f'gains overflow: kp = a^2/A = {kp!r} V/rad, kv = (2a - B)/A = {kv!r} V s/rad '
            f'for a = {a!r} 1/s, A = {A!r} rad/(V s^2), B = {B!r} 1/s')
    if not kv > 0.0:
        raise ValueError(
            f'kv <= 0 because a <= B/2: a = {a:g} 1/s, B = {B:g} 1/s, '
            f'kv = (2a - B)/A = {kv:g} V s/rad; the double pole at -a needs '
            f'a > B/2 = {B / 2.0:g} 1/s')
    if not kp > 0.0:
        raise ValueError(f'kp = a^2/A = {kp!r} V/rad underflows for a = {a!r}, A = {A!r}')
    return kp, kv


def _smooth_sign(value: float, band: float) -> float:
    """clip(value/band, -1, 1); the plain sign (0 at 0) when band == 0."""
    if band == 0.0:
        return 0.0 if value == 0.0 else math.copysign(1.0, value)
    return min(max(value / band, -1.0), 1.0)


def compensation_sign(
    velocity: float, pd_voltage: float, velocity_band: float, command_band: float
) -> float:
    r"""Direction of the Coulomb compensation, a continuous stand-in for sign in [-1, 1].

    Parameters
    ----------
    velocity : float
        Velocity estimate, rad/s.
    pd_voltage : float
        PD part of the command, V (its sign is the direction the controller pushes).
    velocity_band : float
        Velocity below which the motor counts as at standstill, rad/s; >= 0 (0: plain sign).
    command_band : float
        PD command below which its sign counts as undecided, V; >= 0 (0: plain sign).

    Returns
    -------
    float
        :math:`\sigma = s_\omega + (1 - |s_\omega|)\, s_V` with
        :math:`s_\omega = \mathrm{clip}(\dot\theta / \omega_b, -1, 1)` and
        :math:`s_V = \mathrm{clip}(V_{pd} / V_b, -1, 1)`; :math:`|\sigma| \le 1`.

    Notes
    -----
    Moving (:math:`|\dot\theta| \ge \omega_b`) it is the sign of the velocity (paper
    eq. 47); at standstill (:math:`\dot\theta = 0`) it is the saturated sign of the PD
    command (eq. 48, the direction the motor will break away); in between it blends the two
    linearly. It is continuous and Lipschitz in both inputs
    (:math:`|\partial\sigma/\partial\dot\theta| \le 2/\omega_b`,
    :math:`|\partial\sigma/\partial V_{pd}| \le 1/V_b`), so noise smaller than the bands
    cannot flip the compensation between :math:`\pm\mu/A` from one sample to the next, and it
    is memoryless, so it carries no state across a gain switch.
    """
    s_velocity = _smooth_sign(velocity, velocity_band)
    return s_velocity + (1.0 - abs(s_velocity)) * _smooth_sign(pd_voltage, command_band)


def _check_finite(name: str, value: float, unit: str, low: Optional[float] = None,
                  strict: bool = True) -> None:
    """Raise ValueError unless value is finite (and > low, or >= low when not strict)."""
    if not math.isfinite(value):
        raise ValueError(f'{name} = {value!r} {unit} must be finite')
    if low is not None:
        ok = value > low if strict else value >= low
        if not ok:
            relation = '>' if strict else '>='
            raise ValueError(f'{name} = {value!r} {unit} must be {relation} {low:g} {unit}')


@dataclass(frozen=True)
class AdaptivePDParameters:
    r"""Parameters of :class:`AdaptivePD`.

    Parameters
    ----------
    a : float
        Closed-loop double pole at -a, 1/s; > 0 and > B0/2. Default 10 1/s (see Notes).
    A0 : float
        Initial (arbitrary) model input gain used before identification, rad/(V s^2); > 0.
        The paper uses 1.
    B0 : float
        Initial (arbitrary) model viscous coefficient, 1/s; finite. The paper uses 1.
    voltage_limit : float
        Amplifier range, V; the command is clamped to +-voltage_limit; > 0. Default 10 V.
    compensation : bool
        Add the Coulomb compensation once identified gains are active (switch s1 of the
        paper's Fig. 2). Default True.
    velocity_band : float
        Least velocity band of :func:`compensation_sign`, rad/s; >= 0. Default 1e-3 rad/s;
        widened to three deviations of the estimate's velocity noise (see Notes).
    command_band : float
        Least PD-command band of :func:`compensation_sign`, V; >= 0. Default 1e-5 V;
        widened to three deviations of the noise on the PD command (see Notes).
    velocity_noise_budget : float
        While the initial gains are active, the velocity gain is limited so that the noise of
        the velocity estimate puts at most this much noise on the command:
        ``kv = min(kv0, velocity_noise_budget / velocity_std)``, V; >= 0, 0 disables the
        limit (the paper's kv0 always). Default 0.5 V. See Notes.
    kp_budget_power : float
        When the budget lowers kv below kv0, kp is lowered with it:
        ``kp = kp0 (kv / kv0) ** kp_budget_power``; >= 0, 0 keeps kp0 (the paper's). Default
        0.5. See Notes.
    position_source : str
        Position in the error: ``'estimate'`` (default), the estimate's ``position`` when it
        has a finite one within six noise deviations of the measurement, else the
        measurement; ``'measured'``, the measurement always (the paper's). See Notes.
    refine_tolerance : float
        Once switched, a ready estimate whose A, B, mu and c are each within this relative
        distance of the latched ones replaces them (gains and compensation follow the
        estimator's refinements); one further away is ignored, as the paper's single latch
        ignores everything. >= 0, 0 latches once (the paper's). Default 0.05. See Notes.
    chatter_samples : int
        Before the switch, after this many commands in a row swinging from rail to rail
        (alternate signs, each at least half the limit) the initial gains are cut: kv0
        halved, kp0 by sqrt(2). >= 0, 0 never cuts (the paper's). Default 3. See Notes.
    sign_policy : str
        What a motor that turns opposite to the command (A < 0: the motor or the encoder
        wired the other way round) means: ``'stop'`` (default), a latched fault "the motor
        turns opposite to the command: A < 0" and 0 V; ``'adapt'``, the controller negates
        its gains (the initial ones at once, the identified ones are designed for \|A\|)
        and goes on. The sign is learnt from the first motion, or from a ready estimate
        whose A has the other sign. See Notes.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the allowed range.

    Notes
    -----
    Default ``a`` = 10 1/s: the paper does not state it. With the paper's motor the
    identified gains need ``a > B/2`` = 7.6 1/s; 10 1/s leaves room for B up to 20 1/s (32 %
    over the true value) and keeps the command well inside the rails while tracking the
    default reference (about 1.1 V peak with the true A, B). With A0 = B0 = 1 the initial
    gains are kp0 = 100 V/rad and kv0 = 19 V s/rad, so the 0.2 rad initial error saturates
    the amplifier until the switch; the estimator notes (section 6) measured the switch at
    0.024 s for a = 10 noise-free, while a = 20 kept the voltage on a rail (a constant
    voltage identifies nothing) until about 0.17 s.

    The velocity noise budget is a departure from the paper. With A0 = 1 the initial design
    believes the motor 61 times weaker than it is, so the real velocity loop runs at
    ``A kv0`` = 1160 rad/s, beyond what a 1 kHz loop can take from any estimate of the velocity
    from 1e-3 rad noisy positions: the noise of the best model-free estimate (0.2-0.6 rad/s)
    times kv0 = 19 V s/rad chattered the voltage between the rails and reversed the motor
    100 times in a second, which breaks the identification's constant-friction assumption
    (docs/background.md, section 6). Limiting kv to the budget over the estimate's own predicted
    deviation keeps the paper's kv0 where the velocity is known well (noise-free data) and
    damps the loop enough where it is not (kv = 0.5 / 0.5 = 1 V s/rad gives the true loop a
    damping of about 0.5), until the identified gains take over.

    A damping of 0.5 still overshoots: with kp0 alone the noisy loop (1e-3 rad) passed the
    0.2 rad offset, reversed and stuck for 50 ms before the reference moved on, and every
    reversal or stop closes an identification window (the rows assume one friction sign), so
    the information of the start was lost. Lowering kp with kv (``kp_budget_power`` 0.5:
    kp falls like the square root of the kv cut, which keeps the true loop's damping about
    constant, since it goes as A kv / sqrt(A kp)) makes the approach monotonic: the motor
    then follows the reference in one window from about 0.01 s, and on 30 noise seeds the
    switch came on every one (median 0.74 s, worst 0.78 s, with ``ready_rel_std`` 0.0035;
    0.66 s and 0.77 s since the estimator's windows open only inside a motion),
    where kp0 alone never switched within 1.2 s on 10 of 30. Where the velocity is known well
    (noise-free data) kv is not cut and neither is kp. While the velocity is not known at all
    (its deviation is infinite or the estimator's 'unknown' 1e9) kv is 0 and kp stays kp0, so
    that the first samples move the motor as the paper's loop does.

    Bands, for the paper's motor with a = 10 (kp = 1.64 V/rad, kv = 0.079 V s/rad,
    mu/A = 0.568 V). With stiction the motor at rest stays stuck while :math:`|A V| \le \mu`;
    inside the command band the compensation is only :math:`(\mu/A)\, V_{pd}/V_b`, so the
    motor stays stuck while :math:`|V_{pd}| \le V_b / (1 + A V_b/\mu)`: a steady-state error
    up to about :math:`V_b / k_p`. A narrower band lets the noise on the PD command flip the
    compensation between :math:`\pm\mu/A` every sample at rest. So the bands are the
    configured minima (``command_band`` = 1e-5 V, ``velocity_band`` = 1e-3 rad/s: a
    steady-state error of 6e-6 rad on exact data), widened to three standard deviations of
    the noise the estimate reports (``noise_std``, ``velocity_std``): with 1e-3 rad encoder
    noise, the measured position and the moving filters' velocity deviation at rest that is
    about 12 mV and 0.1 rad/s, a steady-state error of about 7 mrad.

    ``position_source`` 'estimate' is a departure from the paper, which feeds the measured
    position to the PD. At rest the estimator averages the position over the samples since
    the stop (``position_std`` = ``noise_std / sqrt(n)``) and reports its velocity as the
    model's exact 0 (``velocity_std`` 0), so the command band at rest shrinks to three
    deviations of ``kp`` times the averaged position, and the motor breaks away towards the
    target as soon as that mean says it is off. On the paper's noisy scenario (six seeds,
    pure cores) the steady-state error over the last 0.5 s is 0.05-0.3 mrad, below the 1 mrad
    noise, against 2.8-3.0 mrad with the measured position (6-7 mrad before the estimator
    reported its exact 0 velocity at rest). While the motor moves the
    estimate's position is the measurement itself, so the law is the paper's there.

    ``refine_tolerance`` is a departure too. With a PD and Coulomb compensation the motor at
    rest stays stuck while the under-compensated friction exceeds the PD command: a latched
    mu that is low by d mu leaves a dead zone of d mu / (A kp) = d mu / a^2 around the
    target (1 mrad per 0.3 % of the paper's mu with a = 10). The estimator only changes a
    ready estimate for a more precise, consistent one (a changed motor drops ``ready``
    first), so following those refinements is safe; the tolerance keeps a single wild
    estimate on the topic from retuning the loop. On the quantized scenario the switch
    latched mu 0.12 % low and the motor stopped 0.32 mrad (five counts) short; following
    the refinements (mu within 3e-6 by the end) it settles within one or two counts.

    ``chatter_samples`` is a departure as well. The initial gains are designed for A0, so
    their sampled velocity loop has the gain A kv0 h: 1.2 for the paper's motor with a = 10
    at 1 kHz, 12 for a motor four times stronger (A = 250, B = 40, which needs a > 20; a =
    25 gives kv0 = 49 V s/rad). There the command swings from rail to rail every sample, the
    motor reverses every sample, and the identification (one friction sign per window)
    waits: it switched at 0.485 s. A command that swings between the rails (alternate signs,
    each at least half the limit) for ``chatter_samples`` samples in a row is that
    instability; halving kv0 (and kp0 with its square root, which keeps the damping) each
    time it is seen ends it, and the same motor switched at 0.062 s. The paper's scenarios
    never meet it (noise-free the command sits on +10 V, with noise the velocity budget
    limits kv first). The cut gains stay until :meth:`reset`, also after a fallback.

    ``sign_policy`` goes beyond the paper, which assumes A > 0. With A < 0 the initial
    loop is positive feedback: on the paper's motor it holds +10 V while the motor
    accelerates backwards at about 576 rad/s^2 (12 turns in 2 s). The estimator cannot
    give the sign in time: a constant voltage leaves A unidentifiable (only A V - mu is
    seen), and on the reversed paper motor its running A still swung between -1e3 and
    +1.7e3 at 60 ms with deviations of 1e6. The direction of the first motion can:
    friction only opposes motion, so from rest under voltages of one sign the motor moves
    in the direction of sign(A V) (:class:`~adaptive_pd.safety.SafetyMonitor`). It is
    decided once the position has moved by ``first_motion_distance`` (5 mrad by default)
    or eight noise deviations, whichever is larger: about 5 ms into the reversed paper
    run. In the plant's mirrored voltage u = sign(A) V the model is the paper's with
    \|A\|, so the law is computed for u with \|A\| and the command is sign(A) u: the
    gains, the Coulomb compensation mu/\|A\| and the offset c/\|A\| follow the sign.
    """

    a: float = parameter(
        10.0, 'Closed-loop double pole at -a of the pole-placement PD design (paper eqs. '
        '44-46)', '1/s', lower=0.0, constraints='> 0 and > B0/2')
    A0: float = parameter(
        1.0, 'Initial model gain used until the estimator is ready; the paper uses 1',
        'rad/(V s^2)', lower=0.0, constraints='> 0')
    B0: float = parameter(
        1.0, 'Initial model viscous coefficient used until the estimator is ready; the paper '
        'uses 1', '1/s', lower=-math.inf, upper=math.inf, constraints='finite, < 2 a')
    voltage_limit: float = parameter(
        10.0, 'Clamp of the command to [-voltage_limit, voltage_limit], the range of the '
        'amplifier', 'V', lower=0.0, constraints='> 0')
    compensation: bool = parameter(
        True, 'Add the Coulomb friction compensation mu/A once the identified gains are '
        "active (switch s1 of the paper's Fig. 2)")
    velocity_band: float = parameter(
        0.001, 'Least velocity band of the compensation sign, widened to three deviations of '
        'the velocity estimate; 0 is the plain sign', 'rad/s', lower=0.0)
    command_band: float = parameter(
        1e-5, 'Least PD-command band of the compensation sign at standstill, widened to three '
        'deviations of the noise on the PD command; 0 is the plain sign', 'V', lower=0.0)
    velocity_noise_budget: float = parameter(
        0.5, 'Before the switch, kv is limited to velocity_noise_budget / velocity_std so '
        'that the noise of the velocity estimate puts at most this much noise on the '
        "command; 0 disables the limit (the paper's kv0 always)", 'V', lower=0.0)
    kp_budget_power: float = parameter(
        0.5, 'Before the switch, when the budget lowers kv, kp is lowered with it: '
        'kp = kp0 (kv / kv0)^kp_budget_power, so that the loop does not overshoot and '
        'reverse; 0 keeps kp0', 'dimensionless', lower=0.0)
    position_source: str = parameter(
        'estimate', "Position in the error: 'estimate', the estimator's position (the "
        'measurement, averaged over the samples since the stop at rest) when it is within '
        "six noise deviations of the measurement; 'measured', the encoder sample always "
        "(the paper's)", constraints="'estimate' or 'measured'")
    refine_tolerance: float = parameter(
        0.05, 'Once switched, a ready estimate whose A, B, mu and c are each within this '
        'relative distance of the latched ones replaces them (gains and compensation follow '
        "the refinements); further ones are ignored; 0 latches once (the paper's)",
        'dimensionless', lower=0.0)
    chatter_samples: int = parameter(
        3, 'Before the switch, after this many commands in a row on alternate rails (the '
        'sampled velocity loop of the initial gains is unstable) kv0 is halved and kp0 '
        'divided by sqrt(2); 0 never cuts', 'samples', lower=0, upper=1_000_000)
    sign_policy: str = parameter(
        'stop', 'A motor that turns opposite to the command (A < 0: the motor or the encoder '
        "wired the other way round), seen in its first motion or in a ready estimate: 'stop', "
        "a latched fault and 0 V; 'adapt', the gains are negated and the loop goes on",
        constraints="'stop' or 'adapt'")
    breakaway_ramp_time: float = parameter(
        0.0, 'Once switched, while the motor is stuck away from the target the compensation '
        'grows by mu/A in this time until the motor breaks away (static friction above '
        'Coulomb; 0.1 s is a working value); 0 disables', 's', lower=0.0)
    breakaway_max_ratio: float = parameter(
        2.0, 'Largest static over Coulomb friction the breakaway compensation overcomes: it '
        'adds at most (breakaway_max_ratio - 1) mu/A', 'dimensionless', lower=1.0)

    def __post_init__(self) -> None:
        """Validate every parameter (see the class docstring)."""
        _check_finite('a', self.a, '1/s', 0.0)
        _check_finite('A0', self.A0, 'rad/(V s^2)', 0.0)
        _check_finite('B0', self.B0, '1/s')
        if not self.a > self.B0 / 2.0:
            raise ValueError(
                f'a = {self.a!r} 1/s must be > B0/2 = {self.B0 / 2.0:g} 1/s so that the '
                'initial derivative gain kv0 = (2a - B0)/A0 is > 0')
        try:
            pole_placement_gains(self.a, self.A0, self.B0)
        except ValueError as error:
            raise ValueError(f'initial gains from a, A0, B0: {error}') from error
        _check_finite('voltage_limit', self.voltage_limit, 'V', 0.0)
        if not isinstance(self.compensation, bool):
            raise ValueError(f'compensation = {self.compensation!r} must be a bool')
        _check_finite('velocity_band', self.velocity_band, 'rad/s', 0.0, strict=False)
        _check_finite('command_band', self.command_band, 'V', 0.0, strict=False)
        _check_finite('velocity_noise_budget', self.velocity_noise_budget, 'V', 0.0,
                      strict=False)
        _check_finite('kp_budget_power', self.kp_budget_power, '-', 0.0, strict=False)
        _check_finite('refine_tolerance', self.refine_tolerance, '-', 0.0, strict=False)
        if (not isinstance(self.chatter_samples, int) or isinstance(self.chatter_samples, bool)
                or self.chatter_samples < 0):
            raise ValueError(f'chatter_samples = {self.chatter_samples!r} must be an integer '
                             '>= 0')
        _check_finite('breakaway_ramp_time', self.breakaway_ramp_time, 's', 0.0, strict=False)
        _check_finite('breakaway_max_ratio', self.breakaway_max_ratio, '-', 1.0, strict=False)
        if self.position_source not in POSITION_SOURCES:
            raise ValueError(f'position_source = {self.position_source!r} must be one of '
                             f'{", ".join(repr(x) for x in POSITION_SOURCES)}')
        if self.sign_policy not in SIGN_POLICIES:
            raise ValueError(f'sign_policy = {self.sign_policy!r} must be one of '
                             f'{", ".join(repr(x) for x in SIGN_POLICIES)}')

    @property
    def initial_gains(self) -> tuple[float, float]:
        """``(kp0, kv0)`` from A0, B0, in V/rad and V s/rad (paper eq. 45)."""
        return pole_placement_gains(self.a, self.A0, self.B0)


@dataclass(frozen=True)
class ControllerState:
    """Snapshot of :class:`AdaptivePD` after the last :meth:`AdaptivePD.update`.

    Before the first update the signal fields are NaN and the voltages 0.

    Attributes
    ----------
    t : float
        Time of the last update, s.
    reference_position : float
        theta*(t), rad.
    reference_velocity : float
        theta*'(t), rad/s.
    position : float
        Position theta used in the error, rad (the measurement, or the estimate's position,
        see ``position_source``).
    velocity : float
        Velocity estimate used, rad/s (0 when none was usable, see :class:`AdaptivePD`).
    error : float
        theta* - theta, rad.
    kp : float
        Active proportional gain, V/rad (negative for a plant with A < 0).
    kv : float
        Active derivative gain, V s/rad (negative for a plant with A < 0).
    model_A : float
        A from which kp, kv were designed (sign(A) A0, or the latched identified A),
        rad/(V s^2).
    model_B : float
        B from which kp, kv were designed, 1/s.
    model_mu : float
        Latched mu used by the compensation, rad/s^2 (0 before identification).
    pd_voltage : float
        kp e + kv (theta*' - theta'), V.
    compensation_voltage : float
        Coulomb compensation added, V (0 when off).
    compensation_on : bool
        Compensation active (identified gains active and compensation enabled).
    switched : bool
        Identified gains active.
    switch_count : int
        Number of switches to identified gains since construction or reset.
    reason : str
        Why the last mode change (or refusal of a ready estimate) happened.
    voltage_unsaturated : float
        pd_voltage + compensation_voltage before the clamp, V.
    voltage : float
        Command returned, V, always finite and within +-voltage_limit.
    saturated : bool
        The clamp was active.
    held : bool
        The last update held the previous voltage instead of computing the law.
    hold_reason : str
        Why it was held ('' when not held).
    measured_position : float
        The measured position passed to the update, rad.
    plant_sign : float
        Sign of A the law is designed for: +1, or -1 once a motor that turns opposite to
        the command was seen under ``sign_policy`` 'adapt'.
    fault : str
        Reason of the latched safety fault ('' when none); the command is then 0 V.
    breakaway_voltage : float
        Breakaway boost inside ``compensation_voltage``, V (0 unless the motor is stuck
        away from the target, see :mod:`adaptive_pd.breakaway`).
    """

    t: float
    reference_position: float
    reference_velocity: float
    position: float
    velocity: float
    error: float
    kp: float
    kv: float
    model_A: float
    model_B: float
    model_mu: float
    pd_voltage: float
    compensation_voltage: float
    compensation_on: bool
    switched: bool
    switch_count: int
    reason: str
    voltage_unsaturated: float
    voltage: float
    saturated: bool
    held: bool
    hold_reason: str
    measured_position: float = math.nan
    plant_sign: float = 1.0
    fault: str = ''
    breakaway_voltage: float = 0.0


class AdaptivePD:
    r"""Adaptive PD position controller of Mamani, Becedas and Feliu-Batlle (section 3).

    Parameters
    ----------
    a : float
        Closed-loop double pole at -a, 1/s. Default 10.
    A0 : float
        Initial model input gain, rad/(V s^2). Default 1 (the paper's).
    B0 : float
        Initial model viscous coefficient, 1/s. Default 1 (the paper's).
    reference : callable, optional
        ``t`` in s -> ``(theta*, theta*')`` in rad and rad/s; default :class:`BezierReference`.
    voltage_limit : float
        Clamp of the command, V. Default 10.
    compensation : bool
        Add the Coulomb compensation with identified gains. Default True.
    velocity_band : float
        Least velocity band of the compensation sign, rad/s. Default 1e-3.
    command_band : float
        Least PD-command band of the compensation sign, V. Default 1e-5.
    velocity_noise_budget, kp_budget_power, position_source, refine_tolerance, \
chatter_samples, sign_policy
        See :class:`AdaptivePDParameters`.
    safety : SafetySettings, optional
        The safety limits (:mod:`adaptive_pd.safety`); ``SafetySettings()`` by default, on.

    Raises
    ------
    ValueError
        If the parameters are invalid (see :class:`AdaptivePDParameters`).

    Notes
    -----
    **Law.** :math:`V = \mathrm{clip}(k_p (\theta^* - \theta) + k_v (\dot\theta^* -
    \hat{\dot\theta}) + \tilde V, -V_{max}, V_{max})` with the gains of
    :func:`pole_placement_gains` (eqs. 45, 46) and :math:`\hat{\dot\theta}` the estimator's
    velocity. A pure PD has no integrator, hence no windup: after saturation the command is
    the memoryless law of the current inputs, with no surprise when the clamp releases.
    There is no feedforward of :math:`\ddot\theta^* + B\dot\theta^*` (the paper has none),
    so the error while the reference moves is not zero; it decays at the double pole -a once
    the reference settles.

    **Switch** (s1 in Fig. 2). Before identification the gains come from A0, B0 and the
    compensation is off. The first update at which the estimate is *usable* (not None,
    ``ready`` true, A, B, mu and velocity finite) while the initial gains are active computes
    kp, kv once from that estimate's A, B, latches them together with mu and turns the
    compensation on: while ``ready`` stays true, later estimates replace them only as
    refinements within ``refine_tolerance`` (0: never, the paper's), the rest is ignored.
    If those A, B give no valid gains (:func:`pole_placement_gains` raises) the controller
    keeps its gains, records ``'refused identified gains: ...'`` and tries again at the
    next usable update. When the estimate stops being usable (ready falls, a field turns
    non-finite, ``None`` is passed, or :meth:`mark_stale` is called) the controller falls
    back to the initial gains with the compensation off, and switches again on the next
    usable estimate (a new rising edge). The switch is bumpless in the only sense a
    memoryless law allows: the command at the switch instant is the new law applied to the
    same inputs, nothing of the old mode is carried over.

    **Velocity.** The estimate's velocity is used whatever the mode (before identification
    it is the estimator's velocity computed with A0, B0, as in the paper). If there is no
    estimate or its velocity is non-finite the law uses 0 rad/s: the D term then acts on
    the reference velocity only and the loop is damped by the plant's own B.

    **Coulomb compensation.** To cancel :math:`-\mu\,\mathrm{sign}(\dot\theta)` in
    :math:`\ddot\theta = A V - B\dot\theta - \mu\,\mathrm{sign}(\dot\theta)` the law adds
    :math:`\tilde V = (\mu/A)\,\sigma` with :math:`\sigma` from :func:`compensation_sign`:
    the sign of the velocity when moving, the sign of the PD command at standstill (the
    direction of breakaway, eq. 48), blended continuously in between. At standstill the
    motor then breaks away as soon as :math:`|V_{pd}|` leaves the command band, with net
    acceleration :math:`A V_{pd}`, as if there were no friction. Departures from the paper:
    eqs. 47, 48 write :math:`\tilde V = \mu J n/k \cdot (-\mathrm{sign}(\cdot))`. The scale
    is the same, :math:`\mu J n / k = \mu/A` since :math:`A = k/(n J)`, and is computed from
    the latched identified A and mu (J, n, k are not identifiable separately; mu < 0 is
    clipped to 0). The sign is not: in the scaled model the cancelling voltage has the sign
    of the motion, and the printed minus sign, taken literally, would double the friction.
    The hard sign is replaced by the continuous :math:`\sigma` (the bands trade chattering
    against a steady-state error of about ``command_band / kp``, see
    :class:`AdaptivePDParameters`). An estimator that identifies a constant offset c
    (:math:`\ddot\theta + B\dot\theta + \mu\,\mathrm{sign}(\dot\theta) + c = A V`, a real
    drive's constant force) gives it as the estimate's ``c``; the compensation then adds the
    constant :math:`c/A` as well, latched with the gains.

    **Invalid inputs.** ``update`` never raises for bad values and always returns a finite
    voltage within +-voltage_limit: a non-finite ``t`` or position, a non-finite reference,
    or a NaN command hold the previous voltage (0 V before the first valid update), leave
    the mode unchanged and set ``state.held`` and ``state.hold_reason``. Time may repeat or
    go back: the law is memoryless and ``t`` only selects the reference sample. It never
    reads a clock.

    **Safety.** Every update first runs the :class:`~adaptive_pd.safety.SafetyMonitor`
    (the position window and range, the velocity and tracking-error limits, the dead
    encoder) with the command of the previous update as the voltage applied since. A
    breach latches a :class:`~adaptive_pd.safety.Fault` (:attr:`fault`, and
    ``state.fault``): from that sample on the command is 0 V, whatever the inputs, until
    :meth:`clear_fault`. A motor that turns opposite to the command latches one too under
    ``sign_policy`` 'stop'.
    """

    def __init__(
        self,
        *,
        a: float = 10.0,
        A0: float = 1.0,
        B0: float = 1.0,
        reference: Optional[ReferenceLike] = None,
        voltage_limit: float = 10.0,
        compensation: bool = True,
        velocity_band: float = 0.001,
        command_band: float = 1e-5,
        velocity_noise_budget: float = 0.5,
        kp_budget_power: float = 0.5,
        position_source: str = 'estimate',
        refine_tolerance: float = 0.05,
        chatter_samples: int = 3,
        sign_policy: str = 'stop',
        safety: Optional[SafetySettings] = None,
        breakaway_ramp_time: float = 0.0,
        breakaway_max_ratio: float = 2.0,
    ) -> None:
        self._parameters = AdaptivePDParameters(
            a=a, A0=A0, B0=B0, voltage_limit=voltage_limit, compensation=compensation,
            velocity_band=velocity_band, command_band=command_band,
            velocity_noise_budget=velocity_noise_budget, kp_budget_power=kp_budget_power,
            position_source=position_source, refine_tolerance=refine_tolerance,
            chatter_samples=chatter_samples, sign_policy=sign_policy,
            breakaway_ramp_time=breakaway_ramp_time,
            breakaway_max_ratio=breakaway_max_ratio)
        self._reference: ReferenceLike = (
            reference if reference is not None else BezierReference())
        self._monitor = SafetyMonitor(safety, self._parameters.voltage_limit)
        self._kp0, self._kv0 = self._parameters.initial_gains
        self._breakaway = (
            BreakawayCompensation(self._parameters.breakaway_ramp_time,
                                  self._parameters.breakaway_max_ratio)
            if self._parameters.breakaway_ramp_time > 0.0 else None)
        self.reset()

    @classmethod
    def from_parameters(
        cls, parameters: AdaptivePDParameters, reference: Optional[ReferenceLike] = None,
        safety: Optional[SafetySettings] = None,
    ) -> 'AdaptivePD':
        """Build a controller from a validated parameter set.

        Parameters
        ----------
        parameters : AdaptivePDParameters
            The parameters.
        reference : callable, optional
            As in the constructor.
        safety : SafetySettings, optional
            As in the constructor.

        Returns
        -------
        AdaptivePD
            A controller in its initial state.
        """
        return cls(reference=reference, safety=safety,
                   **{field.name: getattr(parameters, field.name)
                      for field in fields(parameters)})

    @property
    def parameters(self) -> AdaptivePDParameters:
        """The parameters the controller was built with."""
        return self._parameters

    @property
    def reference(self) -> ReferenceLike:
        """The position reference."""
        return self._reference

    @property
    def state(self) -> ControllerState:
        """Snapshot after the last update (read-only)."""
        return self._state

    @property
    def safety(self) -> SafetySettings:
        """The safety limits in use."""
        return self._monitor.settings

    @property
    def fault(self) -> Optional[Fault]:
        """The latched safety fault, or None (see :mod:`adaptive_pd.safety`)."""
        return self._monitor.fault

    def clear_fault(self) -> None:
        """Clear the latched fault and start over as after construction (:meth:`reset`).

        Everything learnt is forgotten with it, the sign of the plant included: a fault
        means the loop's picture of the motor was wrong.
        """
        self.reset()

    def reset(self) -> None:
        """Return to the state after construction: initial gains, no switch, 0 V held.

        The safety monitor starts over too, its fault cleared.
        """
        self._monitor.clear()
        self._sign = 1.0
        self._sign_source = 'A0'
        self._switched = False
        self._kp0, self._kv0 = self._parameters.initial_gains
        self._kp, self._kv = self._kp0, self._kv0
        self._rail_flips = 0
        self._model_A, self._model_B, self._model_mu = (
            self._parameters.A0, self._parameters.B0, 0.0)
        self._compensation_scale = 0.0
        self._offset_voltage = 0.0
        self._model_c = 0.0
        self._switch_count = 0
        if self._breakaway is not None:
            self._breakaway.reset()
        self._reason = (
            f'initial gains from A0, B0: A0 = {self._parameters.A0:g}, '
            f'B0 = {self._parameters.B0:g}, kp0 = {self._kp0:g} V/rad, '
            f'kv0 = {self._kv0:g} V s/rad')
        nan = math.nan
        self._state = ControllerState(
            t=nan, reference_position=nan, reference_velocity=nan, position=nan,
            velocity=nan, error=nan, kp=self._kp, kv=self._kv, model_A=self._model_A,
            model_B=self._model_B, model_mu=self._model_mu, pd_voltage=0.0,
            compensation_voltage=0.0, compensation_on=False, switched=False, switch_count=0,
            reason=self._reason, voltage_unsaturated=0.0, voltage=0.0, saturated=False,
            held=False, hold_reason='')

    def mark_stale(self, reason: str) -> None:
        """Declare the latest estimate stale: fall back to the initial gains now.

        Parameters
        ----------
        reason : str
            Why (e.g. 'no estimate for 0.05 s'), recorded as
            ``'fallback: stale estimate (<reason>)'``.

        Notes
        -----
        The controller cannot judge freshness itself: after this call pass ``estimate=None``
        to :meth:`update` until a fresh estimate arrives; the next usable estimate passed is
        a new rising edge and switches again. The voltage fields of :attr:`state` keep
        describing the last command.
        """
        self._fall_back()
        self._reason = f'fallback: stale estimate ({reason})'
        self._state = self._with_mode(self._state)

    def update(self, t: float, position: float, estimate: Optional[EstimateLike]) -> float:
        """Compute the voltage to apply from ``t`` on.

        Parameters
        ----------
        t : float
            Time of the sample, s.
        position : float
            Measured position theta(t), rad.
        estimate : EstimateLike or None
            Latest estimator output; None when there is none or it is stale.

        Returns
        -------
        float
            Voltage command, V, finite and within +-voltage_limit; 0 V while a safety fault
            is latched.
        """
        t = float(t)
        position = float(position)
        if self._monitor.fault is not None:
            return self._stopped(t, position)
        if not math.isfinite(t):
            return self._hold(t, f't = {t!r} s is non-finite')
        if not math.isfinite(position):
            return self._hold(t, f'position = {position!r} rad is non-finite')
        reference_position, reference_velocity = (float(x) for x in self._reference(t))
        if not (math.isfinite(reference_position) and math.isfinite(reference_velocity)):
            return self._hold(
                t, f'reference ({reference_position!r} rad, {reference_velocity!r} rad/s) is '
                'non-finite')
        if self._monitor.check(t, position, reference_position, self._state.voltage,
                               estimate) is None:
            self._learn_sign(t, estimate)
        if self._monitor.fault is not None:
            return self._stopped(t, position)

        velocity = self._process_estimate(estimate)
        measured_position = position
        position, position_noise = self._position(measured_position, estimate)
        error = reference_position - position
        kp, kv = self._kp, self._kv
        budget = self._parameters.velocity_noise_budget
        if not self._switched and budget > 0.0:
            velocity_std = float(getattr(estimate, 'velocity_std', 0.0)) if estimate is not None \
                else math.inf
            if not velocity_std >= 0.0:  # nan: nothing is known about the velocity
                velocity_std = math.inf
            if velocity_std * kv > budget:
                kv = budget / velocity_std
                if velocity_std < UNKNOWN_VELOCITY_STD:
                    kp = self._kp0 * (kv / self._kv0) ** self._parameters.kp_budget_power
        pd_voltage = kp * error + kv * (reference_velocity - velocity)
        compensation_on = self._switched and self._parameters.compensation
        compensation_voltage = breakaway_voltage = 0.0
        if compensation_on:
            velocity_band, command_band = self._bands(estimate, kv, position_noise)
            compensation_voltage = self._compensation_scale * compensation_sign(
                velocity, pd_voltage, velocity_band, command_band) + self._offset_voltage
            if self._breakaway is not None:
                noise_std = float(getattr(estimate, 'noise_std', math.nan))
                breakaway_voltage = self._breakaway.update(
                    t, measured_position, noise_std, kp * error,
                    self._position_band(kp, noise_std),
                    self._compensation_scale, self._model_A, self._parameters.a)
                if self._breakaway.holding:  # at rest at the target: no friction to cancel
                    breakaway_voltage = self._offset_voltage - compensation_voltage
                compensation_voltage += breakaway_voltage
        # The law is the paper's for the mirrored voltage u = sign(A) V (see sign_policy).
        sign = self._sign
        pd_voltage *= sign
        compensation_voltage *= sign
        unsaturated = pd_voltage + compensation_voltage
        if math.isnan(unsaturated):
            return self._hold(t, 'command is NaN (overflow of the PD terms)')
        limit = self._parameters.voltage_limit
        voltage = min(max(unsaturated, -limit), limit)
        if not self._switched:
            self._watch_rails(voltage, limit)
        self._state = self._with_mode(ControllerState(
            t=t, reference_position=reference_position, reference_velocity=reference_velocity,
            position=position, velocity=velocity, error=error, kp=self._kp, kv=kv,
            model_A=self._model_A, model_B=self._model_B, model_mu=self._model_mu,
            pd_voltage=pd_voltage, compensation_voltage=compensation_voltage,
            compensation_on=compensation_on, switched=self._switched,
            switch_count=self._switch_count, reason=self._reason,
            voltage_unsaturated=unsaturated, voltage=voltage,
            saturated=abs(unsaturated) > limit, held=False, hold_reason='',
            measured_position=measured_position, breakaway_voltage=breakaway_voltage))
        # The gains actually used (the noise budget may lower them before the switch).
        self._state = replace(self._state, kp=sign * kp, kv=sign * kv)
        return voltage

    def _learn_sign(self, t: float, estimate: Optional[EstimateLike]) -> None:
        """Learn the sign of A: from the first motion, then from any ready estimate."""
        first = self._monitor.first_motion_sign
        if first != 0 and self._sign_source == 'A0':
            self._apply_sign(t, float(first), 'first motion',
                             self._monitor.first_motion_reason)
        if estimate is None or not bool(estimate.ready):
            return
        A = float(estimate.A)
        if not (math.isfinite(A) and A != 0.0):
            return
        sign = math.copysign(1.0, A)
        if sign != self._sign:
            self._apply_sign(t, sign, 'estimate', f'the ready estimate has A = {A:g} '
                             'rad/(V s^2)')
        else:
            self._sign_source = 'estimate'

    def _apply_sign(self, t: float, sign: float, source: str, detail: str) -> None:
        """Act on a learnt sign of A by ``sign_policy`` (the first source decides)."""
        self._sign_source = source
        if sign == self._sign:
            return
        if self._parameters.sign_policy == 'stop':
            self._monitor.latch(Fault('sign', t, (
                f'the motor turns opposite to the command: A < 0 ({detail}); swap the motor '
                "leads or the encoder's direction, or set sign_policy 'adapt'"),
                (('sign', sign),)))
            return
        self._fall_back()
        self._sign = sign
        self._model_A = sign * self._parameters.A0
        self._reason = (
            f'plant sign: A {"<" if sign < 0.0 else ">"} 0 ({detail}): gains '
            f'{"negated" if sign < 0.0 else "positive"}')

    def _stopped(self, t: float, position: float) -> float:
        """0 V under a latched fault; the state says why."""
        fault = self._monitor.fault
        previous = self._state
        self._state = replace(
            previous, t=t if math.isfinite(t) else previous.t,
            measured_position=position if math.isfinite(position) else
            previous.measured_position, pd_voltage=0.0, compensation_voltage=0.0,
            voltage_unsaturated=0.0, voltage=0.0, saturated=False, held=False, hold_reason='',
            fault=fault.reason if fault is not None else '')
        return 0.0

    def _watch_rails(self, voltage: float, limit: float) -> None:
        """Cut the initial gains after ``chatter_samples`` commands swinging rail to rail.

        A swing is a change of sign between two commands that are both at least half the
        limit: the unstable velocity loop does not always reach the far rail.
        """
        needed = self._parameters.chatter_samples
        previous = self._state.voltage
        if needed <= 0:
            return
        if voltage * previous < 0.0 and min(abs(voltage), abs(previous)) >= 0.5 * limit:
            self._rail_flips += 1
        else:
            self._rail_flips = 0
        if self._rail_flips < needed:
            return
        self._rail_flips = 0
        self._kv0 *= 0.5
        self._kp0 *= math.sqrt(0.5)
        self._kp, self._kv = self._kp0, self._kv0
        self._reason = (
            f'initial gains cut after {needed} commands from rail to rail: '
            f'kp0 = {self._kp0:g} V/rad, kv0 = {self._kv0:g} V s/rad')

    def _position(self, measured: float,
                  estimate: Optional[EstimateLike]) -> tuple[float, float]:
        """Position for the error (see ``position_source``) and its noise deviation, rad.

        The estimate's position is believed only when it and its deviation are finite, the
        deviation is at most the noise, and it lies within six noise deviations of the
        measurement: the mean of the samples around a measurement cannot be further, and a
        wrong estimate must not move the target.
        """
        noise = float(getattr(estimate, 'noise_std', 0.0)) if estimate is not None else 0.0
        if self._parameters.position_source == 'estimate' and estimate is not None:
            value = float(getattr(estimate, 'position', math.nan))
            std = float(getattr(estimate, 'position_std', math.nan))
            if (math.isfinite(value) and math.isfinite(std) and 0.0 <= std <= noise
                    and abs(value - measured) <= 6.0 * noise):
                return value, std
        return measured, noise

    def _bands(self, estimate: Optional[EstimateLike], kv: float,
               noise: float) -> tuple[float, float]:
        """Bands of the smooth sign: the configured ones, widened to three noise deviations.

        ``noise`` (rad, the deviation of the position in the error) and the estimate's
        ``velocity_std`` (rad/s), when it has one, give the noise on the PD command and on
        the velocity; a band of three deviations keeps that noise from flipping the
        compensation, and no wider, because the steady-state error is about the command band
        over kp.
        """
        velocity_band = self._parameters.velocity_band
        command_band = self._parameters.command_band
        velocity_std = float(getattr(estimate, 'velocity_std', 0.0)) \
            if estimate is not None else 0.0
        if math.isfinite(noise) and math.isfinite(velocity_std) and noise >= 0.0 \
                and velocity_std >= 0.0:
            velocity_band = max(velocity_band, 3.0 * velocity_std)
            command_band = max(command_band, 3.0 * (self._kp * noise + kv * velocity_std))
        return velocity_band, command_band

    def _position_band(self, kp: float, noise: float) -> float:
        """Band of kp e inside which a stuck motor is not pushed, V.

        ``BREAKAWAY_DEVIATIONS`` deviations of the position noise ``noise`` (rad, one
        sample's), at least ``command_band``. The velocity's part of the command band is
        left out: a stuck motor's velocity is 0 whatever the estimate says.
        """
        band = BREAKAWAY_DEVIATIONS * kp * noise if math.isfinite(noise) and noise >= 0.0 \
            else math.inf
        return max(self._parameters.command_band, band)

    def _process_estimate(self, estimate: Optional[EstimateLike]) -> float:
        """Run the switching logic; return the velocity the law uses, rad/s."""
        if estimate is None:
            if self._fall_back():
                self._reason = 'fallback: no estimate'
            return 0.0
        fields = (
            ('A', float(estimate.A)), ('B', float(estimate.B)), ('mu', float(estimate.mu)),
            ('velocity', float(estimate.velocity)))
        velocity = fields[3][1]
        if not math.isfinite(velocity):
            velocity = 0.0
        if not bool(estimate.ready):
            if self._fall_back():
                self._reason = 'fallback: estimator not ready'
            return velocity
        bad = next(((name, value) for name, value in fields if not math.isfinite(value)), None)
        if bad is not None:
            text = f'estimate non-finite ({bad[0]} = {bad[1]!r})'
            self._reason = (
                'fallback: ' if self._fall_back() else 'refused identified gains: ') + text
            return velocity
        offset = float(getattr(estimate, 'c', 0.0))
        offset = offset if math.isfinite(offset) else 0.0
        if not self._switched:
            self._switch(fields[0][1], fields[1][1], fields[2][1], offset)
        elif self._refines(fields[0][1], fields[1][1], fields[2][1], offset):
            self._switch(fields[0][1], fields[1][1], fields[2][1], offset, refinement=True)
        return velocity

    def _refines(self, A: float, B: float, mu: float, offset: float) -> bool:
        """Whether a ready estimate is a refinement of the latched one (``refine_tolerance``)."""
        tolerance = self._parameters.refine_tolerance
        latched = (self._model_A, self._model_B, self._model_mu, self._model_c)
        if tolerance <= 0.0 or (A, B, max(mu, 0.0), offset) == latched:
            return False
        return all(abs(new - old) <= tolerance * abs(old)
                   for new, old in zip((A, B, max(mu, 0.0)), latched[:3])) and (
            abs(offset - latched[3]) <= tolerance * max(abs(latched[3]), latched[2]))

    def _switch(self, A: float, B: float, mu: float, offset: float = 0.0,
                refinement: bool = False) -> None:
        """Latch gains and compensation from an identified A, B, mu, or record a refusal.

        ``offset`` is the estimator's constant friction offset c (rad/s^2, 0 unless it
        identifies one): the compensation adds c/A to cancel it. A ``refinement`` replaces
        the latched values without counting a switch; one that gives no valid gains is
        ignored (the latched ones stay).
        """
        if A * self._sign < 0.0:
            if not refinement:
                self._reason = (f'refused identified gains: A = {A!r} rad/(V s^2) has the '
                                'other sign than the plant')
            return
        try:
            kp, kv = pole_placement_gains(self._parameters.a, abs(A), B)
        except ValueError as error:
            if not refinement:
                self._reason = f'refused identified gains: {error}'
            return
        model_mu = max(mu, 0.0)
        scale = model_mu / abs(A)
        if not math.isfinite(scale):
            if not refinement:
                self._reason = (
                    f'refused identified gains: compensation mu/A = {scale!r} V is non-finite '
                    f'(mu = {mu!r}, A = {A!r})')
            return
        self._switched = True
        self._kp, self._kv = kp, kv
        self._model_A, self._model_B, self._model_mu = A, B, model_mu
        self._model_c = offset
        self._compensation_scale = scale
        self._offset_voltage = offset / abs(A)
        clipped = ' (mu < 0 clipped to 0)' if mu < 0.0 else ''
        if not refinement:
            self._switch_count += 1
        self._reason = (
            f'{"refined" if refinement else "switched"}: estimator ready with A = {A:g}, '
            f'B = {B:g}, mu = {mu:g}{clipped}: kp = {kp:g} V/rad, kv = {kv:g} V s/rad')

    def _fall_back(self) -> bool:
        """Restore the initial gains, compensation off; return True if the mode changed."""
        if not self._switched:
            return False
        self._switched = False
        self._kp, self._kv = self._kp0, self._kv0
        self._model_A, self._model_B, self._model_mu = (
            self._sign * self._parameters.A0, self._parameters.B0, 0.0)
        self._compensation_scale = 0.0
        self._offset_voltage = 0.0
        self._model_c = 0.0
        if self._breakaway is not None:
            self._breakaway.reset()
        return True

    def _with_mode(self, state: ControllerState) -> ControllerState:
        """Copy of state with the mode fields of the controller."""
        return replace(
            state, kp=self._sign * self._kp, kv=self._sign * self._kv, model_A=self._model_A,
            model_B=self._model_B, model_mu=self._model_mu, switched=self._switched,
            compensation_on=self._switched and self._parameters.compensation,
            switch_count=self._switch_count, reason=self._reason, plant_sign=self._sign)

    def _hold(self, t: float, why: str) -> float:
        """Hold the previous voltage, mode unchanged; return it."""
        previous = self._state
        self._state = replace(
            previous, t=t if math.isfinite(t) else previous.t, held=True, hold_reason=why)
        return previous.voltage
