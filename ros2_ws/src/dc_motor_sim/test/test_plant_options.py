"""Tests of the plants off the paper's model (``PlantOptions``) and of reversed wiring.

References, neither sharing code with ``dc_motor_sim.motor``:

- closed forms in ``decimal`` arithmetic with 50 digits (step responses, stop and breakaway
  times), written in other forms than the model's;
- ``_ode_reference``: ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-13) on the state
  (position, velocity, lagged drive), with terminal events for the stops and, at rest, for the
  drive reaching the breakaway friction.
"""

from __future__ import annotations

import dataclasses
from decimal import Decimal, localcontext
import math
import re
from typing import Sequence

from dc_motor_sim import DCMotor, MotorParameters, PlantOptions
from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest
from scipy.integrate import solve_ivp

TABLE_1 = MotorParameters()
# Held commands: (voltage [V], duration [s]).
Schedule = Sequence[tuple[float, float]]
# Position and velocity error allowed against a reference after 0.3-1 s [rad, rad/s]: the
# references agree with the model to about 1e-13 (measured); 1e-9 is the motor tests' bound.
REFERENCE_TOL = 1e-9
PROPERTY_SETTINGS = settings(max_examples=100, deadline=None)
# The issue-13 family at its extremes.
ALL_OPTIONS = {
    'lag_0.5ms': PlantOptions(electrical_lag=5e-4),
    'lag_0.05ms_friction': PlantOptions(electrical_lag=5e-5, breakaway_ratio=1.3,
                                        friction_asymmetry=0.25, offset=10.0),
    'lag_0.2ms_negative': PlantOptions(electrical_lag=2e-4, breakaway_ratio=1.3,
                                       friction_asymmetry=-0.25, offset=-20.0),
    'friction_only': PlantOptions(breakaway_ratio=1.3, friction_asymmetry=0.25, offset=5.0),
    'delay_and_lag': PlantOptions(command_delay=1, electrical_lag=2e-4),
}


def _ode_reference(schedule: Schedule, params: MotorParameters, options: PlantOptions,
                   position: float = 0.0, velocity: float = 0.0,
                   drive: float = 0.0) -> tuple[float, float, float]:
    """Position [rad], velocity [rad/s] and drive [rad/s^2] after a schedule, by solve_ivp.

    The commands of the schedule act as given (a command delay is the caller's shift).
    """
    tau, offset = options.electrical_lag, options.offset
    forward = params.mu * (1.0 + options.friction_asymmetry)
    backward = params.mu * (1.0 - options.friction_asymmetry)
    ratio = options.breakaway_ratio
    state = [position, velocity, drive]
    for voltage, duration in schedule:
        target = params.A * float(np.clip(voltage, -params.voltage_limit,
                                          params.voltage_limit))
        if tau == 0.0:
            state[2] = target

        def drive_rate(u: float, target: float = target) -> float:
            return (target - u) / tau if tau > 0.0 else 0.0

        t = 0.0
        while t < duration:
            if state[1] == 0.0:
                total = state[2] + offset
                if total > ratio * forward:
                    sign = 1.0
                elif total < -ratio * backward:
                    sign = -1.0
                elif tau == 0.0:
                    break
                else:
                    def rest(_t: float, y: np.ndarray) -> list[float]:
                        return [0.0, 0.0, drive_rate(y[2])]

                    def up(_t: float, y: np.ndarray) -> float:
                        return float(y[2] + offset - ratio * forward)

                    def down(_t: float, y: np.ndarray) -> float:
                        return float(y[2] + offset + ratio * backward)

                    for event, direction in ((up, 1.0), (down, -1.0)):
                        setattr(event, 'terminal', True)
                        setattr(event, 'direction', direction)
                    sol = solve_ivp(rest, (t, duration), state, method='DOP853', rtol=1e-13,
                                    atol=1e-14, events=[up, down])
                    assert sol.success, sol.message
                    if sol.status != 1:
                        state = [float(q) for q in sol.y[:, -1]]
                        break
                    hit = 0 if len(sol.t_events[0]) else 1
                    t = float(sol.t_events[hit][0])
                    state = [float(q) for q in sol.y_events[hit][0]]
                    state[1] = 0.0
                    sign = 1.0 if hit == 0 else -1.0
            else:
                sign = math.copysign(1.0, state[1])
            friction = forward if sign > 0.0 else backward

            def rhs(_t: float, y: np.ndarray, sign: float = sign,
                    friction: float = friction) -> list[float]:
                return [y[1], y[2] + offset - params.B * y[1] - friction * sign,
                        drive_rate(y[2])]

            def stopped(_t: float, y: np.ndarray) -> float:
                return float(y[1])

            setattr(stopped, 'terminal', True)
            setattr(stopped, 'direction', -sign)
            sol = solve_ivp(rhs, (t, duration), state, method='DOP853', rtol=1e-13,
                            atol=1e-14, events=stopped)
            assert sol.success, sol.message
            if sol.status == 1:
                t = float(sol.t_events[0][0])
                state = [float(q) for q in sol.y_events[0][0]]
                state[1] = 0.0
            else:
                state = [float(q) for q in sol.y[:, -1]]
                t = duration
    return state[0], state[1], state[2]


