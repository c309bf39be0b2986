"""Tests of the motor model against closed forms and an independent ODE solver.

Two references, neither sharing code with ``dc_motor_sim.motor``:

- ``_exact_reference`` evaluates the piecewise closed form in ``decimal`` arithmetic with 50
  digits, written in the steady-state form ``v(t) = v_inf + (v0 - v_inf) exp(-B t)`` rather
  than the form the model uses, with the zero crossings from a logarithm of that form.
- ``_ode_reference`` integrates the ODE with ``scipy.integrate.solve_ivp`` (DOP853, rtol
  1e-12) and locates the zero crossings with terminal events.
"""

from __future__ import annotations

import dataclasses
from decimal import Decimal, localcontext
import math
import re
import subprocess
import sys
from typing import Callable, Sequence

from dc_motor_sim import DCMotor, MotorParameters
from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.integrate import solve_ivp

TABLE_1 = MotorParameters()
# Other motors, to exercise the limits of the integration formulas.
MOTORS = {
    'table1': TABLE_1,
    'no_coulomb': MotorParameters(A=61.13, B=15.15, mu=0.0),
    'no_viscous': MotorParameters(A=61.13, B=0.0, mu=34.74),
    'tiny_viscous': MotorParameters(A=20.0, B=1e-9, mu=5.0),
    'fast_pole': MotorParameters(A=2000.0, B=700.0, mu=100.0, voltage_limit=24.0),
    'double_integrator': MotorParameters(A=3.0, B=0.0, mu=0.0, voltage_limit=1.0),
}
# Held commands for the references: (voltage [V], duration [s]).
Schedule = Sequence[tuple[float, float]]
# Position error allowed against a reference after 1 s [rad] (the brief's target).
REFERENCE_TOL = 1e-9
PROPERTY_SETTINGS = settings(max_examples=150, deadline=None)


def _breakaway_voltage(params: MotorParameters) -> float:
    """Largest voltage [V] with A V <= mu in floating point: the edge of stiction."""
    voltage = params.mu / params.A
    while params.A * voltage > params.mu:
        voltage = math.nextafter(voltage, 0.0)
    while params.A * math.nextafter(voltage, math.inf) <= params.mu:
        voltage = math.nextafter(voltage, math.inf)
    return voltage


def _exact_reference(schedule: Schedule, position: float = 0.0, velocity: float = 0.0,
                     params: MotorParameters = TABLE_1) -> tuple[float, float]:
    """Position [rad] and velocity [rad/s] after a schedule, from the closed form in decimal.

    Each held command is split where the velocity reaches zero; at rest the motor sticks while
    |A V| <= mu and otherwise starts in the direction of A V.
    """
    with localcontext() as ctx:
        ctx.prec = 50
        gain, viscous, friction = Decimal(params.A), Decimal(params.B), Decimal(params.mu)
        limit = Decimal(params.voltage_limit)
        x, v = Decimal(position), Decimal(velocity)
        zero = Decimal(0)
        for voltage, duration in schedule:
            drive = gain * min(max(Decimal(voltage), -limit), limit)
            left = Decimal(duration)
            while left > zero:
                if v == zero:
                    if abs(drive) <= friction:
                        break
                    sign = 1 if drive > zero else -1
                else:
                    sign = 1 if v > zero else -1
                accel = drive - friction * sign
                stop = None
                if accel * sign < zero:
                    if viscous == zero:
                        stop = -v / accel
                    else:
                        v_inf = accel / viscous
                        stop = ((v - v_inf) / -v_inf).ln() / viscous
                span = stop if stop is not None and stop < left else left
                if viscous == zero:
                    x, v = x + v * span + accel * span * span / 2, v + accel * span
                else:
                    v_inf = accel / viscous
                    decay = (-viscous * span).exp()
                    x = x + v_inf * span + (v - v_inf) * (1 - decay) / viscous
                    v = v_inf + (v - v_inf) * decay
                if span is stop:
                    v = zero
                left -= span
        return float(x), float(v)


