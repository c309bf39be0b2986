"""The safety limits in the closed loop of the pure cores: reversed wiring, a dead encoder.

The loop is ``scripts/motor_sweep.py``'s (motor, estimator, controller in lock step), with the
simulator's fault injection: a motor with A < 0 (wired the other way round) and an encoder
frozen from a given time. On a fault the estimator is reset, as the node does: ``ready``
falls.
"""

import math
from typing import Dict, List, Optional

from adaptive_pd import AdaptivePD, SafetySettings
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters, PlantOptions
import numpy as np
import pytest

H = 1e-3
PAPER = MotorParameters()
#: name -> (noise rad, counts per revolution, tracking tolerance rad), as motor_sweep.py.
ENCODERS = {'exact': (0.0, 0, 1e-4), 'noise': (1e-3, 0, 1e-3), 'counts': (0.0, 2000, 1e-4)}


def run(duration: float, encoder: str, params: MotorParameters = PAPER,
        freeze: float = math.inf, sign_policy: str = 'stop', seed: int = 1,
        safety: Optional[SafetySettings] = None,
        options: PlantOptions = PlantOptions(), held: range = range(0)) -> Dict[str, object]:
    """Run the loop; return the log, the controller, the estimator and the fault's sample.

    Over the samples of ``held`` the drive keeps the voltage it applied before instead of the
    command (a real-time loop stalled: its answers come late and are dropped as stale), and
    the controller is told the voltage the drive applied, as the node takes it from the
    encoder message's effort.
    """
    noise, counts, _ = ENCODERS[encoder]
    motor = DCMotor(params, options=options)
    sensor = Encoder(EncoderParameters(noise_std=noise, seed=seed,
                                       counts_per_revolution=counts, frozen_from=freeze))
    estimator = AlgebraicEstimator(sample_time=H)
    controller = AdaptivePD(sign_policy=sign_policy, safety=safety)
    log: Dict[str, List[float]] = {key: [] for key in (
        't', 'voltage', 'theta', 'velocity', 'error', 'ready')}
    applied = 0.0
    fault_index = None
    for k in range(int(round(duration / H)) + 1):
        t = k * H
        measured = sensor.measure(motor.position, t)
        estimate = estimator.update(t, measured, applied)
        voltage = (controller.update(t, measured, estimate, applied) if held
                   else controller.update(t, measured, estimate))
        assert math.isfinite(voltage) and abs(voltage) <= 10.0
        if controller.fault is not None and fault_index is None:
            fault_index = k
            estimator.reset()
        log['t'].append(t)
        log['voltage'].append(voltage)
        log['theta'].append(motor.position)
        log['velocity'].append(motor.velocity)
        log['error'].append(controller.state.reference_position - motor.position)
        log['ready'].append(float(estimate.ready))
        applied = motor.step(applied if k in held else voltage, H)
    return {'log': {key: np.array(value) for key, value in log.items()},
            'controller': controller, 'estimator': estimator, 'fault_index': fault_index}


def tracking_rms(result: Dict[str, object]) -> float:
    log = result['log']
    last = log['t'] > log['t'][-1] - 0.5
    return math.sqrt(float(np.mean(np.square(log['error'][last]))))


@pytest.mark.parametrize('encoder', list(ENCODERS))
def test_no_check_fires_on_the_paper_scenarios(encoder: str) -> None:
    checked = run(3.0, encoder)
    assert checked['controller'].fault is None
    assert tracking_rms(checked) < ENCODERS[encoder][2]
    unchecked = run(3.0, encoder, safety=SafetySettings(enabled=False))
    # Nothing fired, so nothing changed, to the last bit.
    assert np.array_equal(checked['log']['voltage'], unchecked['log']['voltage'])


def test_no_check_fires_on_a_drive_one_sample_late_behind_counts() -> None:
    """A drive one sample late (scripts/off_model_bench.py) behind 2000 counts: no fault.

    Near the target the encoder steps against a model that barely moves (5e-6 rad in 58 ms,
    below the noise band): that is no dead encoder.
    """
    result = run(2.0, 'counts', options=PlantOptions(command_delay=1))
    assert result['controller'].fault is None


