"""Tests of the safety limits: each check on synthetic samples, the latch, the controller's 0 V."""

from dataclasses import dataclass
import math

from adaptive_pd import AdaptivePD, Fault, SafetyMonitor, SafetySettings
from adaptive_pd.safety import ENCODER_DEVIATIONS
import pytest

H = 1e-3


@dataclass(frozen=True)
class Estimate:
    """The fields of the estimator's output that the monitor reads."""

    A: float = 61.13
    B: float = 15.15
    mu: float = 34.74
    velocity: float = 0.0
    acceleration: float = 0.0
    ready: bool = True
    A_std: float = 0.01
    velocity_std: float = 0.0
    noise_std: float = 1e-3
    c: float = 0.0


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('enabled', 1, r'enabled = 1 must be a bool'),
    ('position_margin', 0.0, r'position_margin = 0\.0 is out of range: must be > 0 \[rad\]'),
    ('position_margin', math.nan, r'position_margin = nan must be a number'),
    ('position_min', math.inf, r'position_min = inf rad must be < position_max = inf'),
    ('velocity_limit', -1.0, r'velocity_limit = -1\.0 is out of range: must be > 0 \[rad/s\]'),
    ('tracking_error_limit', 'big', r"tracking_error_limit = 'big' must be a number \[rad\]"),
    ('motion_margin', 1.0, r'motion_margin = 1\.0 is out of range: must be < 1'),
    ('motion_margin', math.inf, r'motion_margin = inf must be finite'),
    ('motion_breakaway_ratio', 0.5, r'motion_breakaway_ratio = 0\.5 is out of range'),
    ('first_motion_distance', 0.0, r'first_motion_distance = 0\.0 is out of range'),
    ('stall_timeout', -1.0, r'stall_timeout = -1\.0 is out of range'),
], ids=lambda value: str(value))
def test_settings_name_the_parameter_value_and_range(field: str, value: object,
                                                     match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SafetySettings(**{field: value})  # type: ignore[arg-type]


def test_defaults_are_on_and_wide() -> None:
    settings = SafetySettings()
    assert settings.enabled and settings.motion_check
    assert settings.position_margin == math.pi and settings.velocity_limit == 100.0
    assert settings.tracking_error_limit == 2.0
    assert math.isinf(settings.position_max) and math.isinf(settings.position_min)


def test_the_position_window_follows_the_range_of_the_reference() -> None:
    monitor = SafetyMonitor(SafetySettings(tracking_error_limit=math.inf))
    estimate = Estimate(A_std=math.inf)
    # The reference has covered [0.2, 1.2] rad: the window is [0.2 - pi, 1.2 + pi].
    assert monitor.check(0.0, 0.2, 0.2, 0.0, estimate) is None
    assert monitor.check(0.001, 1.2, 1.2, 0.0, estimate) is None
    assert monitor.check(0.002, 0.2 - math.pi + 1e-9, 1.0, 0.0, estimate) is None
    fault = monitor.check(0.003, 1.2 + math.pi + 1e-6, 1.0, 0.0, estimate)
    assert fault is not None and fault.check == 'position' and fault.t == 0.003
    assert 'position_margin = 3.14159 rad' in fault.reason
    assert dict(fault.values)['window_high'] == pytest.approx(1.2 + math.pi)


def test_the_absolute_range() -> None:
    monitor = SafetyMonitor(SafetySettings(position_min=-0.5, position_max=0.5))
    estimate = Estimate(A_std=math.inf)
    assert monitor.check(0.0, 0.5, 0.4, 0.0, estimate) is None
    fault = monitor.check(0.001, 0.5 + 1e-9, 0.4, 0.0, estimate)
    assert fault is not None and fault.check == 'position'
    assert '[position_min, position_max] = [-0.5, 0.5] rad' in fault.reason


def test_the_tracking_error_limit() -> None:
    monitor = SafetyMonitor(SafetySettings(tracking_error_limit=0.5))
    estimate = Estimate(A_std=math.inf)
    assert monitor.check(0.0, 0.0, 0.5, 0.0, estimate) is None
    fault = monitor.check(0.001, 0.0, -0.5000001, 0.0, estimate)
    assert fault is not None and fault.check == 'tracking'
    assert dict(fault.values)['error'] == pytest.approx(-0.5000001)


def test_the_velocity_limit_allows_three_deviations_of_the_estimate() -> None:
    monitor = SafetyMonitor()
    # 102 rad/s less three deviations of 1 rad/s is within 100 rad/s.
    assert monitor.check(0.0, 0.0, 0.0, 0.0, Estimate(velocity=-102.0, velocity_std=1.0,
                                                      A_std=math.inf)) is None
    fault = monitor.check(0.001, 0.0, 0.0, 0.0, Estimate(velocity=-103.5, velocity_std=1.0,
                                                         A_std=math.inf))
    assert fault is not None and fault.check == 'velocity'
    assert 'velocity_limit = 100 rad/s' in fault.reason


def motion_fault_time(estimate: Estimate, voltage: float, settings: SafetySettings,
                      samples: int = 1000) -> float:
    """Feed a frozen encoder at 0 under a constant voltage; return the time of the fault."""
    monitor = SafetyMonitor(settings)
    for k in range(samples):
        fault = monitor.check(k * H, 0.0, 0.0, voltage, estimate)
        if fault is not None:
            assert fault.check == 'motion' and 'the encoder does not move' in fault.reason
            return fault.t
    return math.inf


@pytest.mark.parametrize('noise', [1e-3, 1e-5], ids=['noise', 'fine'])
def test_a_dead_encoder_faults_after_the_derived_time(noise: float) -> None:
    """Without damping the cautious model from rest travels n t^2 / 2 exactly.

    The encoder frozen at the anchor, the fault comes at the first sample where that exceeds
    D, 8 noise deviations: after T = sqrt(2 D / n), n = (1 - m) |A V| - (1 + m) mu.
    """
    settings = SafetySettings(stall_timeout=math.inf)
    estimate = Estimate(B=0.0, noise_std=noise, A_std=0.0)
    voltage = 1.6
    margin = settings.motion_margin
    net = (1.0 - margin) * 61.13 * voltage - (1.0 + margin) * 34.74
    derived = math.sqrt(2.0 * ENCODER_DEVIATIONS * noise / net)
    # The first sample whose time since the anchor (the first sample) reaches T.
    expected = math.ceil(derived / H - 1e-9) * H
    assert motion_fault_time(estimate, voltage, settings) == pytest.approx(expected)


def test_the_motion_check_trusts_the_drive_to_its_deviations() -> None:
    settings = SafetySettings(stall_timeout=math.inf)
    # |A V| = 98 against mu = 34.7 moves the motor; with A 10 % uncertain (ten deviations:
    # 100 %) the drive is not trusted at all.
    assert motion_fault_time(Estimate(), 1.6, settings) < math.inf
    assert motion_fault_time(Estimate(A_std=6.113), 1.6, settings) == math.inf
    # A drive within the breakaway level of the model (1.5 mu) from rest: no fault.
    assert motion_fault_time(Estimate(), 1.4 * 34.74 / 61.13, settings) == math.inf
    # Unknown noise or an unknown A: not armed.
    assert motion_fault_time(Estimate(noise_std=0.0), 1.6, settings) == math.inf
    assert motion_fault_time(Estimate(A_std=math.inf), 1.6, settings) == math.inf


def test_a_moving_motor_is_caught_below_the_breakaway_level() -> None:
    """At 1.1 mu a motor known to be moving goes on moving: the model starts with its speed.

    The encoder follows the motor at 0.2 rad/s for 0.1 s, then freezes. At its last move the
    model starts with the estimate's 0.2 rad/s less three deviations (0.17), less what the
    largest deceleration takes off in one sample, a = 1.02 (A V + 1.5 mu) = 92.1 rad/s^2:
    0.0779 rad/s. Without damping the model keeps at least that (its net drive
    0.98 * 1.1 mu - 1.02 mu is positive), so the fault comes within (D + d) / 0.0779 of that
    move, d the frozen reading's offset from it, D = 8 mrad, plus a sample.
    """
    settings = SafetySettings(stall_timeout=math.inf)
    voltage = 1.1 * 34.74 / 61.13
    monitor = SafetyMonitor(settings)
    moving = Estimate(B=0.0, velocity=0.2, velocity_std=0.01)
    fault = None
    for k in range(400):
        t = k * H
        fault = monitor.check(t, 0.2 * min(t, 0.1), 0.0, voltage, moving)
        if fault is not None:
            break
    assert fault is not None and fault.check == 'motion'
    values = dict(fault.values)
    deceleration = 1.02 * (61.13 * voltage + 1.5 * 34.74)
    speed = 0.2 - 3 * 0.01 - deceleration * H
    band = ENCODER_DEVIATIONS * 1e-3
    assert values['elapsed'] <= (band + values['encoder_travel']) / speed + H
    assert values['model_travel'] > values['noise_band']
    assert values['travel_bound'] >= values['model_travel']


def test_an_encoder_that_moves_re_anchors_the_model() -> None:
    monitor = SafetyMonitor(SafetySettings(stall_timeout=math.inf))
    # The motor follows the drive; the encoder shows it move by more than D each time.
    for k in range(500):
        position = 0.5 * 1e3 * (k * H) ** 2
        assert monitor.check(k * H, position, position, 1.6, Estimate()) is None


def test_the_first_motion_tells_the_sign_of_a() -> None:
    for direction in (1.0, -1.0):
        monitor = SafetyMonitor()
        estimate = Estimate(A_std=math.inf, noise_std=0.0)
        for k in range(7):
            monitor.check(k * H, direction * 7e-4 * k, 0.2, 10.0, estimate)
        assert monitor.first_motion_sign == 0  # 5 mrad not passed yet
        monitor.check(0.007, direction * 6e-3, 0.2, 10.0, estimate)
        assert monitor.first_motion_sign == direction
        assert 'under a positive command' in monitor.first_motion_reason


def test_no_motion_under_a_strong_command_is_a_fault() -> None:
    monitor = SafetyMonitor(SafetySettings(stall_timeout=0.05))
    estimate = Estimate(A_std=math.inf, noise_std=0.0)
    fault = None
    for k in range(100):
        # Half the limit counts; less does not.
        fault = monitor.check(k * H, 0.0, 0.2, 5.0 if k % 2 else 4.9, estimate)
        if fault is not None:
            break
    assert fault is not None and fault.check == 'motion'
    assert fault.reason.startswith('the encoder does not move under a strong command')
    assert dict(fault.values)['driven_time'] == pytest.approx(0.05)


def test_the_first_fault_is_latched_and_clear_starts_over() -> None:
    monitor = SafetyMonitor(SafetySettings(tracking_error_limit=0.1))
    estimate = Estimate(A_std=math.inf)
    first = monitor.check(0.0, 0.0, 0.2, 0.0, estimate)
    assert first is not None and first.check == 'tracking'
    assert monitor.check(0.001, 100.0, 0.2, 0.0, estimate) is first
    monitor.latch(Fault('sign', 0.002, 'other'))
    assert monitor.fault is first
    monitor.clear()
    assert monitor.fault is None and monitor.first_motion_sign == 0
    assert monitor.check(0.003, 0.0, 0.05, 0.0, estimate) is None


def test_disabled_checks_nothing() -> None:
    monitor = SafetyMonitor(SafetySettings(enabled=False))
    assert monitor.check(0.0, 1e9, 0.0, 10.0, Estimate(velocity=1e9)) is None


def test_non_finite_and_repeated_samples_are_skipped() -> None:
    monitor = SafetyMonitor(SafetySettings(tracking_error_limit=0.1))
    estimate = Estimate(A_std=math.inf)
    assert monitor.check(math.nan, 0.0, 1.0, 0.0, estimate) is None
    assert monitor.check(0.0, math.inf, 1.0, 0.0, estimate) is None
    assert monitor.check(0.0, 0.0, 0.0, 0.0, estimate) is None
    assert monitor.check(0.0, 0.0, 1.0, 0.0, estimate) is None  # the same time again
    assert monitor.check(0.001, 0.0, 1.0, 0.0, None) is not None


# -- in the controller -------------------------------------------------------------------

def constant(position: float):  # type: ignore[no-untyped-def]
    return lambda t: (position, 0.0)


def test_a_fault_gives_0_v_until_cleared() -> None:
    controller = AdaptivePD(reference=constant(0.2),
                            safety=SafetySettings(tracking_error_limit=0.5))
    assert controller.update(0.0, 0.0, None) == 10.0
    assert controller.update(0.001, -0.4, None) == 0.0
    fault = controller.fault
    assert fault is not None and fault.check == 'tracking'
    state = controller.state
    assert state.voltage == 0.0 and state.fault == fault.reason and not state.held
    # Whatever comes next, 0 V: a good sample, a non-finite one.
    assert controller.update(0.002, 0.2, None) == 0.0
    assert controller.update(0.003, math.nan, None) == 0.0
    controller.clear_fault()
    assert controller.fault is None and controller.state.fault == ''
    assert controller.update(0.004, 0.0, None) == 10.0


def test_sign_policy_is_validated() -> None:
    with pytest.raises(ValueError, match=r"sign_policy = 'flip' must be one of 'stop', 'adapt'"):
        AdaptivePD(sign_policy='flip')


def reversed_start(policy: str) -> AdaptivePD:
    """Drive the controller with a motor that moves 1 mrad per sample against +10 V."""
    controller = AdaptivePD(reference=constant(0.2), sign_policy=policy)
    for k in range(8):
        controller.update(k * H, -1e-3 * k, None)
    return controller


def test_stop_faults_on_a_motor_turning_opposite_to_the_command() -> None:
    controller = reversed_start('stop')
    fault = controller.fault
    assert fault is not None and fault.check == 'sign' and fault.t == 0.006
    assert fault.reason.startswith('the motor turns opposite to the command: A < 0')
    # The brake: the opposite of the run's +10 V for as long as the motion lasted (from the
    # last sample at the origin, t = 0, to the fault), then 0 V.
    assert dict(fault.values)['brake_time'] == 0.006
    assert controller.state.voltage == -10.0 and controller.state.hold_reason == 'braking'
    assert controller.update(0.0115, -0.007, None) == -10.0
    assert controller.update(0.012, -0.007, None) == 0.0
    assert controller.update(0.5, -0.007, None) == 0.0


def test_adapt_negates_the_gains_and_a_ready_negative_a_switches() -> None:
    controller = reversed_start('adapt')
    state = controller.state
    assert controller.fault is None and state.plant_sign == -1.0
    assert state.kp == -100.0 and state.model_A == -1.0
    assert state.reason.startswith('plant sign: A < 0 (the position moved -0.006 rad')
    # The error 0.2 + 0.007 rad asks for a negative voltage now.
    assert controller.update(0.008, -0.007, None) == -10.0
    voltage = controller.update(0.009, -0.007, Estimate(A=-61.13))
    state = controller.state
    assert state.switched and state.model_A == -61.13
    assert state.kp == pytest.approx(-100.0 / 61.13)
    # The mirrored law: the PD and the Coulomb compensation mu/|A| both negated.
    pd = 100.0 / 61.13 * 0.207
    assert voltage == pytest.approx(-(pd + 34.74 / 61.13), rel=1e-12)


def test_a_ready_negative_a_alone_decides_the_sign() -> None:
    controller = AdaptivePD(reference=constant(0.0), sign_policy='stop')
    controller.update(0.0, 0.0, Estimate(A=-61.13))
    fault = controller.fault
    assert fault is not None and fault.check == 'sign'
    assert 'the ready estimate has A = -61.13' in fault.reason


def test_the_checks_take_the_voltage_the_drive_reports_it_applied() -> None:
    """A motor moving with the voltage its drive applied is no reversed wiring.

    On the wall clock a late command leaves the drive on an older voltage: here it reports
    -10 V while the controller commands +10 V, and the motor moves negative, as it must
    under -10 V. With the reported voltage the first motion gives A > 0; judged by the
    controller's own commands the same motion would be a reversed motor.
    """
    reported = AdaptivePD(reference=constant(0.2), sign_policy='stop')
    commanded = AdaptivePD(reference=constant(0.2), sign_policy='stop')
    for k in range(8):
        reported.update(k * H, -1e-3 * k, None, applied_voltage=-10.0)
        commanded.update(k * H, -1e-3 * k, None)
    assert reported.fault is None and reported.state.plant_sign == 1.0
    assert commanded.fault is not None and commanded.fault.check == 'sign'
    # A non-finite report is no report: the previous command stands in for it.
    unreported = AdaptivePD(reference=constant(0.2), sign_policy='stop')
    for k in range(8):
        unreported.update(k * H, -1e-3 * k, None, applied_voltage=math.nan)
    assert unreported.fault is not None and unreported.fault.check == 'sign'