def _ode_reference(schedule: Schedule, position: float = 0.0, velocity: float = 0.0,
                   params: MotorParameters = TABLE_1) -> tuple[float, float]:
    """Position [rad] and velocity [rad/s] after a schedule, from solve_ivp with events."""
    x, v = position, velocity
    for voltage, duration in schedule:
        drive = params.A * float(np.clip(voltage, -params.voltage_limit, params.voltage_limit))
        t = 0.0
        while t < duration:
            if v == 0.0:
                if abs(drive) <= params.mu:
                    break
                sign = math.copysign(1.0, drive)
            else:
                sign = math.copysign(1.0, v)

            def rhs(_t: float, y: np.ndarray, sign: float = sign) -> list[float]:
                return [y[1], drive - params.B * y[1] - params.mu * sign]

            def stopped(_t: float, y: np.ndarray) -> float:
                return float(y[1])

            setattr(stopped, 'terminal', True)
            setattr(stopped, 'direction', -sign)
            sol = solve_ivp(rhs, (t, duration), [x, v], method='DOP853', rtol=1e-12,
                            atol=1e-12, events=stopped)
            assert sol.success, sol.message
            if sol.status == 1:
                t = float(sol.t_events[0][0])
                x, v = float(sol.y_events[0][0][0]), 0.0
            else:
                t = duration
                x, v = float(sol.y[0, -1]), float(sol.y[1, -1])
    return x, v


def _run(motor: DCMotor, schedule: Schedule, dt: float) -> list[float]:
    """Step ``motor`` through a schedule at ``dt`` [s]; return the velocities after each step.

    Each duration must be a whole number of steps.
    """
    velocities = []
    for voltage, duration in schedule:
        steps = round(duration / dt)
        assert abs(steps * dt - duration) < 1e-12
        for _ in range(steps):
            motor.step(voltage, dt)
            velocities.append(motor.velocity)
    return velocities


def _step_for(motor: DCMotor, voltage: float, total: float, dt: float) -> None:
    """Step ``motor`` with a held ``voltage`` for ``total`` [s] in steps of ``dt`` [s].

    The last step is shorter when ``total`` is not a multiple of ``dt``.
    """
    steps = int(total / dt)
    for _ in range(steps):
        motor.step(voltage, dt)
    rest = total - steps * dt
    if rest > 1e-15:
        motor.step(voltage, rest)


# Parameters ---------------------------------------------------------------------------------

def test_defaults_are_table_1() -> None:
    assert (TABLE_1.A, TABLE_1.B, TABLE_1.mu, TABLE_1.voltage_limit) == (
        61.13, 15.15, 34.74, 10.0)


@pytest.mark.parametrize(
    ('field', 'value', 'allowed'),
    [
        ('A', 0.0, '!= 0'), ('A', -0.0, '!= 0'), ('A', math.nan, '!= 0'),
        ('A', math.inf, '!= 0'), ('A', -math.inf, '!= 0'),
        ('B', -1e-3, '>= 0'), ('B', math.nan, '>= 0'), ('B', math.inf, '>= 0'),
        ('mu', -34.74, '>= 0'), ('mu', math.nan, '>= 0'), ('mu', -math.inf, '>= 0'),
        ('voltage_limit', 0.0, '> 0'), ('voltage_limit', -10.0, '> 0'),
        ('voltage_limit', math.inf, '> 0'),
    ],
    ids=lambda case: str(case))
def test_motor_parameters_reject_out_of_range(field: str, value: float, allowed: str) -> None:
    pattern = rf'MotorParameters\.{field} = {re.escape(repr(value))} is out of range.*{allowed}'
    with pytest.raises(ValueError, match=pattern):
        MotorParameters(**{field: value})


@pytest.mark.parametrize('value', ['61.13', True, None, 1 + 2j],
                         ids=['str', 'bool', 'none', 'complex'])
def test_motor_parameters_reject_non_numbers(value: object) -> None:
    with pytest.raises(TypeError, match=r'MotorParameters\.A must be a real number'):
        MotorParameters(A=value)  # type: ignore[arg-type]


def test_motor_parameters_store_python_floats() -> None:
    params = MotorParameters(A=61, B=np.float64(15.15), mu=np.float32(0.5),  # type: ignore
                             voltage_limit=12)
    assert all(type(getattr(params, field.name)) is float
               for field in dataclasses.fields(params))
    assert params == MotorParameters(A=61.0, B=15.15, mu=float(np.float32(0.5)),
                                     voltage_limit=12.0)


def test_motor_parameters_are_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        TABLE_1.A = 1.0  # type: ignore[misc]


def test_from_physical_round_trips_table_1() -> None:
    k, n = 0.21, 50.0
    inertia = k / (n * TABLE_1.A)  # kg m^2
    nu = TABLE_1.B * inertia  # N m s/rad
    coulomb_torque = TABLE_1.mu * n * inertia  # N m at the motor shaft
    params = MotorParameters.from_physical(k=k, n=n, J=inertia, nu=nu,
                                           coulomb_torque=coulomb_torque)
    assert_allclose(inertia, 6.8706e-5, rtol=1e-4)
    assert_allclose([params.A, params.B, params.mu], [61.13, 15.15, 34.74], rtol=1e-14)
    assert params.voltage_limit == 10.0