def _random_voltages(seed: int, steps: int, params: MotorParameters) -> list[float]:
    """Voltages [V], one per 1 ms step, held for 1 to 40 steps: large, near breakaway, zero."""
    rng = np.random.default_rng(seed)
    edge = 1.3 * params.mu / abs(params.A)
    voltages: list[float] = []
    while len(voltages) < steps:
        kind = rng.integers(3)
        voltage = [rng.uniform(-14.0, 14.0), rng.uniform(-1.5, 1.5) * edge, 0.0][kind]
        voltages.extend([float(voltage)] * int(rng.integers(1, 41)))
    return voltages[:steps]


def _run(motor: DCMotor, voltages: Sequence[float], dt: float = 1e-3) -> list[float]:
    """Step ``motor`` once per voltage; return the velocities after each step [rad/s]."""
    velocities = []
    for voltage in voltages:
        motor.step(voltage, dt)
        velocities.append(motor.velocity)
    return velocities


# Parameters ---------------------------------------------------------------------------------

def test_defaults_are_the_papers_model() -> None:
    options = PlantOptions()
    assert dataclasses.astuple(options) == (0.0, 0, 1.0, 0.0, 0.0)
    assert DCMotor().options == options


@pytest.mark.parametrize(
    ('field', 'value', 'error', 'pattern'),
    [
        ('electrical_lag', -1e-4, ValueError, '>= 0'),
        ('electrical_lag', math.nan, ValueError, '>= 0'),
        ('electrical_lag', math.inf, ValueError, '>= 0'),
        ('command_delay', -1, ValueError, '>= 0'),
        ('command_delay', 1.0, TypeError, 'must be an integer'),
        ('breakaway_ratio', 0.99, ValueError, '>= 1'),
        ('breakaway_ratio', math.nan, ValueError, '>= 1'),
        ('friction_asymmetry', -1.0, ValueError, '> -1'),
        ('friction_asymmetry', 1.0, ValueError, '< 1'),
        ('friction_asymmetry', math.nan, ValueError, '> -1'),
        ('offset', math.inf, ValueError, 'finite'),
        ('offset', '1', TypeError, 'must be a real number'),
    ],
    ids=lambda case: case.__name__ if isinstance(case, type) else str(case))
def test_plant_options_reject_bad_values(field: str, value: object, error: type,
                                         pattern: str) -> None:
    with pytest.raises(error, match=rf'PlantOptions\.{field}.*{re.escape(pattern)}'):
        PlantOptions(**{field: value})  # type: ignore[arg-type]


def test_options_must_be_plant_options() -> None:
    with pytest.raises(TypeError, match='options must be a PlantOptions'):
        DCMotor(options={'offset': 1.0})  # type: ignore[arg-type]


# Reversed wiring ----------------------------------------------------------------------------

