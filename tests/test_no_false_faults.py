"""No safety check fires on a working motor: sweep motors, off-model plants, the EMPS drive.

The closed loops are ``closed_loop`` of ``scripts/motor_sweep.py`` (motor, estimator and
controller pure cores in lock step, the safety limits on, as by default), on the plants and
encoders of ``scripts/off_model_bench.py``. The set is the one where the motion check (a dead
encoder, :mod:`adaptive_pd.safety`) is most exposed: stops and reversals near the target
behind an exact encoder or fine counts, where the noise band is 8e-9 to 1.5e-4 rad and the
estimate's velocity can be off its model by far more than its deviation (an electrical lag,
a command a sample late, friction the model does not have). The EMPS replay feeds the
recorded positions and commands of the real drive (its own controller closed the loop) to the
estimator with ``config/emps.yaml`` and the monitor; with no reference there, the window and
tracking checks do not apply, the motion, velocity and stall checks do.
"""

import importlib
import math
from pathlib import Path
import sys

from adaptive_pd import SafetyMonitor, SafetySettings
from algebraic_estimator import AlgebraicEstimator
from dc_motor_sim import MotorParameters
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
bench = importlib.import_module('off_model_bench')
sweep = importlib.import_module('motor_sweep')

PAPER = MotorParameters()
#: Two motors of the sweep (``motors(2, 1)`` of scripts/motor_sweep.py), with their seeds.
SWEEP = sweep.motors(2, 1)
#: (motor, plant of off_model_bench.PLANTS, encoder of off_model_bench.ENCODERS, a 1/s).
RUNS = [
    ('paper', 'paper model', 'exact', 10.0),
    ('paper', 'paper model', 'noise 1e-3 rad', 10.0),
    ('paper', 'paper model', '2000 counts', 10.0),
    ('sweep 1', 'paper model', 'exact', 10.0),
    ('sweep 2', 'paper model', '2000 counts', 10.0),
    ('paper', 'lag 0.05 ms', 'exact', 10.0),
    ('paper', 'lag 0.05 ms', 'exact', 20.0),
    ('paper', 'lag 0.2 ms', 'exact', 20.0),
    ('paper', 'lag 0.5 ms', '2000 counts', 20.0),
    ('paper', 'delay 1 sample', 'exact', 20.0),
    ('paper', 'breakaway 1.3', '2000 counts', 10.0),
    ('paper', 'asymmetry +25 %', '2000 counts', 20.0),
    ('paper', 'asymmetry -25 %', 'exact', 10.0),
    ('paper', 'offset 0.2 V', 'exact', 20.0),
]
#: Long enough to reach the target (the move ends at 1 s) and stop there a few times.
DURATION = 2.0  # s
#: The first seconds of DATA_EMPS: the motion starts, reverses and stops twice.
EMPS_DURATION = 4.0  # s


@pytest.mark.parametrize(('motor', 'plant', 'encoder', 'a'), RUNS,
                         ids=[f'{m}-{p}-{e}-a{a:g}' for m, p, e, a in RUNS])
def test_no_fault_on_a_working_loop(motor: str, plant: str, encoder: str, a: float) -> None:
    if motor == 'paper':
        params, seed = PAPER, 0
    else:
        params, seeds = SWEEP[int(motor.split()[1]) - 1]
        seed = seeds[[name for name, _, _ in bench.ENCODERS].index(encoder)]
    _, noise, counts = next(e for e in bench.ENCODERS if e[0] == encoder)
    run = sweep.closed_loop(DURATION, noise=noise, seed=seed, params=params, a=a,
                            counts_per_revolution=counts,
                            options=bench.PLANTS[plant](params))
    controller = run['controller']
    assert controller.safety == SafetySettings() and controller.safety.enabled
    assert controller.fault is None, controller.fault.reason
    # The loop worked: it switched to the identified model.
    assert run['at_switch'] is not None


def test_no_fault_on_the_emps_replay() -> None:
    emps = importlib.import_module('emps_bench')
    path = ROOT / 'data' / 'emps' / 'DATA_EMPS.mat'
    from dc_motor_bringup.identify import estimator_settings
    record = emps.load_recording(path, EMPS_DURATION)
    settings, _, _ = estimator_settings([emps.CONFIG], record.sample_time)
    estimator = AlgebraicEstimator(settings)
    monitor = SafetyMonitor()
    ready = 0
    for t, position, voltage in record.samples():
        estimate = estimator.update(t, position, voltage)
        ready += bool(estimate.ready)
        fault = monitor.check(t, position, math.nan, voltage, estimate)
        assert fault is None, fault.reason
    # The motion check was armed: the estimator was ready for most of the replay.
    assert ready > 0.5 * len(record)