def test_from_physical_formulas() -> None:
    params = MotorParameters.from_physical(k=2.0, n=4.0, J=0.5, nu=3.0, coulomb_torque=1.0,
                                           voltage_limit=24.0)
    assert (params.A, params.B, params.mu, params.voltage_limit) == (1.0, 6.0, 0.5, 24.0)


@pytest.mark.parametrize(
    ('argument', 'value'),
    [('k', 0.0), ('n', -50.0), ('J', 0.0), ('J', math.nan), ('nu', -1.0),
     ('coulomb_torque', -0.1), ('coulomb_torque', math.inf)],
    ids=lambda case: str(case))
def test_from_physical_rejects_bad_arguments(argument: str, value: float) -> None:
    arguments = {'k': 0.21, 'n': 50.0, 'J': 6.87e-5, 'nu': 1e-3, 'coulomb_torque': 0.1}
    arguments[argument] = value
    with pytest.raises(ValueError, match=rf'from_physical\.{argument} = .* out of range'):
        MotorParameters.from_physical(**arguments)


def test_from_physical_validates_voltage_limit() -> None:
    with pytest.raises(ValueError, match=r'voltage_limit = -1\.0'):
        MotorParameters.from_physical(k=0.21, n=50.0, J=6.87e-5, nu=0.0, coulomb_torque=0.0,
                                      voltage_limit=-1.0)


# Saturation and bad input -------------------------------------------------------------------

@pytest.mark.parametrize(
    ('command', 'applied'),
    [(20.0, 10.0), (-20.0, -10.0), (10.0, 10.0), (-10.0, -10.0), (3.3, 3.3), (0.0, 0.0),
     (1e300, 10.0)],
    ids=['above', 'below', 'at_upper', 'at_lower', 'inside', 'zero', 'huge'])
def test_saturation(command: float, applied: float) -> None:
    motor = DCMotor()
    assert motor.saturate(command) == applied
    assert motor.step(command, 1e-3) == applied
    clamped = DCMotor()
    clamped.step(applied, 1e-3)
    assert (motor.position, motor.velocity) == (clamped.position, clamped.velocity)


def test_saturation_follows_voltage_limit() -> None:
    motor = DCMotor(MotorParameters(voltage_limit=24.0))
    assert motor.saturate(30.0) == 24.0
    assert motor.saturate(-30.0) == -24.0


@given(st.floats(allow_nan=False, allow_infinity=False))
@PROPERTY_SETTINGS
def test_saturation_is_a_clamp(command: float) -> None:
    motor = DCMotor()
    applied = motor.saturate(command)
    assert abs(applied) <= TABLE_1.voltage_limit
    assert motor.saturate(applied) == applied
    if abs(command) <= TABLE_1.voltage_limit:
        assert applied == command


@pytest.mark.parametrize('voltage', [math.nan, math.inf, -math.inf], ids=['nan', 'inf', '-inf'])
def test_non_finite_voltage_raises_and_keeps_state(voltage: float) -> None:
    motor = DCMotor(position=0.5, velocity=2.0)
    with pytest.raises(ValueError, match=r'voltage must be finite \[V\], got'):
        motor.saturate(voltage)
    with pytest.raises(ValueError, match='voltage must be finite'):
        motor.step(voltage, 1e-3)
    with pytest.raises(ValueError, match='voltage must be finite'):
        motor.acceleration(voltage)
    assert (motor.position, motor.velocity) == (0.5, 2.0)


@pytest.mark.parametrize('dt', [0.0, -1e-3, math.nan, math.inf, -math.inf],
                         ids=['zero', 'negative', 'nan', 'inf', '-inf'])
def test_bad_dt_raises_and_keeps_state(dt: float) -> None:
    motor = DCMotor(position=0.5, velocity=2.0)
    with pytest.raises(ValueError, match=r'dt must be finite and > 0 \[s\], got'):
        motor.step(1.0, dt)
    assert (motor.position, motor.velocity) == (0.5, 2.0)


@pytest.mark.parametrize(('position', 'velocity', 'name'),
                         [(math.nan, 0.0, 'position'), (0.0, math.inf, 'velocity')],
                         ids=['position', 'velocity'])
def test_bad_state_raises(position: float, velocity: float, name: str) -> None:
    with pytest.raises(ValueError, match=f'{name} must be finite'):
        DCMotor(position=position, velocity=velocity)
    motor = DCMotor()
    with pytest.raises(ValueError, match=f'{name} must be finite'):
        motor.reset(position, velocity)


def test_params_must_be_motor_parameters() -> None:
    with pytest.raises(TypeError, match='params must be a MotorParameters'):
        DCMotor({'A': 1.0})  # type: ignore[arg-type]