def test_negative_gain_is_the_motor_under_the_opposite_voltage() -> None:
    reversed_wiring = DCMotor(dataclasses.replace(TABLE_1, A=-TABLE_1.A))
    normal = DCMotor()
    for voltage in _random_voltages(5, 1000, TABLE_1):
        assert reversed_wiring.step(voltage, 1e-3) == normal.saturate(voltage)
        normal.step(-voltage, 1e-3)
        assert (reversed_wiring.position, reversed_wiring.velocity) == (
            normal.position, normal.velocity)
    assert reversed_wiring.position != 0.0
    motor = DCMotor(dataclasses.replace(TABLE_1, A=-TABLE_1.A))
    motor.step(5.0, 1e-3)
    assert motor.velocity < 0.0


# Command delay ------------------------------------------------------------------------------

@pytest.mark.parametrize('delay', [1, 3])
def test_command_delay_shifts_the_commands(delay: int) -> None:
    voltages = _random_voltages(2, 600, TABLE_1)
    late = DCMotor(options=PlantOptions(command_delay=delay), velocity=2.0)
    shifted = DCMotor(velocity=2.0)
    for k, voltage in enumerate(voltages):
        assert late.step(voltage, 1e-3) == late.saturate(voltage)
        acting = voltages[k - delay] if k >= delay else 0.0
        assert late.acting_voltage == shifted.saturate(acting)
        shifted.step(acting, 1e-3)
        assert (late.position, late.velocity) == (shifted.position, shifted.velocity)


def test_reset_clears_the_delayed_commands() -> None:
    motor = DCMotor(options=PlantOptions(command_delay=2))
    motor.step(10.0, 1e-3)
    motor.reset()
    motor.step(-1.0, 1e-3)
    motor.step(-1.0, 1e-3)
    assert (motor.position, motor.velocity, motor.acting_voltage) == (0.0, 0.0, 0.0)


# Breakaway friction, asymmetry, offset (no lag: closed forms) --------------------------------

def _coast(v0: float, accel: float, viscous: float, t: float) -> tuple[float, float]:
    """Position and velocity [rad, rad/s] at ``t`` [s] under v' = accel - B v, in decimal."""
    with localcontext() as ctx:
        ctx.prec = 50
        a, b, time, v = Decimal(accel), Decimal(viscous), Decimal(t), Decimal(v0)
        v_inf = a / b
        decay = (-b * time).exp()
        return (float(v_inf * time + (v - v_inf) * (1 - decay) / b),
                float(v_inf + (v - v_inf) * decay))


def _stop_time(v0: float, accel: float, viscous: float) -> float:
    """Time [s] for v' = accel - B v to bring v0 to zero (accel opposing v0), in decimal."""
    with localcontext() as ctx:
        ctx.prec = 50
        a, b, v = Decimal(accel), Decimal(viscous), Decimal(v0)
        v_inf = a / b
        return float(((v - v_inf) / -v_inf).ln() / b)


@pytest.mark.parametrize('sign', [1.0, -1.0], ids=['forward', 'backward'])
def test_breakaway_friction_holds_the_motor_until_exceeded(sign: float) -> None:
    ratio = 1.3
    motor = DCMotor(options=PlantOptions(breakaway_ratio=ratio), position=0.5)
    breakaway = ratio * TABLE_1.mu / TABLE_1.A  # V
    for fraction in (0.5, 1.0, 1.2, 1.3 * (1.0 - 1e-12)):
        voltage = sign * fraction * TABLE_1.mu / TABLE_1.A
        motor.step(voltage, 1.0)
        assert (motor.position, motor.velocity) == (0.5, 0.0)
        assert motor.acceleration(voltage) == 0.0
    voltage = sign * breakaway * 1.01
    # Once moving, Coulomb friction (mu, not 1.3 mu) opposes the motion.
    accel = TABLE_1.A * voltage - sign * TABLE_1.mu
    assert_allclose(motor.acceleration(voltage), accel, rtol=1e-14)
    motor.step(voltage, 0.05)
    position, velocity = _coast(0.0, accel, TABLE_1.B, 0.05)
    assert_allclose([motor.position - 0.5, motor.velocity], [position, velocity], rtol=1e-13)


