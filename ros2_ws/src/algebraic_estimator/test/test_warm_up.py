"""The estimator's warm-up: it leaves the outputs of the estimator the same to the bit.

Each case runs in a fresh interpreter, where nothing is cached yet: one runs the estimator on
a closed loop directly, the other after ``warm_up`` (which fills the process's caches with
the same settings); their outputs must be identical.
"""

from __future__ import annotations

import subprocess
import sys

from algebraic_estimator.estimator_settings import EstimatorSettings
from algebraic_estimator.warm_up import warm_up, WARM_UP_DURATION
import pytest

# A closed loop on the paper's motor (without friction) under a PD law (kp = 10 V/rad,
# kv = 0.1 V s/rad, to 1 rad, limited to 10 V), 0.6 s at 1 kHz with 1e-3 rad of encoder
# noise: past the estimator's first certified identification; prints every estimate's A, B,
# velocity and the command, exactly (repr).
_LOOP = """
import math
import sys

import numpy as np

from algebraic_estimator.estimator_settings import EstimatorSettings
from algebraic_estimator.stamped import StampedEstimator
from algebraic_estimator.warm_up import warm_up

settings = EstimatorSettings()
if sys.argv[1] == 'warm':
    first_ready = []
    update = StampedEstimator.update

    def watched(self, t, position, voltage):
        estimate = update(self, t, position, voltage)
        if estimate.ready and not first_ready:
            first_ready.append(t)
        return estimate

    StampedEstimator.update = watched
    warm_up(settings)
    StampedEstimator.update = update
    print('warm-up ready', bool(first_ready))
estimator = StampedEstimator(settings)
A, B, h = 61.13, 15.15, 1e-3
decay = math.exp(-B * h)
noise = np.random.default_rng(7).normal(0.0, 1e-3, 600)
position = velocity = voltage = 0.0
ready = False
for k, n in enumerate(noise):
    measured = position + float(n)
    estimate = estimator.update(k * h, measured, voltage)
    speed = estimate.velocity if math.isfinite(estimate.velocity) else 0.0
    voltage = min(max(10.0 * (1.0 - measured) - 0.1 * speed, -10.0), 10.0)
    estimator.finish()
    ready = ready or bool(estimate.ready)
    print(repr((estimate.A, estimate.B, estimate.velocity, voltage)))
    terminal = A * voltage / B
    position += terminal * h + (velocity - terminal) * (1.0 - decay) / B
    velocity = terminal + (velocity - terminal) * decay
print('ready', ready)
"""


def _loop(mode: str) -> str:
    result = subprocess.run([sys.executable, '-c', _LOOP, mode], capture_output=True,
                            text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_warm_up_leaves_the_outputs_of_the_estimator_the_same_to_the_bit() -> None:
    cold = _loop('cold')
    assert cold.endswith('ready True\n')  # the estimator reached the paths a warm-up fills
    warm = _loop('warm')
    assert warm.startswith('warm-up ready True\n')  # and so did the warm-up
    assert warm.split('\n', 1)[1] == cold


@pytest.mark.parametrize('sample_time, expected', [(0.0, 401), (2e-3, 201)],
                         ids=['from-the-stamps-1-kHz', 'set-500-Hz'])
def test_warm_up_runs_its_duration_at_the_estimators_rate(sample_time: float,
                                                          expected: int) -> None:
    samples = warm_up(EstimatorSettings(sample_time=sample_time))
    assert samples == expected == round(WARM_UP_DURATION / (sample_time or 1e-3)) + 1