def test_reset_and_negative_zero() -> None:
    motor = DCMotor(position=1.0, velocity=-0.0)
    assert math.copysign(1.0, motor.velocity) == 1.0
    motor.step(0.3, 1e-3)  # |A V| < mu: stuck
    assert (motor.position, motor.velocity) == (1.0, 0.0)
    motor.reset(2.0, 3.0)
    assert (motor.position, motor.velocity) == (2.0, 3.0)
    motor.reset()
    assert (motor.position, motor.velocity) == (0.0, 0.0)


def test_package_root_does_not_import_rclpy() -> None:
    code = ('import sys, dc_motor_sim; '
            "assert 'rclpy' not in sys.modules; "
            'print(sorted(dc_motor_sim.__all__))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == str(['DCMotor', 'Encoder', 'EncoderParameters',
                                         'MotorParameters', 'PlantOptions'])


# Closed-form responses ----------------------------------------------------------------------

def _step_response_from_rest(params: MotorParameters, voltage: float,
                             t: float) -> tuple[float, float]:
    """Position [rad] and velocity [rad/s] at ``t`` [s] from rest under a held voltage [V].

    Assumes |A V| > mu, so that the motor starts and never stops.
    """
    with localcontext() as ctx:
        ctx.prec = 50
        gain, viscous, friction = Decimal(params.A), Decimal(params.B), Decimal(params.mu)
        applied = min(max(Decimal(voltage), -Decimal(params.voltage_limit)),
                      Decimal(params.voltage_limit))
        accel = gain * applied - friction * (1 if applied > 0 else -1)
        time = Decimal(t)
        if viscous == 0:
            return float(accel * time * time / 2), float(accel * time)
        v_inf = accel / viscous
        decay = (-viscous * time).exp()
        return float(v_inf * time - v_inf * (1 - decay) / viscous), float(v_inf * (1 - decay))


@pytest.mark.parametrize('dt', [1e-3, 1e-4, 7.3e-4, 1.0 / 3.0e3, 1.0],
                         ids=['1ms', '0.1ms', 'odd_0.73ms', 'third_ms', 'one_step'])
@pytest.mark.parametrize(('motor_name', 'voltage'),
                         [('table1', 5.0), ('table1', -12.0), ('no_coulomb', 0.2),
                          ('no_viscous', 2.0), ('tiny_viscous', -3.0), ('fast_pole', 20.0),
                          ('double_integrator', 1.0)],
                         ids=['table1', 'table1_saturated_negative', 'no_coulomb',
                              'no_viscous', 'tiny_viscous', 'fast_pole', 'double_integrator'])
def test_step_response_from_rest(motor_name: str, voltage: float, dt: float) -> None:
    params = MOTORS[motor_name]
    motor = DCMotor(params)
    _step_for(motor, voltage, 1.0, dt)
    position, velocity = _step_response_from_rest(params, voltage, 1.0)
    assert_allclose(motor.position, position, rtol=0, atol=REFERENCE_TOL)
    assert_allclose(motor.velocity, velocity, rtol=0, atol=REFERENCE_TOL)


def _reversal_closed_form(params: MotorParameters, v0: float,
                          voltage: float) -> tuple[float, float, Callable[[float], float]]:
    """Stop time [s], stop position [rad] and position [rad] as a function of time [s].

    The motor starts at position 0 with velocity ``v0`` and a voltage [V] that reverses it
    (|A V| > mu, opposite to ``v0``). Written in plain float with the v_inf form; needs B > 0.
    """
    sign = math.copysign(1.0, v0)
    a1 = params.A * voltage - params.mu * sign
    a2 = params.A * voltage + params.mu * sign
    b = params.B
    v_inf1, v_inf2 = a1 / b, a2 / b
    stop_time = math.log((v0 - v_inf1) / -v_inf1) / b
    stop_position = v_inf1 * stop_time + (v0 - v_inf1) * (1.0 - math.exp(-b * stop_time)) / b

    def position(t: float) -> float:
        if t <= stop_time:
            return v_inf1 * t + (v0 - v_inf1) * (1.0 - math.exp(-b * t)) / b
        tau = t - stop_time
        return stop_position + v_inf2 * tau - v_inf2 * (1.0 - math.exp(-b * tau)) / b

    return stop_time, stop_position, position


REVERSALS = [(20.0, -5.0), (-20.0, 5.0), (3.0, -10.0), (50.0, -0.7)]
REVERSAL_IDS = ['positive_to_negative', 'negative_to_positive', 'slow_saturated',
                'fast_near_breakaway']


