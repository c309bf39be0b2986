r"""The memoryless parts of the control law: the pole-placement gains and the friction sign.

Pure Python (``math`` only), no ROS imports. :func:`pole_placement_gains` designs the PD
gains of the model (paper eqs. 43-46); :func:`compensation_sign` is the direction of the
Coulomb compensation (eqs. 47, 48). :class:`adaptive_pd.control.AdaptivePD` calls both.

Model (paper eq. 4, scaled form):

.. math:: \ddot\theta + B \dot\theta + \mu\,\mathrm{sign}(\dot\theta) = A V,

with the amplifier voltage :math:`V` in V clamped to :math:`\pm` ``voltage_limit``,
:math:`A` in rad/(V s^2), :math:`B` in 1/s and :math:`\mu` in rad/s^2. The paper's motor has
A = 61.13, B = 15.15, mu = 34.74.
"""

import math

__all__ = ['clip', 'compensation_sign', 'pole_placement_gains']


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


def clip(value: float, low: float, high: float) -> float:
    """Return ``min(max(value, low), high)``: the same float, NaN passed through alike.

    Written as the two comparisons that the builtins make: on two floats ``min`` and ``max``
    cost about ten times as much, and the law clips several values per update.
    """
    value = low if low > value else value
    return high if high < value else value


def _smooth_sign(value: float, band: float) -> float:
    """clip(value/band, -1, 1); the plain sign (0 at 0) when band == 0."""
    if band == 0.0:
        return 0.0 if value == 0.0 else math.copysign(1.0, value)
    ratio = value / band
    # clip(ratio, -1, 1) written out: twice per update, where a call costs as much.
    ratio = -1.0 if -1.0 > ratio else ratio
    return 1.0 if 1.0 < ratio else ratio


def compensation_sign(
    velocity: float, standstill_voltage: float, velocity_band: float, standstill_band: float
) -> float:
    r"""Direction of the Coulomb compensation, a continuous stand-in for sign in [-1, 1].

    Parameters
    ----------
    velocity : float
        Velocity estimate, rad/s.
    standstill_voltage : float
        The PD command of a motor at standstill, :math:`V_0 = k_p e + k_v \dot\theta^*`, V
        (its sign is the direction the law pushes a motor at rest).
    velocity_band : float
        Velocity below which the motor counts as at standstill, rad/s; >= 0 (0: plain sign).
    standstill_band : float
        Band of :math:`V_0` below which its sign counts as undecided, V; >= 0 (0: plain
        sign).

    Returns
    -------
    float
        :math:`\sigma = s_\omega + (1 - |s_\omega|)\, s_0` with
        :math:`s_\omega = \mathrm{clip}(\dot\theta / \omega_b, -1, 1)` and
        :math:`s_0 = \mathrm{clip}(V_0 / V_b, -1, 1)`; :math:`|\sigma| \le 1`.

    Notes
    -----
    Moving (:math:`|\dot\theta| \ge \omega_b`) it is the sign of the velocity (paper
    eq. 47); at standstill (:math:`\dot\theta = 0`) it is the saturated sign of the command
    there (eq. 48, the direction the motor will break away); in between it blends the two
    linearly: :math:`s_\omega` weighs the evidence of motion, :math:`1 - |s_\omega|` that of
    standstill. Under the second the velocity is 0, so the command is :math:`V_0`, and its
    noise is the position's alone: the velocity estimate is evidence of the first only. A
    :math:`V_0` taken as the whole PD command, :math:`V_0 - k_v \hat{\dot\theta}`, would
    let a velocity estimate that overshoots a slow motion weaken both terms at once and
    leave a moving motor under-compensated (docs/derivation.md, section 11). It is
    continuous and Lipschitz in both inputs
    (:math:`|\partial\sigma/\partial\dot\theta| \le 2/\omega_b`,
    :math:`|\partial\sigma/\partial V_0| \le 1/V_b`), so noise smaller than the bands
    cannot flip the compensation between :math:`\pm\mu/A` from one sample to the next, and it
    is memoryless, so it carries no state across a gain switch.
    """
    s_velocity = _smooth_sign(velocity, velocity_band)
    s_standstill = _smooth_sign(standstill_voltage, standstill_band)
    return s_velocity + (1.0 - abs(s_velocity)) * s_standstill
