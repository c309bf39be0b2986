"""Parameters of the adaptive PD law (:class:`AdaptivePDParameters`), validated on construction.

Pure Python (``math`` and the pure ``dc_motor_common.parameters``, whose field declarations
carry the unit, range and description of each ROS parameter), no ROS imports. The class
docstring says why each default is what it is and where the law departs from the paper.
"""

from dataclasses import dataclass
import math
from typing import Optional

from dc_motor_common.parameters import parameter

from .law import pole_placement_gains

__all__ = ['AdaptivePDParameters', 'POSITION_SOURCES', 'SIGN_POLICIES']

#: Values of ``position_source``.
POSITION_SOURCES = ('estimate', 'measured')
#: Values of ``sign_policy``.
SIGN_POLICIES = ('stop', 'adapt')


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
        Least band of :func:`compensation_sign`'s command at standstill, V; >= 0. Default
        1e-5 V; widened to three deviations of the position noise on it (see Notes).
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
    the amplifier until the switch. A larger ``a`` raises kp0 = a^2 and holds the voltage on a
    rail for longer, and a constant voltage identifies nothing (docs/background.md, sections 5
    and 6), so the switch comes later.

    The velocity noise budget is a departure from the paper. With A0 = 1 the initial design
    believes the motor 61 times weaker than it is, so the real velocity loop runs at
    ``A kv0`` = 1160 rad/s, beyond what a 1 kHz loop can take from any estimate of the velocity
    from 1e-3 rad noisy positions: the noise of a model-free velocity estimate times kv0 =
    19 V s/rad chatters the voltage between the rails and reverses the motor again and again,
    and each reversal breaks the identification's constant-friction assumption
    (docs/background.md, section 6). Limiting kv to the budget over the estimate's own predicted
    deviation keeps the paper's kv0 where the velocity is known well (noise-free data) and
    damps the loop enough where it is not (kv = 0.5 / 0.5 = 1 V s/rad gives the true loop a
    damping of about 0.5), until the identified gains take over.

    A damping of 0.5 still overshoots: with kp0 alone the noisy loop (1e-3 rad) passes the
    0.2 rad offset, reverses and sticks for 50 ms before the reference moves on, and every
    reversal or stop closes an identification window (the rows assume one friction sign), so
    the information of the start is lost. Lowering kp with kv (``kp_budget_power`` 0.5:
    kp falls like the square root of the kv cut, which keeps the true loop's damping about
    constant, since it goes as A kv / sqrt(A kp)) makes the approach monotonic: the motor
    then follows the reference in one window from about 0.01 s, and on 30 noise seeds the
    switch comes on every one (median 0.66 s, worst 0.77 s, with ``ready_rel_std`` 0.0035;
    ``scripts/switch_bench.py``), where kp0 alone does not switch within 1.2 s on 10 of 30.
    Where the velocity is known well (noise-free data) kv is not cut and neither is kp. While
    the velocity is not known at all (its deviation is infinite or the estimator's 'unknown'
    1e9) kv is 0 and kp stays kp0, so that the first samples move the motor as the paper's
    loop does.

    Bands, for the paper's motor with a = 10 (kp = 1.64 V/rad, kv = 0.079 V s/rad,
    mu/A = 0.568 V). With stiction the motor at rest stays stuck while :math:`|A V| \le \mu`;
    inside the command band the compensation is only :math:`(\mu/A)\, V_0/V_b` (:math:`V_0
    = k_p e + k_v \dot\theta^*`, the command at standstill), so the motor stays stuck while
    :math:`|V_0| \le V_b / (1 + A V_b/\mu)`: a steady-state error up to about
    :math:`V_b / k_p`. A narrower band lets the noise on :math:`V_0` flip the compensation
    between :math:`\pm\mu/A` every sample at rest. So the bands are the configured minima
    (``command_band`` = 1e-5 V, ``velocity_band`` = 1e-3 rad/s: a steady-state error of
    6e-6 rad on exact data), widened to three standard deviations of the noise the estimate
    reports: of the position in the error (``noise_std``, or the averaged position's
    ``position_std``) times kp for the command band, of the velocity (``velocity_std``) for
    the velocity band. With 1e-3 rad encoder noise and the measured position the command
    band is about 5 mV, a steady-state error of about 3 mrad.

    ``position_source`` 'estimate' is a departure from the paper, which feeds the measured
    position to the PD. At rest the estimator averages the position over the samples since
    the stop (``position_std`` = ``noise_std / sqrt(n)``) and reports its velocity as the
    model's exact 0 (``velocity_std`` 0), so the command band at rest shrinks to three
    deviations of ``kp`` times the averaged position, and the motor breaks away towards the
    target as soon as that mean says it is off. On the paper's noisy scenario the error at
    rest settles inside the 1 mrad noise, and with the measured position above twice the
    noise (``tests/test_closed_loop_core.py``,
    ``test_paper_noise_tracking_error_settles_within_the_noise``). While the motor moves the
    estimate's position is the measurement itself, so the law is the paper's there.

    ``refine_tolerance`` is a departure too. With a PD and Coulomb compensation the motor at
    rest stays stuck while the under-compensated friction exceeds the PD command: a latched
    mu that is low by d mu leaves a dead zone of d mu / (A kp) = d mu / a^2 around the
    target (1 mrad per 0.3 % of the paper's mu with a = 10). The estimator only changes a
    ready estimate for a more precise, consistent one (a changed motor drops ``ready``
    first), so following those refinements is safe; the tolerance keeps a single wild
    estimate on the topic from retuning the loop. On the quantized scenario (63 urad a count:
    2000 counts per motor revolution behind the gear n = 50) a mu latched 0.1 % low leaves a
    dead zone of 0.35 mrad, five to six counts; following the refinements closes it as mu
    converges.

    ``chatter_samples`` is a departure as well. The initial gains are designed for A0, so
    their sampled velocity loop has the gain A kv0 h: 1.2 for the paper's motor with a = 10
    at 1 kHz, 12 for a motor four times stronger (A = 250, B = 40, which needs a > 20; a =
    25 gives kv0 = 49 V s/rad). There the command swings from rail to rail every sample, the
    motor reverses every sample, and the identification (one friction sign per window)
    waits. A command that swings between the rails (alternate signs, each at least half the
    limit) for ``chatter_samples`` samples in a row is that instability; halving kv0 (and kp0
    with its square root, which keeps the damping) each time it is seen ends it: the same
    motor then switches within 0.15 s, and without the cut after 0.3 s or not within the
    second (``tests/test_closed_loop_core.py``,
    ``test_a_stronger_motor_stops_the_rail_to_rail_chatter_and_switches_early``). The
    paper's scenarios never meet it (noise-free the command sits on +10 V, with noise the
    velocity budget limits kv first). The cut gains stay until :meth:`reset`, also after a
    fallback.

    ``sign_policy`` goes beyond the paper, which assumes A > 0. With A < 0 the initial
    loop is positive feedback: on the paper's motor it holds +10 V while the motor
    accelerates backwards at about 576 rad/s^2 (12 turns in 2 s). The estimator cannot
    give the sign in time: a constant voltage leaves A unidentifiable (only A V - mu is
    seen), so on the reversed paper motor its running A takes either sign, with deviations
    far larger than itself, for as long as the loop holds the rail. The direction of the
    first motion can: friction only opposes motion, so from rest under voltages of one sign
    the motor moves in the direction of sign(A V)
    (:class:`~adaptive_pd.safety.SafetyMonitor`). It is decided once the position has moved
    by ``first_motion_distance`` (5 mrad by default) or eight noise deviations, whichever is
    larger: about 5 ms into the reversed paper run. In the plant's mirrored voltage u =
    sign(A) V the model is the paper's with \|A\|, so the law is computed for u with \|A\|
    and the command is sign(A) u: the gains, the Coulomb compensation mu/\|A\| and the offset
    c/\|A\| follow the sign.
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
        1e-5, 'Least band of the command at standstill (kp e + kv times the reference '
        'velocity) in the compensation sign, widened to three deviations of the position '
        'noise on it; 0 is the plain sign', 'V', lower=0.0)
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
        'a latched fault, the first motion braked (the opposite command for as long as it '
        "lasted), then 0 V; 'adapt', the gains are negated and the loop goes on",
        constraints="'stop' or 'adapt'")
    breakaway_ramp_time: float = parameter(
        0.1, 'Once switched, while the motor is stuck away from the target the compensation '
        'grows by mu/A in this time until the motor breaks away (static friction above '
        'Coulomb: with 0.1 s a breakaway of 1.3 mu is overcome 0.03 s after the motor is '
        'found stuck); 0 disables', 's', lower=0.0)
    breakaway_max_ratio: float = parameter(
        2.0, 'Largest static over Coulomb friction the breakaway compensation overcomes: it '
        'adds at most (breakaway_max_ratio - 1) mu/A, and no more than the safety '
        "monitor's motion_breakaway_ratio allows while its motion check is on",
        'dimensionless', lower=1.0)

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