@pytest.mark.parametrize(('v0', 'voltage'), REVERSALS, ids=REVERSAL_IDS)
def test_reversal_stop_time(v0: float, voltage: float) -> None:
    stop_time, stop_position, _ = _reversal_closed_form(TABLE_1, v0, voltage)
    motor = DCMotor(velocity=v0)
    motor.step(voltage, stop_time)
    assert_allclose(motor.velocity, 0.0, atol=1e-12)
    assert_allclose(motor.position, stop_position, rtol=0, atol=1e-12)
    for offset, sign in [(-1e-6, 1.0), (1e-6, -1.0)]:
        motor = DCMotor(velocity=v0)
        motor.step(voltage, stop_time + offset)
        assert math.copysign(1.0, motor.velocity) == sign * math.copysign(1.0, v0)


@pytest.mark.parametrize('dt', [1e-3, 7.3e-4, 1.0], ids=['1ms', 'odd_0.73ms', 'one_step'])
@pytest.mark.parametrize(('v0', 'voltage'), REVERSALS, ids=REVERSAL_IDS)
def test_reversal_position_after_one_second(v0: float, voltage: float, dt: float) -> None:
    _, _, position = _reversal_closed_form(TABLE_1, v0, voltage)
    motor = DCMotor(velocity=v0)
    _step_for(motor, voltage, 1.0, dt)
    assert_allclose(motor.position, position(1.0), rtol=0, atol=REFERENCE_TOL)
    assert_allclose(motor.position, _exact_reference([(voltage, 1.0)], velocity=v0)[0],
                    rtol=0, atol=REFERENCE_TOL)


@pytest.mark.parametrize('dt', [1e-3, 7.3e-4, 1.0], ids=['1ms', 'odd_0.73ms', 'one_step'])
def test_reversal_without_viscous_friction(dt: float) -> None:
    params = MOTORS['no_viscous']
    v0, voltage = 20.0, -5.0
    braking = params.A * voltage - params.mu  # rad/s^2, while moving forward
    reversing = params.A * voltage + params.mu  # rad/s^2, while moving backward
    stop_time = -v0 / braking
    position = v0 * stop_time / 2.0 + reversing * (1.0 - stop_time) ** 2 / 2.0
    motor = DCMotor(params, velocity=v0)
    _step_for(motor, voltage, 1.0, dt)
    assert_allclose(motor.position, position, rtol=0, atol=REFERENCE_TOL)
    assert_allclose(motor.velocity, reversing * (1.0 - stop_time), rtol=0, atol=REFERENCE_TOL)


def _random_schedule(seed: int, total_steps: int) -> list[float]:
    """Voltages [V], one per 1 ms step, held for random runs of 1 to 60 steps.

    A third of the runs are large (and may saturate), a third near the breakaway voltage of
    Table 1 (0.57 V) and a third zero, so that the motor reverses, sticks and breaks away.
    """
    rng = np.random.default_rng(seed)
    voltages: list[float] = []
    while len(voltages) < total_steps:
        kind = rng.integers(3)
        voltage = [rng.uniform(-14.0, 14.0), rng.uniform(-1.0, 1.0), 0.0][kind]
        voltages.extend([float(voltage)] * int(rng.integers(1, 61)))
    return voltages[:total_steps]


@pytest.mark.parametrize('seed', [1, 2, 3, 4])
@pytest.mark.parametrize('motor_name', ['table1', 'no_viscous', 'fast_pole'])
def test_random_held_sequence_against_exact_reference(motor_name: str, seed: int) -> None:
    params = MOTORS[motor_name]
    dt = 1e-3
    voltages = _random_schedule(seed, 1000)
    motor = DCMotor(params, velocity=5.0)
    velocities = _run(motor, [(voltage, dt) for voltage in voltages], dt)
    position, velocity = _exact_reference([(voltage, dt) for voltage in voltages],
                                          velocity=5.0, params=params)
    assert_allclose(motor.position, position, rtol=0, atol=REFERENCE_TOL)
    assert_allclose(motor.velocity, velocity, rtol=0, atol=REFERENCE_TOL)
    if params.B > 0.0:
        # Without viscous friction the motor gets too fast to stop often within 1 s.
        signs = np.sign(velocities)
        moving = signs[signs != 0.0]
        assert np.any(moving[1:] != moving[:-1]), 'the schedule should reverse the motor'
        assert np.any(signs == 0.0), 'the schedule should make the motor stick'


