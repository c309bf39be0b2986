r"""Adaptive pole-placement PD position control law with Coulomb friction compensation.

Pure Python (``math`` and the pure cores of this package), no ROS imports: the node adapts
it to rclpy, the tests and the benchmarks call it directly with synthetic time.
:class:`AdaptivePD` holds the law's state (the active gains, the switch to the identified
ones, the learnt sign of the plant, the safety monitor); the gain design and the friction
sign are in :mod:`adaptive_pd.law`, the rules of the switch in :mod:`adaptive_pd.switching`,
the parameters in :mod:`adaptive_pd.control_parameters`, the estimate it reads and the state
it reports in :mod:`adaptive_pd.signals`.

Model (paper eq. 4, scaled form):

.. math:: \ddot\theta + B \dot\theta + \mu\,\mathrm{sign}(\dot\theta) = A V,

with the amplifier voltage :math:`V` in V clamped to :math:`\pm` ``voltage_limit``,
:math:`A` in rad/(V s^2), :math:`B` in 1/s and :math:`\mu` in rad/s^2. The paper's motor has
A = 61.13, B = 15.15, mu = 34.74.
"""

from dataclasses import fields, replace
import math
from typing import Optional, Tuple

from .breakaway import BreakawayCompensation
from .control_parameters import AdaptivePDParameters
from .fault import Fault
from .law import clip, compensation_sign
from .noise_bands import (
    breakaway_position_band, budget_gains, compensation_bands, error_position)
from .reference import BezierReference
from .safety import SafetyMonitor
from .safety_settings import SafetySettings
from .signals import ControllerState, EstimateLike, ReferenceLike, snapshot
from .switching import identified_model, refines

