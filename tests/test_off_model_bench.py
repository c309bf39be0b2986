"""The off-model benchmark runs on a tiny configuration, prints its table and writes it.

Only what the script computes and writes is checked, not the estimator's figures: the
benchmark measures the estimator, it does not assert it.
"""

import importlib
from pathlib import Path
import sys

from dc_motor_sim import MotorParameters, PlantOptions
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
bench = importlib.import_module('off_model_bench')


def test_tiny_configuration_prints_and_writes_its_table(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'off_model.md'
    code = bench.main(['--plants', 'paper model,delay 1 sample', '--encoders', 'exact',
                       '--gains', '10', '--motors', '0', '--duration', '0.3', '--jobs', '1',
                       '--out', str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    written = out.read_text()
    assert written == printed
    assert written.startswith("# The closed loop off the paper's model")
    assert '--plants' in written and 'Date: ' in written and 'Machine: ' in written
    for line in ('| plant | runs | ready | A, B 5 % | signs | covered | rails | rest '
                 '| deviations before ready | all | faults |', '| all plants | 2 |'):
        assert line in written
    rows = [line for line in written.splitlines() if line.startswith('| paper |')]
    assert len(rows) == 2
    assert '| paper | paper model | exact | 10 |' in rows[0]
    assert '| paper | delay 1 sample | exact | 10 |' in rows[1]
    # 0.3 s is too short to settle: the motor is still on its way to the target.
    assert all(row.endswith('| **no** | - |') for row in rows)
    assert all(line.endswith(' | 0 |') for line in written.splitlines()
               if line.startswith(('| paper model |', '| delay 1 sample |', '| all plants |')))


def test_the_family_runs_the_plants_it_names() -> None:
    paper = MotorParameters()
    assert bench.PLANTS['paper model'](paper) == PlantOptions()
    assert bench.PLANTS['lag 0.5 ms'](paper) == PlantOptions(electrical_lag=5e-4)
    assert bench.PLANTS['delay 1 sample'](paper) == PlantOptions(command_delay=1)
    assert bench.PLANTS['breakaway 1.3'](paper) == PlantOptions(breakaway_ratio=1.3)
    assert bench.PLANTS['asymmetry -25 %'](paper) == PlantOptions(friction_asymmetry=-0.25)
    assert bench.PLANTS['offset 0.2 V'](paper) == PlantOptions(offset=0.2 * paper.A)


@pytest.mark.parametrize(('noise', 'counts', 'tolerance'),
                         [(0.0, 2000, 3 * 6.283185307179586 / (2000 * 50)),
                          (1e-3, 0, 3e-3), (0.0, 0, 1e-4)],
                         ids=['counts', 'noise', 'exact'])
def test_rest_tolerance(noise: float, counts: int, tolerance: float) -> None:
    assert bench.rest_tolerance(noise, counts) == pytest.approx(tolerance, rel=1e-15)


def test_the_papers_model_noise_free_passes_every_check() -> None:
    """The paper's case the estimator is exact on: a check that fails it is a wrong check."""
    row = bench.evaluate(('paper', MotorParameters(), 'paper model', 'exact', 10.0, 0, 2.0, {}))
    assert row['checks'] == dict.fromkeys(bench.CHECKS, True)
    assert row['pass'] is True and row['fault'] is None


def test_the_deviations_before_ready_cover_where_two_windows_publish_them() -> None:
    """The paper's motor behind 1e-3 rad at a = 20 with the command one sample late.

    Ready at 0.73 s; from the second window on the estimator publishes deviations, and the
    first window's A is 16 % high, B 41 % low, ten of the noise's deviations off: the
    windows' scatter with Student's factor covers it.
    """
    row = bench.evaluate(('paper', MotorParameters(), 'delay 1 sample', 'noise 1e-3 rad',
                          20.0, 0, 0.8, {}))
    assert row['t_ready'] is not None
    assert row['published'] > 100
    assert row['checks']['covered']


def test_an_output_error_fit_before_ready_is_reported_with_deviations_that_cover_it() -> None:
    """Motor 1 of the benchmark behind 1e-3 rad at a = 10, the command one sample late.

    From 0.27 s the stage's fit is the reported estimate; its own deviations claim a tenth
    of its B's error (B 5 % low, ten of them), the windows' scatter shows it: the reported
    deviations are the windows' plus a third of the difference.
    """
    params, seeds = bench.motors(2, 1)[0]  # seeds per encoder: exact, noise, counts
    row = bench.evaluate(('random 1', params, 'delay 1 sample', 'noise 1e-3 rad', 10.0,
                          seeds[1], 0.8, {}))
    assert row['t_ready'] is not None
    assert row['published'] > 100
    assert row['checks']['covered']