@pytest.mark.parametrize('seed', [11, 12])
def test_random_held_sequence_against_solve_ivp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dt = 1e-3
    # 40 holds of 25 ms, in random order: large voltages, voltages near breakaway, and zero.
    draws = [lambda: rng.uniform(-14.0, 14.0), lambda: rng.uniform(-1.0, 1.0), lambda: 0.0]
    schedule = [(float(draws[kind % 3]()), 0.025) for kind in rng.permutation(40)]
    motor = DCMotor(velocity=-8.0)
    velocities = _run(motor, schedule, dt)
    position, velocity = _ode_reference(schedule, velocity=-8.0)
    assert_allclose(motor.position, position, rtol=0, atol=REFERENCE_TOL)
    assert_allclose(motor.velocity, velocity, rtol=0, atol=REFERENCE_TOL)
    assert 0.0 in velocities


def test_references_agree_with_each_other() -> None:
    schedule = [(-5.0, 0.13), (0.0, 0.2), (0.5, 0.1), (9.0, 0.07), (-0.4, 0.5)]
    assert_allclose(_exact_reference(schedule, velocity=3.0),
                    _ode_reference(schedule, velocity=3.0), rtol=0, atol=1e-10)


# Stiction -----------------------------------------------------------------------------------

@pytest.mark.parametrize('fraction', [0.0, 0.5, -0.5, 0.999, -0.999, 1.0, -1.0],
                         ids=['zero', 'half', '-half', 'just_below', '-just_below', 'edge',
                              '-edge'])
@pytest.mark.parametrize('motor_name', ['table1', 'no_viscous', 'fast_pole'])
def test_at_rest_below_breakaway_stays_exactly(motor_name: str, fraction: float) -> None:
    params = MOTORS[motor_name]
    voltage = fraction * _breakaway_voltage(params)
    motor = DCMotor(params, position=0.25)
    for _ in range(5000):
        motor.step(voltage, 1e-3)
        assert motor.position == 0.25
        assert motor.velocity == 0.0
    assert motor.acceleration(voltage) == 0.0
    motor.step(voltage, 100.0)
    assert (motor.position, motor.velocity) == (0.25, 0.0)


@given(position=st.floats(-1e3, 1e3), fraction=st.floats(-1.0, 1.0),
       dt=st.floats(1e-6, 10.0))
@PROPERTY_SETTINGS
def test_stiction_holds_for_any_step(position: float, fraction: float, dt: float) -> None:
    motor = DCMotor(position=position)
    motor.step(fraction * _breakaway_voltage(TABLE_1), dt)
    assert (motor.position, motor.velocity) == (position, 0.0)


@pytest.mark.parametrize('sign', [1.0, -1.0], ids=['positive', 'negative'])
@pytest.mark.parametrize('factor', [1.001, 1.5], ids=['just_above', 'well_above'])
def test_breakaway_above_threshold(sign: float, factor: float) -> None:
    voltage = sign * factor * TABLE_1.mu / TABLE_1.A
    motor = DCMotor()
    assert_allclose(motor.acceleration(voltage), TABLE_1.A * voltage - sign * TABLE_1.mu,
                    rtol=1e-14)
    motor.step(voltage, 1e-3)
    assert math.copysign(1.0, motor.velocity) == sign
    position, velocity = _step_response_from_rest(TABLE_1, voltage, 1e-3)
    assert_allclose([motor.position, motor.velocity], [position, velocity], rtol=1e-12,
                    atol=1e-18)


def test_breakaway_at_the_first_representable_voltage_above_the_edge() -> None:
    voltage = math.nextafter(_breakaway_voltage(TABLE_1), math.inf)
    motor = DCMotor()
    motor.step(voltage, 1e-3)
    assert motor.velocity > 0.0


@pytest.mark.parametrize(('v0', 'voltage'),
                         [(10.0, 0.0), (-10.0, 0.0), (10.0, 0.3), (10.0, -0.3), (0.05, 0.0),
                          (40.0, 0.5)],
                         ids=['positive_coast', 'negative_coast', 'weak_push',
                              'weak_brake', 'slow_coast', 'fast_weak_push'])
def test_decelerates_to_rest_and_sticks(v0: float, voltage: float) -> None:
    sign = math.copysign(1.0, v0)
    accel = TABLE_1.A * voltage - TABLE_1.mu * sign
    v_inf = accel / TABLE_1.B
    stop_time = math.log((v0 - v_inf) / -v_inf) / TABLE_1.B
    stop_position = (v_inf * stop_time
                     + (v0 - v_inf) * -math.expm1(-TABLE_1.B * stop_time) / TABLE_1.B)
    dt = 1e-3
    motor = DCMotor(velocity=v0)
    velocities = []
    for _ in range(2000):
        motor.step(voltage, dt)
        velocities.append(motor.velocity)
    moving_steps = int(np.count_nonzero(velocities))
    assert moving_steps == math.ceil(stop_time / dt) - 1
    assert all(velocity * sign > 0.0 for velocity in velocities[:moving_steps])
    assert all(velocity == 0.0 for velocity in velocities[moving_steps:])
    assert_allclose(motor.position, stop_position, rtol=0, atol=1e-12)
    resting = motor.position
    for _ in range(1000):
        motor.step(voltage, dt)
    assert (motor.position, motor.velocity) == (resting, 0.0)


