"""The warm-up before a real-time loop: it leaves the loop's outputs the same to the bit.

Each case runs in a fresh interpreter, where nothing is cached yet: one runs the estimator
and the controller on a closed loop directly, the other after ``warm_up`` (which fills the
process's caches with the same settings); their outputs must be identical.
"""

from __future__ import annotations

import subprocess
import sys

from adaptive_pd.settings import ControllerSettings
from adaptive_pd.warm_up import warm_up, WARM_UP_DURATION, WARM_UP_MOTOR
from algebraic_estimator.estimator_settings import EstimatorSettings
from algebraic_estimator.warm_up import warm_up_closed_loop
import pytest

# A closed loop on the paper's motor (without friction), 0.6 s at 1 kHz with 1e-3 rad of
# encoder noise: past the switch, so that identification, certification and the new gains
# all run; prints every estimate's A, B, velocity and the command, exactly (repr).
_LOOP = """
import math
import sys

import numpy as np

from adaptive_pd.settings import ControllerSettings
from adaptive_pd.warm_up import warm_up
from algebraic_estimator.estimator_settings import EstimatorSettings
from algebraic_estimator.stamped import StampedEstimator

estimator_settings, controller_settings = EstimatorSettings(), ControllerSettings()
if sys.argv[1] == 'warm':
    warm_up(estimator_settings, controller_settings)
estimator = StampedEstimator(estimator_settings)
controller = controller_settings.make_controller()
A, B, h = 61.13, 15.15, 1e-3
decay = math.exp(-B * h)
noise = np.random.default_rng(7).normal(0.0, 1e-3, 600)
position = velocity = voltage = 0.0
switched = False
for k, n in enumerate(noise):
    measured = position + float(n)
    estimate = estimator.update(k * h, measured, voltage)
    voltage = controller.update(k * h, measured, estimate, voltage)
    estimator.finish()
    switched = switched or bool(estimate.ready)
    print(repr((estimate.A, estimate.B, estimate.velocity, voltage)))
    terminal = A * voltage / B
    position += terminal * h + (velocity - terminal) * (1.0 - decay) / B
    velocity = terminal + (velocity - terminal) * decay
print('switched', switched)
"""


def _loop(mode: str) -> str:
    result = subprocess.run([sys.executable, '-c', _LOOP, mode], capture_output=True,
                            text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_warm_up_leaves_the_outputs_of_the_loop_the_same_to_the_bit() -> None:
    cold = _loop('cold')
    assert cold.endswith('switched True\n')  # the loop reached the paths a warm-up fills
    assert _loop('warm') == cold


@pytest.mark.parametrize('sample_time, expected', [(0.0, 401), (2e-3, 201)],
                         ids=['from-the-stamps-1-kHz', 'set-500-Hz'])
def test_warm_up_runs_its_duration_at_the_estimators_rate(sample_time: float,
                                                          expected: int) -> None:
    samples = warm_up(EstimatorSettings(sample_time=sample_time), ControllerSettings())
    assert samples == expected == round(WARM_UP_DURATION / (sample_time or 1e-3)) + 1


@pytest.mark.parametrize('sample_time', [0.0, 2e-3], ids=['from-the-stamps-1-kHz', 'set-500-Hz'])
def test_warm_up_motor_gets_the_controller_past_its_switch(sample_time: float) -> None:
    # What warm_up runs, with the copy of the controller kept to look at: on WARM_UP_MOTOR
    # the estimator gets ready within WARM_UP_DURATION and the controller switches.
    controller = ControllerSettings().make_controller()
    samples = warm_up_closed_loop(EstimatorSettings(sample_time=sample_time), controller.update,
                                  *WARM_UP_MOTOR, sample_time)
    assert samples == round(WARM_UP_DURATION / (sample_time or 1e-3)) + 1
    assert controller.state.switched and controller.state.switch_count == 1