def test_a_stall_at_the_voltage_limit_is_a_tracking_fault() -> None:
    """The initial 10 V held for motor_sim's command_timeout (0.1 s): a real runaway.

    Under the initial gains (A0 = 1) the first commands are at the voltage limit; a loop
    stalled there for 0.1 s (motor_sim holds the last command for its timeout while every
    answer comes stale) accelerates the motor at A V - mu = 576 rad/s^2 past the reference,
    and the tracking check stops it once it is 2 rad off, judged on the measured position.
    """
    result = run(0.5, 'noise', held=range(1, 101))
    fault = result['controller'].fault
    assert fault is not None and fault.check == 'tracking'
    log = result['log']
    assert np.all(log['voltage'][result['fault_index']:] == 0.0)
    assert abs(log['error'][result['fault_index']]) > 2.0


def test_a_short_stall_at_the_voltage_limit_tracks_as_well() -> None:
    """The initial 10 V held for 3 samples more: no fault, and the loop settles as usual."""
    result = run(3.0, 'noise', held=range(1, 4))
    assert result['controller'].fault is None
    assert tracking_rms(result) < ENCODERS['noise'][2]


@pytest.mark.parametrize('encoder', list(ENCODERS))
def test_reversed_wiring_stops_at_once(encoder: str) -> None:
    reversed_motor = MotorParameters(A=-PAPER.A)
    result = run(0.3, encoder, params=reversed_motor)
    fault = result['controller'].fault
    assert fault is not None and fault.check == 'sign'
    assert fault.reason.startswith('the motor turns opposite to the command: A < 0')
    log, k = result['log'], result['fault_index']
    values = dict(fault.values)
    # The brake (the opposite of the run's largest command, for as long as the motion
    # lasted), then 0 V: within 50 ms of the start.
    braked = log['t'] < log['t'][k] + values['brake_time']
    assert values['brake_voltage'] == -10.0 and values['brake_time'] <= log['t'][k]
    assert np.all(log['voltage'][k:][braked[k:]] == -10.0)
    assert np.all(log['voltage'][~braked] * (log['t'][~braked] >= log['t'][k]) == 0.0)
    assert log['t'][k] + values['brake_time'] <= 0.05
    # Decelerating at least as fast as it accelerated, the motor stops within the brake:
    # it travels at most twice the distance of the detection (plus one sample at its speed
    # there, the resolution of the motion's start), and never 0.05 rad.
    assert np.max(np.abs(log['theta'])) <= (2.0 * abs(log['theta'][k])
                                            + abs(log['velocity'][k]) * H)
    assert np.max(np.abs(log['theta'])) < 0.05
    assert log['velocity'][-1] == 0.0 and not log['ready'][-1]


@pytest.mark.parametrize('encoder', list(ENCODERS))
def test_reversed_wiring_adapts_and_tracks_as_well(encoder: str) -> None:
    result = run(3.0, encoder, params=MotorParameters(A=-PAPER.A), sign_policy='adapt')
    controller = result['controller']
    assert controller.fault is None and controller.state.plant_sign == -1.0
    assert controller.state.switched and controller.state.model_A < 0.0
    assert tracking_rms(result) < ENCODERS[encoder][2]


# While the motor moves clearly: near the end of the move (1.1 s) the noisy loop creeps at
# 0.1 rad/s under 1.05 mu, which from rest the check cannot tell from stiction
# (motion_breakaway_ratio 1.5), and there the estimate's speed is within three deviations
# of 0: that dead encoder goes unnoticed (see adaptive_pd.safety).
@pytest.mark.parametrize('freeze', [0.05, 0.5, 0.9])
@pytest.mark.parametrize('encoder', list(ENCODERS))
def test_a_dead_encoder_while_moving_stops_the_motor(encoder: str, freeze: float) -> None:
    result = run(freeze + 0.6, encoder, freeze=freeze)
    fault = result['controller'].fault
    log, k = result['log'], result['fault_index']
    assert fault is not None and fault.check == 'motion', 'a dead encoder went unnoticed'
    assert np.all(log['voltage'][k:] == 0.0) and not log['ready'][-1]
    assert log['velocity'][-1] == 0.0
    frozen = np.searchsorted(log['t'], freeze)
    extra = float(np.max(np.abs(log['theta'][frozen:] - log['theta'][frozen])))
    values = dict(fault.values)
    if 'travel_bound' in values:
        # The model's check (estimator ready): the reported bound holds.
        assert extra <= values['travel_bound']
    else:
        # Before the switch: the command was strong for stall_timeout while nothing moved.
        assert values['driven_time'] == pytest.approx(SafetySettings().stall_timeout,
                                                      abs=1.5 * H)