def test_drive_equal_to_friction_sticks() -> None:
    params = MotorParameters(A=2.0, B=1.0, mu=1.0)  # A V == mu exactly at V = 0.5
    motor = DCMotor(params)
    for voltage in [0.5, -0.5]:
        motor.step(voltage, 1.0)
        assert (motor.position, motor.velocity) == (0.0, 0.0)
        assert motor.acceleration(voltage) == 0.0
    motor.step(math.nextafter(0.5, 1.0), 1.0)
    assert motor.velocity > 0.0


@given(speed=st.floats(1e-3, 100.0), sign=st.sampled_from([1.0, -1.0]),
       voltage_fraction=st.floats(-0.9, 0.9), ulps=st.integers(-8, 8))
@PROPERTY_SETTINGS
def test_a_step_ending_at_the_stop_never_overshoots(speed: float, sign: float,
                                                    voltage_fraction: float,
                                                    ulps: int) -> None:
    voltage = voltage_fraction * _breakaway_voltage(TABLE_1)
    braking = TABLE_1.mu - sign * TABLE_1.A * voltage  # rad/s^2, > 0
    stop_time = math.log1p(TABLE_1.B * speed / braking) / TABLE_1.B
    dt = stop_time * (1.0 + ulps * sys.float_info.epsilon)
    motor = DCMotor(velocity=sign * speed)
    motor.step(voltage, dt)
    assert motor.velocity * sign >= 0.0
    assert_allclose(motor.velocity, 0.0, atol=1e-12)
    motor.step(voltage, 1e-3)
    assert motor.velocity == 0.0


def test_without_coulomb_friction_the_motor_never_stops() -> None:
    motor = DCMotor(MOTORS['no_coulomb'], velocity=1.0)
    _step_for(motor, 0.0, 1.0, 1e-3)
    assert_allclose(motor.velocity, math.exp(-15.15), rtol=1e-12)
    assert_allclose(motor.position, -math.expm1(-15.15) / 15.15, rtol=1e-12)


# Properties of the integration --------------------------------------------------------------

@pytest.mark.parametrize(('v0', 'voltage'),
                         [(0.0, 5.0), (0.0, 0.3), (2.0, -9.0), (0.06, 0.0), (-0.3, 10.0),
                          (30.0, 20.0)],
                         ids=['from_rest', 'stuck', 'reversal_in_step', 'stop_in_step',
                              'reversal_negative', 'saturated'])
def test_splitting_a_held_step_changes_nothing(v0: float, voltage: float) -> None:
    whole = DCMotor(position=1.0, velocity=v0)
    whole.step(voltage, 1e-3)
    split = DCMotor(position=1.0, velocity=v0)
    for _ in range(10):
        split.step(voltage, 1e-4)
    assert_allclose([split.position, split.velocity], [whole.position, whole.velocity],
                    rtol=0, atol=1e-12)


@given(position=st.floats(-10.0, 10.0),
       velocity=st.one_of(st.just(0.0), st.floats(-60.0, 60.0)),
       voltage=st.floats(-12.0, 12.0), dt=st.floats(1e-5, 1e-1),
       pieces=st.integers(2, 20), motor_name=st.sampled_from(sorted(MOTORS)))
@PROPERTY_SETTINGS
def test_split_invariance(position: float, velocity: float, voltage: float, dt: float,
                          pieces: int, motor_name: str) -> None:
    params = MOTORS[motor_name]
    whole = DCMotor(params, position, velocity)
    whole.step(voltage, dt)
    split = DCMotor(params, position, velocity)
    for _ in range(pieces):
        split.step(voltage, dt / pieces)
    assert_allclose([split.position, split.velocity], [whole.position, whole.velocity],
                    rtol=1e-13, atol=1e-12)


@given(position=st.floats(-10.0, 10.0), velocity=st.floats(-60.0, 60.0),
       voltage=st.floats(-20.0, 20.0), dt=st.floats(1e-6, 1.0))
@PROPERTY_SETTINGS
def test_odd_symmetry_is_exact(position: float, velocity: float, voltage: float,
                               dt: float) -> None:
    forward = DCMotor(position=position, velocity=velocity)
    mirrored = DCMotor(position=-position, velocity=-velocity)
    assert mirrored.step(-voltage, dt) == -forward.step(voltage, dt)
    assert (mirrored.position, mirrored.velocity) == (-forward.position, -forward.velocity)


