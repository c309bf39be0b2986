"""The sources pass flake8 as ament_flake8 runs it, and the pure cores pass mypy --strict.

flake8 reads the repository's .flake8 (ament_flake8's settings; it excludes the colcon build,
install and log folders). mypy checks the cores that import neither rclpy nor any ROS
package, so that it needs no stubs of ROS.
"""

from pathlib import Path
import subprocess
import sys
from typing import List

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = Path('ros2_ws') / 'src'

FLAKE8_TARGETS = [str(SRC), 'scripts', 'tests', 'conftest.py']

TYPED_CORES = [
    str(SRC / package / package / f'{module}.py')
    for package, modules in (
        ('algebraic_estimator',
         ('estimator', 'base', 'estimator_settings', 'estimates', 'noise', 'identification',
          'friction', 'near_rest', 'hybrid', 'identifier', 'states', 'kernels', 'numerical',
          'output_error', 'output_error_filter', 'held_step', 'pooling', 'readiness',
          'settings', 'sample_period', 'stamped', 'window_solution', 'estimate_channels',
          'warm_up', '__init__')),
        ('adaptive_pd', ('control', 'control_parameters', 'law', 'noise_bands', 'signals',
                         'switching', 'fault', 'motion_model', 'breakaway', 'reference',
                         'safety', 'safety_settings', 'settings', 'warm_up', '__init__')),
        ('dc_motor_sim', ('motor', 'plant_parameters', 'encoder', 'lag', 'settings',
                          'command_counters', '__init__')),
        ('dc_motor_common', ('parameters', 'hybrid_motion')),
    )
    for module in modules
]


def run(args: List[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=timeout, check=False)


def test_flake8_is_clean() -> None:
    result = run(['flake8', *FLAKE8_TARGETS], timeout=240.0)
    code = result.returncode
    assert code == 0, f'flake8 findings:\n{result.stdout}'


def test_mypy_strict_is_clean_on_the_cores(tmp_path_factory: pytest.TempPathFactory) -> None:
    for path in TYPED_CORES:
        assert (ROOT / path).is_file(), path
    cache = tmp_path_factory.mktemp('mypy_cache')
    result = run(['mypy', '--strict', '--ignore-missing-imports', '--cache-dir', str(cache),
                  *TYPED_CORES], timeout=240.0)
    code = result.returncode
    assert code == 0, f'mypy findings:\n{result.stdout}'