def test_a_stop_with_the_drive_between_coulomb_and_breakaway_sticks() -> None:
    """The symmetric model reverses the motor here; breakaway friction holds it."""
    voltage = -1.2 * TABLE_1.mu / TABLE_1.A  # reverse drive of 1.2 mu
    accel = TABLE_1.A * voltage - TABLE_1.mu
    stop = _stop_time(2.0, accel, TABLE_1.B)
    stop_position, _ = _coast(2.0, accel, TABLE_1.B, stop)
    held = DCMotor(velocity=2.0, options=PlantOptions(breakaway_ratio=1.3))
    held.step(voltage, 0.5)
    assert held.velocity == 0.0
    assert_allclose(held.position, stop_position, rtol=1e-13)
    paper = DCMotor(velocity=2.0)
    paper.step(voltage, 0.5)
    assert paper.velocity < 0.0


@pytest.mark.parametrize('asymmetry', [0.25, -0.25])
@pytest.mark.parametrize('v0', [3.0, -3.0], ids=['forward', 'backward'])
def test_asymmetric_coulomb_friction_stops_each_direction(asymmetry: float,
                                                          v0: float) -> None:
    friction = TABLE_1.mu * (1.0 + asymmetry if v0 > 0.0 else 1.0 - asymmetry)
    accel = -math.copysign(friction, v0)
    stop = _stop_time(v0, accel, TABLE_1.B)
    motor = DCMotor(velocity=v0, options=PlantOptions(friction_asymmetry=asymmetry))
    steps = _run(motor, [0.0] * 400)
    moving = int(np.count_nonzero(steps))
    assert moving == math.ceil(stop / 1e-3) - 1
    assert_allclose(motor.position, _coast(v0, accel, TABLE_1.B, stop)[0], rtol=1e-13)
    assert motor.velocity == 0.0


@pytest.mark.parametrize(('offset', 'moves'), [(30.0, False), (-40.0, True), (50.0, True)],
                         ids=['held_by_friction', 'backward', 'forward'])
def test_offset_moves_an_unpowered_motor_only_beyond_friction(offset: float,
                                                              moves: bool) -> None:
    motor = DCMotor(options=PlantOptions(offset=offset))
    motor.step(0.0, 0.2)
    if not moves:
        assert (motor.position, motor.velocity) == (0.0, 0.0)
        return
    accel = offset - math.copysign(TABLE_1.mu, offset)
    assert_allclose([motor.position, motor.velocity], _coast(0.0, accel, TABLE_1.B, 0.2),
                    rtol=1e-13)


def test_offset_shifts_the_drive_at_rest() -> None:
    motor = DCMotor(options=PlantOptions(offset=20.0))
    # A V + c = -54.74 + 20 = -34.74 = -mu: the edge, still at rest.
    voltage = -(TABLE_1.mu + 20.0) / TABLE_1.A
    motor.step(voltage * (1.0 - 1e-12), 1.0)
    assert motor.velocity == 0.0
    motor.step(voltage * (1.0 + 1e-9), 1e-3)
    assert motor.velocity < 0.0


# Electrical lag: closed forms ---------------------------------------------------------------

def _lag_step_response(target: float, viscous: float, tau: float,
                       t: float) -> tuple[float, float]:
    """Position, velocity [rad, rad/s] from rest, u(0) = 0, under A V = target, no friction.

    Partial fractions of target lambda / (s^2 (s + B) (s + lambda)), in decimal.
    """
    with localcontext() as ctx:
        ctx.prec = 50
        w, b, lam, time = Decimal(target), Decimal(viscous), 1 / Decimal(tau), Decimal(t)
        slow, fast = (-b * time).exp(), (-lam * time).exp()
        velocity = w * (1 / b - lam * slow / (b * (lam - b)) + fast / (lam - b))
        position = w * (time / b - lam * (1 - slow) / (b * b * (lam - b))
                        + (1 - fast) / (lam * (lam - b)))
        return float(position), float(velocity)


@pytest.mark.parametrize('tau', [5e-5, 2e-4, 5e-4, 0.02])
@pytest.mark.parametrize('dt', [1e-3, 1e-4, 0.25], ids=['1ms', '0.1ms', 'one_step'])
def test_lag_step_response_without_coulomb_friction(tau: float, dt: float) -> None:
    params = dataclasses.replace(TABLE_1, mu=0.0)
    motor = DCMotor(params, options=PlantOptions(electrical_lag=tau))
    for _ in range(round(0.25 / dt)):
        motor.step(3.0, dt)
    position, velocity = _lag_step_response(params.A * 3.0, params.B, tau, 0.25)
    assert_allclose([motor.position, motor.velocity], [position, velocity], rtol=1e-12)
    assert_allclose(motor.drive, params.A * 3.0 * -math.expm1(-0.25 / tau), rtol=1e-14)