@given(velocity=st.floats(-200.0, 200.0),
       voltages=st.lists(st.floats(-30.0, 30.0), min_size=1, max_size=30),
       dt=st.floats(1e-4, 0.2))
@PROPERTY_SETTINGS
def test_speed_stays_bounded(velocity: float, voltages: list[float], dt: float) -> None:
    # Within a segment v moves monotonically from v0 towards (A V - mu s) / B.
    bound = max(abs(velocity), (TABLE_1.A * TABLE_1.voltage_limit + TABLE_1.mu) / TABLE_1.B)
    motor = DCMotor(velocity=velocity)
    for voltage in voltages:
        motor.step(voltage, dt)
        assert abs(motor.velocity) <= bound * (1.0 + 1e-12)


def test_long_steps_reach_steady_state() -> None:
    motor = DCMotor(MOTORS['fast_pole'], velocity=-3.0)
    motor.step(24.0, 1e3)
    params = MOTORS['fast_pole']
    assert_allclose(motor.velocity, (params.A * 24.0 - params.mu) / params.B, rtol=1e-14)


# Acceleration -------------------------------------------------------------------------------

@pytest.mark.parametrize(('velocity', 'voltage', 'expected'),
                         [(2.0, 3.0, 61.13 * 3.0 - 15.15 * 2.0 - 34.74),
                          (-2.0, 3.0, 61.13 * 3.0 + 15.15 * 2.0 + 34.74),
                          (5.0, 20.0, 61.13 * 10.0 - 15.15 * 5.0 - 34.74),
                          (0.0, 0.5, 0.0),
                          (0.0, -2.0, -61.13 * 2.0 + 34.74),
                          (0.0, 0.0, 0.0)],
                         ids=['moving_positive', 'moving_negative', 'saturated',
                              'stuck', 'breaking_away', 'rest'])
def test_acceleration(velocity: float, voltage: float, expected: float) -> None:
    assert_allclose(DCMotor(velocity=velocity).acceleration(voltage), expected, rtol=1e-14)


@pytest.mark.parametrize(('velocity', 'voltage'), [(2.0, 3.0), (-20.0, 4.0), (0.0, -7.0)],
                         ids=['moving', 'braking', 'breaking_away'])
def test_acceleration_matches_the_trajectory(velocity: float, voltage: float) -> None:
    motor = DCMotor(velocity=velocity)
    accel = motor.acceleration(voltage)
    h = 1e-7  # s
    motor.step(voltage, h)
    # The difference quotient is off by about B h / 2 relative, from the viscous term.
    assert_allclose((motor.velocity - velocity) / h, accel, rtol=TABLE_1.B * h)


# Load change --------------------------------------------------------------------------------

def test_set_parameters_changes_the_load_at_the_next_step() -> None:
    heavy = MotorParameters(A=TABLE_1.A / 2.0, B=TABLE_1.B / 2.0, mu=TABLE_1.mu / 2.0)
    motor = DCMotor()
    _run(motor, [(3.0, 0.5)], 1e-3)
    before = (motor.position, motor.velocity)
    motor.set_parameters(heavy)
    assert motor.params is heavy
    assert (motor.position, motor.velocity) == before
    assert_allclose(motor.acceleration(3.0),
                    heavy.A * 3.0 - heavy.B * before[1] - heavy.mu, rtol=1e-14)
    _run(motor, [(3.0, 0.5)], 1e-3)
    reference = _exact_reference([(3.0, 0.5)], *before, params=heavy)
    assert_allclose([motor.position, motor.velocity], reference, rtol=0, atol=REFERENCE_TOL)


def test_set_parameters_can_release_a_stuck_motor() -> None:
    motor = DCMotor(position=1.0)
    motor.step(0.5, 1e-3)
    assert (motor.position, motor.velocity) == (1.0, 0.0)
    motor.set_parameters(dataclasses.replace(TABLE_1, mu=10.0))
    motor.step(0.5, 1e-3)
    assert motor.velocity > 0.0


def test_set_parameters_changes_the_saturation() -> None:
    motor = DCMotor()
    motor.set_parameters(dataclasses.replace(TABLE_1, voltage_limit=5.0))
    assert motor.step(8.0, 1e-3) == 5.0


def test_set_parameters_rejects_other_types() -> None:
    motor = DCMotor()
    with pytest.raises(TypeError, match='params must be a MotorParameters'):
        motor.set_parameters(None)  # type: ignore[arg-type]
    assert motor.params == TABLE_1
