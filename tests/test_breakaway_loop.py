"""The pure cores in closed loop on a motor whose static friction exceeds its Coulomb friction.

Issue 13, target 1's rest check: after the switch the motor must come to rest within 3
counts (2000 counts behind the gear of 50) or 3 noise deviations of the target, breakaway
friction included. Without the breakaway compensation the PD's dead zone
(mu_s - mu)/a^2 = 0.104 rad (paper's motor, mu_s = 1.3 mu, a = 10 1/s) holds the motor
wherever it first sticks inside it.
"""

import math
from typing import Dict, List

from adaptive_pd import AdaptivePD
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters, PlantOptions
import numpy as np
import pytest

H = 1e-3  # s
#: The reference settles at 1 s; the linear loop brings the error within 3 counts of the
#: 2000-count encoder by 1.66 s (docs/derivation.md, section 11), and a motor stuck at the
#: edge of a dead zone steps to the target about a count per braked hop: the rest window
#: starts well after that.
DURATION = 2.5  # s
REST_WINDOW = 0.2  # s, the last stretch over which the motor must rest at the target
COUNT = EncoderParameters(counts_per_revolution=2000).resolution  # rad at the output


def run(noise: float, counts: int, ramp_time: float, seed: int = 0,
        ratio: float = 1.3, a: float = 10.0) -> Dict[str, List[float]]:
    """Motor, estimator and controller in lock step (as ``closed_loop`` of motor_sweep)."""
    params = MotorParameters()
    motor = DCMotor(params, options=PlantOptions(breakaway_ratio=ratio))
    encoder = Encoder(EncoderParameters(noise_std=noise, seed=seed,
                                        counts_per_revolution=counts))
    estimator = AlgebraicEstimator(sample_time=H)
    controller = AdaptivePD(a=a, A0=1.0, B0=1.0, breakaway_ramp_time=ramp_time)
    log: Dict[str, List[float]] = {'t': [], 'error': [], 'voltage': [], 'boost': [],
                                   'velocity': []}
    applied = 0.0
    for k in range(int(round(DURATION / H)) + 1):
        t = k * H
        measured = encoder.measure(motor.position, t)
        voltage = controller.update(t, measured, estimator.update(t, measured, applied))
        assert math.isfinite(voltage) and abs(voltage) <= params.voltage_limit
        assert controller.fault is None
        state = controller.state
        log['t'].append(t)
        log['error'].append(state.reference_position - motor.position)
        log['voltage'].append(voltage)
        log['boost'].append(state.breakaway_voltage)
        applied = motor.step(voltage, H)
        log['velocity'].append(motor.velocity)  # over the interval that follows t
    return log


def rest_error(log: Dict[str, List[float]]) -> float:
    """Largest |target - true position| over the last REST_WINDOW, rad."""
    t = np.array(log['t'])
    return float(np.max(np.abs(np.array(log['error'])[t > t[-1] - REST_WINDOW])))


@pytest.mark.parametrize(('noise', 'counts', 'tolerance'),
                         [(0.0, 2000, 3.0 * COUNT), (1e-3, 0, 3.0 * 1e-3)],
                         ids=['2000-counts', 'noise-1e-3'])
def test_breakaway_friction_the_loop_rests_at_the_target(noise: float, counts: int,
                                                         tolerance: float) -> None:
    with_boost = rest_error(run(noise, counts, ramp_time=0.1))
    assert with_boost <= tolerance
    # The contrast: without the mechanism the PD and the Coulomb compensation hold the motor
    # wherever it first sticks inside the dead zone: at rest over the whole rest window with
    # a drive A V - mu sign below the breakaway margin. Where in the zone it sticks depends on
    # the trajectory (the last bits of the noise), so its error is not asserted; that the
    # drive cannot move it is.
    plain = run(noise, counts, ramp_time=0.0)
    t = np.array(plain['t'])
    rest = t > t[-1] - REST_WINDOW
    params = MotorParameters()
    assert np.all(np.array(plain['velocity'])[rest] == 0.0)
    assert np.all(np.abs(params.A * np.array(plain['voltage'])[rest])
                  <= 1.3 * params.mu * (1.0 + 1e-9))


@pytest.mark.parametrize('ratio', [1.0, 1.3], ids=['paper-model', 'breakaway-1.3'])
def test_behind_the_encoder_the_loop_follows_the_linear_loop_to_the_target(
        ratio: float) -> None:
    """The last counts are no stick-slip crawl: within 3 counts from 1.7 s on.

    That is less than one hop after the linear loop gets there (1.66 s). A compensation
    whose standstill direction took the velocity estimate's noise stopped the motor at each
    new count from about 6 counts in, and it stick-slipped a count per 60-90 ms: 3.0 counts
    out at 1.8 s on the paper's model (docs/derivation.md, section 11).
    """
    log = run(0.0, 2000, ramp_time=0.1, ratio=ratio)
    t = np.array(log['t'])
    error = np.abs(np.array(log['error']))
    assert np.all(error[t >= 1.7] <= 3.0 * COUNT)
    # Over the last 50 ms it holds: it moves less than a count.
    last = t > t[-1] - 0.05
    assert np.ptp(np.array(log['error'])[last]) < COUNT


def test_an_exact_encoder_at_a_20_rests_at_the_target_through_the_hops() -> None:
    # The paper's model behind an exact encoder, a = 20 1/s: the compensation's smooth sign
    # holds the motor at the edge of its command band, 1.6 urad from the target
    # (command_band / kp), where the breakaway compensation sees it stuck and pushes. A hop
    # from there is braked with the friction compensation left out: the compensation follows
    # the sign of the velocity, so adding it to the brake doubled the drive of a hop against
    # its motion and threw the motor a tenth of a mrad away (1.9e-4 rad over the rest
    # window). The bench's tolerance for the exact encoder is 0.1 mrad.
    assert rest_error(run(0.0, 0, ramp_time=0.1, ratio=1.0, a=20.0)) <= 1e-4