@pytest.mark.parametrize('ratio', [1.0, 1.3])
def test_lag_breaks_away_when_the_rising_drive_crosses_breakaway(ratio: float) -> None:
    tau = 5e-4
    voltage = 2.0  # A V = 122 rad/s^2 > 1.3 mu = 45 rad/s^2
    target = TABLE_1.A * voltage
    breakaway = -tau * math.log1p(-ratio * TABLE_1.mu / target)  # s
    options = PlantOptions(electrical_lag=tau, breakaway_ratio=ratio)
    early = DCMotor(options=options)
    early.step(voltage, breakaway * (1.0 - 1e-9))
    assert (early.position, early.velocity) == (0.0, 0.0)
    late = DCMotor(options=options)
    late.step(voltage, breakaway * (1.0 + 1e-6))
    assert late.velocity > 0.0
    motor = DCMotor(options=options)
    motor.step(voltage, 0.01)
    reference = _ode_reference([(voltage, 0.01)], TABLE_1, options)
    assert_allclose([motor.position, motor.velocity, motor.drive], reference, rtol=1e-11,
                    atol=1e-13)


def test_lag_keeps_a_stopped_motor_at_rest_while_the_drive_decays() -> None:
    motor = DCMotor(velocity=0.5, options=PlantOptions(electrical_lag=5e-4))
    motor.step(0.3, 0.5)  # A V = 18 < mu: the motor stops and stays
    assert motor.velocity == 0.0
    resting = motor.position
    motor.step(-0.3, 0.5)
    assert (motor.position, motor.velocity) == (resting, 0.0)
    assert_allclose(motor.drive, -0.3 * TABLE_1.A, rtol=1e-12)


# Electrical lag and everything together: against solve_ivp ----------------------------------

@pytest.mark.parametrize('seed', [1, 2])
@pytest.mark.parametrize('name', sorted(ALL_OPTIONS))
def test_random_held_sequence_against_solve_ivp(name: str, seed: int) -> None:
    options = ALL_OPTIONS[name]
    voltages = _random_voltages(seed, 600, TABLE_1)
    motor = DCMotor(velocity=3.0, options=options)
    velocities = _run(motor, voltages)
    delay = options.command_delay
    acting = [0.0] * delay + voltages[:len(voltages) - delay]
    reference = _ode_reference([(voltage, 1e-3) for voltage in acting], TABLE_1, options,
                               velocity=3.0)
    assert_allclose([motor.position, motor.velocity], reference[:2], rtol=0,
                    atol=REFERENCE_TOL)
    if options.electrical_lag:
        assert_allclose(motor.drive, reference[2], rtol=1e-12, atol=1e-9)
    signs = np.sign(velocities)
    assert np.any(signs == 0.0), 'the schedule should make the motor stick'
    moving = signs[signs != 0.0]
    assert np.any(moving[1:] != moving[:-1]), 'the schedule should reverse the motor'


@pytest.mark.parametrize('tau', [1.0 / 700.0, 1.0 / 700.0 * (1.0 + 1e-9), 1e-3],
                         ids=['lambda_equals_B', 'lambda_near_B', 'lambda_off_B'])
def test_lag_pole_at_or_near_the_mechanical_pole(tau: float) -> None:
    params = MotorParameters(A=2000.0, B=700.0, mu=100.0, voltage_limit=24.0)
    options = PlantOptions(electrical_lag=tau)
    voltages = [float(v) for v in np.random.default_rng(1).uniform(-2.0, 2.0, 200)]
    motor = DCMotor(params, options=options)
    _run(motor, voltages)
    reference = _ode_reference([(voltage, 1e-3) for voltage in voltages], params, options)
    assert_allclose([motor.position, motor.velocity], reference[:2], rtol=0,
                    atol=REFERENCE_TOL)