__all__ = ['AdaptivePD']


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
        Least band of the command at standstill in the compensation sign, V. Default 1e-5.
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
    the sign of the velocity when moving, at standstill the sign of the command the law
    gives a motor at standstill, :math:`V_0 = k_p e + k_v \dot\theta^*` (the direction of
    breakaway, eq. 48's sign(V) at :math:`\dot\theta = 0`), blended continuously in
    between. At standstill the motor then breaks away as soon as :math:`|V_0|` leaves its
    band, with net acceleration :math:`A V_{pd}`, as if there were no friction. The
    velocity estimate enters the blend once, as the evidence of motion: taking the
    standstill direction from :math:`V_{pd}` (with :math:`-k_v \hat{\dot\theta}` in it)
    and its band from the velocity's noise would count that evidence against itself, and a
    velocity estimate that overshoots a slow motion would under-compensate the moving motor
    and stop it (docs/derivation.md, section 11). Departures from the paper:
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
    encoder) with the voltage applied since the previous sample: the drive's report
    (``update``'s ``applied_voltage``) when given, else the previous command. A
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
        breakaway_ramp_time: float = 0.1,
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
        # The boost stays below the static friction at which the monitor's motion check
        # takes a motor that does not move for a dead encoder (adaptive_pd.breakaway).
        limits = self._monitor.settings
        max_ratio = self._parameters.breakaway_max_ratio
        if limits.enabled and limits.motion_check:
            max_ratio = min(max_ratio, limits.motion_breakaway_ratio)
        self._breakaway = (
            BreakawayCompensation(self._parameters.breakaway_ramp_time, max_ratio)
            if self._parameters.breakaway_ramp_time > 0.0 else None)
        # The state of the last update: the object once built (None until read), and its
        # fields in ControllerState's order.
        self._state: Optional[ControllerState] = None
        self._law_values: Tuple[object, ...] = ()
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
        if self._state is None:
            self._state = snapshot(self._law_values)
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
        # The brake of a sign fault: until when [s], and its voltage [V].
        self._brake_until = -math.inf
        self._brake_voltage = 0.0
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
        self._voltage = 0.0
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
        self._state = self._with_mode(self.state)

    def update(self, t: float, position: float, estimate: Optional[EstimateLike],
               applied_voltage: Optional[float] = None) -> float:
        """Compute the voltage to apply from ``t`` on.

        Parameters
        ----------
        t : float
            Time of the sample, s.
        position : float
            Measured position theta(t), rad.
        estimate : EstimateLike or None
            Latest estimator output; None when there is none or it is stale.
        applied_voltage : float, optional
            The voltage the drive reports it applied over the interval that ends at this
            sample, V. The safety checks take it when it is finite; else the previous
            command. In real time a late or dropped command leaves the drive's voltage
            different from the previous command.

        Returns
        -------
        float
            Voltage command, V, finite and within +-voltage_limit; 0 V while a safety fault
            is latched.
        """
        t = float(t)
        position = float(position)
        monitor = self._monitor
        if monitor.fault is not None:
            return self._stopped(t, position)
        if not math.isfinite(t):
            return self._hold(t, f't = {t!r} s is non-finite')
        if not math.isfinite(position):
            return self._hold(t, f'position = {position!r} rad is non-finite')
        reference_position, reference_velocity = self._reference(t)
        reference_position, reference_velocity = float(reference_position), float(
            reference_velocity)
        if not (math.isfinite(reference_position) and math.isfinite(reference_velocity)):
            return self._hold(
                t, f'reference ({reference_position!r} rad, {reference_velocity!r} rad/s) is '
                'non-finite')
        applied = self._voltage
        if applied_voltage is not None and math.isfinite(applied_voltage):
            applied = float(applied_voltage)
        if monitor.check(t, position, reference_position, applied, estimate) is None:
            self._learn_sign(t, estimate)
        if monitor.fault is not None:
            return self._stopped(t, position)

        parameters = self._parameters
        velocity = self._process_estimate(estimate)
        measured_position = position
        position, position_noise = error_position(
            measured_position, estimate, parameters.position_source)
        error = reference_position - position
        kp, kv = self._kp, self._kv
        budget = parameters.velocity_noise_budget
        switched = self._switched
        if not switched and budget > 0.0:
            kp, kv = budget_gains(kp, kv, self._kp0, self._kv0, estimate, budget,
                                  parameters.kp_budget_power)
        pd_voltage = kp * error + kv * (reference_velocity - velocity)
        compensation_on = switched and parameters.compensation
        compensation_voltage = breakaway_voltage = 0.0
        if compensation_on:
            # The direction to break away in is the law's command at standstill (velocity
            # 0): the velocity estimate must not enter it (adaptive_pd.law).
            velocity_band, standstill_band = compensation_bands(
                estimate, kp, position_noise, parameters.velocity_band,
                parameters.command_band)
            compensation_voltage = self._compensation_scale * compensation_sign(
                velocity, kp * error + kv * reference_velocity, velocity_band,
                standstill_band) + self._offset_voltage
            if self._breakaway is not None:
                noise_std = float(getattr(estimate, 'noise_std', math.nan))
                breakaway_voltage = self._breakaway.update(
                    t, measured_position, noise_std, kp * error,
                    breakaway_position_band(kp, noise_std, parameters.command_band),
                    self._compensation_scale, self._model_A, parameters.a,
                    breakaway_position_band(kp, position_noise, parameters.command_band))
                # At rest at the target, or braking a hop: no friction to cancel.
                if self._breakaway.withholds_compensation:
                    breakaway_voltage = self._offset_voltage - compensation_voltage
                compensation_voltage += breakaway_voltage
        # The law is the paper's for the mirrored voltage u = sign(A) V (see sign_policy).
        sign = self._sign
        pd_voltage *= sign
        compensation_voltage *= sign
        unsaturated = pd_voltage + compensation_voltage
        if math.isnan(unsaturated):
            return self._hold(t, 'command is NaN (overflow of the PD terms)')
        limit = parameters.voltage_limit
        voltage = clip(unsaturated, -limit, limit)
        if not switched:
            self._watch_rails(voltage, limit)
        # The fields of the state, in ControllerState's order; the object is built when read
        # (:attr:`state`). The mode fields are those _with_mode gives, with the gains actually
        # used (the noise budget may lower them before the switch).
        self._law_values = (
            t, reference_position, reference_velocity, position, velocity, error, sign * kp,
            sign * kv, self._model_A, self._model_B, self._model_mu, pd_voltage,
            compensation_voltage, compensation_on, switched, self._switch_count,
            self._reason, unsaturated, voltage, abs(unsaturated) > limit, False, '',
            measured_position, sign, '', breakaway_voltage)
        self._state = None
        self._voltage = voltage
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
            brake_voltage, brake_time = (
                self._monitor.first_motion_brake if source == 'first motion' else (0.0, 0.0))
            self._brake_until = t + brake_time
            self._brake_voltage = brake_voltage
            self._monitor.latch(Fault('sign', t, (
                f'the motor turns opposite to the command: A < 0 ({detail}); swap the motor '
                "leads or the encoder's direction, or set sign_policy 'adapt'; braked with "
                f'{brake_voltage:+.3g} V for {brake_time:.3g} s, then 0 V'),
                (('sign', sign), ('brake_voltage', brake_voltage),
                 ('brake_time', brake_time))))
            return
        self._fall_back()
        self._sign = sign
        self._model_A = sign * self._parameters.A0
        self._reason = (
            f'plant sign: A {"<" if sign < 0.0 else ">"} 0 ({detail}): gains '
            f'{"negated" if sign < 0.0 else "positive"}')

    def _stopped(self, t: float, position: float) -> float:
        """0 V under a latched fault (after the brake of a sign fault); the state says why.

        A sign fault found from the first motion brakes first: the opposite of the largest
        command of that motion, for as long as it lasted
        (:attr:`~adaptive_pd.safety.SafetyMonitor.first_motion_brake`), which stops the
        motor at least as fast as it started; at 0 V at once it would coast against its
        friction alone (70 mrad on the reversed paper motor, against 13 mrad braked).
        """
        fault = self._monitor.fault
        previous = self.state
        voltage = self._brake_voltage if math.isfinite(t) and t < self._brake_until else 0.0
        limit = self._parameters.voltage_limit
        voltage = clip(voltage, -limit, limit)
        self._voltage = voltage
        self._state = replace(
            previous, t=t if math.isfinite(t) else previous.t,
            measured_position=position if math.isfinite(position) else
            previous.measured_position, pd_voltage=0.0, compensation_voltage=0.0,
            voltage_unsaturated=voltage, voltage=voltage, saturated=False, held=False,
            hold_reason='braking' if voltage != 0.0 else '',
            fault=fault.reason if fault is not None else '')
        return voltage

    def _watch_rails(self, voltage: float, limit: float) -> None:
        """Cut the initial gains after ``chatter_samples`` commands swinging rail to rail.

        A swing is a change of sign between two commands that are both at least half the
        limit: the unstable velocity loop does not always reach the far rail.
        """
        needed = self._parameters.chatter_samples
        previous = self._voltage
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

    def _process_estimate(self, estimate: Optional[EstimateLike]) -> float:
        """Run the switching logic; return the velocity the law uses, rad/s."""
        if estimate is None:
            if self._fall_back():
                self._reason = 'fallback: no estimate'
            return 0.0
        A, B, mu = float(estimate.A), float(estimate.B), float(estimate.mu)
        velocity = float(estimate.velocity)
        velocity_finite = math.isfinite(velocity)
        if not velocity_finite:
            velocity = 0.0
        if not bool(estimate.ready):
            if self._fall_back():
                self._reason = 'fallback: estimator not ready'
            return velocity
        if not (math.isfinite(A) and math.isfinite(B) and math.isfinite(mu)
                and velocity_finite):
            name, value = next(
                (name, value) for name, value in (
                    ('A', A), ('B', B), ('mu', mu), ('velocity', float(estimate.velocity)))
                if not math.isfinite(value))
            text = f'estimate non-finite ({name} = {value!r})'
            self._reason = (
                'fallback: ' if self._fall_back() else 'refused identified gains: ') + text
            return velocity
        offset = float(getattr(estimate, 'c', 0.0))
        offset = offset if math.isfinite(offset) else 0.0
        if not self._switched:
            self._switch(A, B, mu, offset)
        elif refines(self._parameters.refine_tolerance, (
                self._model_A, self._model_B, self._model_mu, self._model_c),
                A, B, mu, offset):
            self._switch(A, B, mu, offset, refinement=True)
        return velocity

    def _switch(self, A: float, B: float, mu: float, offset: float = 0.0,
                refinement: bool = False) -> None:
        """Latch gains and compensation from an identified A, B, mu, or record a refusal.

        ``offset`` is the estimator's constant friction offset c (rad/s^2, 0 unless it
        identifies one): the compensation adds c/A to cancel it. A ``refinement`` replaces
        the latched values without counting a switch; one that gives no valid gains is
        ignored (the latched ones stay).
        """
        model = identified_model(self._parameters.a, self._sign, A, B, mu)
        if isinstance(model, str):
            if not refinement:
                self._reason = f'refused identified gains: {model}'
            return
        kp, kv, model_mu, scale = model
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
        previous = self.state
        self._state = replace(
            previous, t=t if math.isfinite(t) else previous.t, held=True, hold_reason=why)
        return previous.voltage