def test_tiny_lag_approaches_the_papers_model() -> None:
    """Each change of command lags by tau: it shifts the velocity by at most A |dV| tau.

    The shifts decay with B and do not add up beyond their sum; the position, the integral of
    the velocity, moves by less than the sum over B (B = 15 1/s, so less than the sum itself).
    """
    tau = 1e-8
    voltages = _random_voltages(3, 500, TABLE_1)
    lagged = DCMotor(velocity=1.0, options=PlantOptions(electrical_lag=tau))
    paper = DCMotor(velocity=1.0)
    _run(lagged, voltages)
    _run(paper, voltages)
    applied = np.clip(voltages, -TABLE_1.voltage_limit, TABLE_1.voltage_limit)
    bound = TABLE_1.A * tau * float(np.sum(np.abs(np.diff(applied, prepend=0.0))))
    assert 0.0 < abs(lagged.velocity - paper.velocity) < bound
    assert abs(lagged.position - paper.position) < bound


@given(velocity=st.one_of(st.just(0.0), st.floats(-30.0, 30.0)),
       drive=st.floats(-800.0, 800.0), voltage=st.floats(-12.0, 12.0),
       dt=st.floats(1e-5, 2e-2), pieces=st.integers(2, 12),
       name=st.sampled_from(sorted(name for name in ALL_OPTIONS
                                   if not ALL_OPTIONS[name].command_delay)))
@PROPERTY_SETTINGS
def test_splitting_a_held_step_changes_nothing(velocity: float, drive: float, voltage: float,
                                               dt: float, pieces: int, name: str) -> None:
    options = ALL_OPTIONS[name]
    whole = DCMotor(velocity=velocity, options=options)
    split = DCMotor(velocity=velocity, options=options)
    if options.electrical_lag:
        # Start from a lagged drive away from its target: one short step reaches it.
        whole.step(drive / TABLE_1.A, 1e-5)
        split.step(drive / TABLE_1.A, 1e-5)
    whole.step(voltage, dt)
    for _ in range(pieces):
        split.step(voltage, dt / pieces)
    assert_allclose([split.position, split.velocity], [whole.position, whole.velocity],
                    rtol=1e-11, atol=1e-11)
    assert_allclose(split.drive, whole.drive, rtol=1e-12, atol=1e-9)


@given(velocity=st.floats(-60.0, 60.0), voltage=st.floats(-20.0, 20.0),
       dt=st.floats(1e-6, 0.1))
@PROPERTY_SETTINGS
def test_mirrored_options_give_the_mirrored_motion(velocity: float, voltage: float,
                                                   dt: float) -> None:
    forward = DCMotor(velocity=velocity, options=PlantOptions(
        electrical_lag=2e-4, breakaway_ratio=1.3, friction_asymmetry=0.25, offset=10.0))
    mirrored = DCMotor(velocity=-velocity, options=PlantOptions(
        electrical_lag=2e-4, breakaway_ratio=1.3, friction_asymmetry=-0.25, offset=-10.0))
    for _ in range(3):
        forward.step(voltage, dt)
        mirrored.step(-voltage, dt)
    assert (mirrored.position, mirrored.velocity, mirrored.drive) == (
        -forward.position, -forward.velocity, -forward.drive)


def test_acceleration_with_a_lag_uses_the_lagged_drive() -> None:
    options = PlantOptions(electrical_lag=5e-4, offset=5.0)
    motor = DCMotor(velocity=2.0, options=options)
    motor.step(4.0, 2e-4)
    expected = motor.drive + 5.0 - TABLE_1.B * motor.velocity - TABLE_1.mu
    assert_allclose(motor.acceleration(-7.0), expected, rtol=1e-14)
    # The difference quotient is off by the jerk times h / 2: the drive moves at
    # (A V - u) / tau, the viscous term at -B times the acceleration.
    jerk = (TABLE_1.A * 4.0 - motor.drive) / options.electrical_lag - TABLE_1.B * expected
    h = 1e-8
    velocity = motor.velocity
    motor.step(4.0, h)
    assert abs((motor.velocity - velocity) / h - expected) < abs(jerk) * h
