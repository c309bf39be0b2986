"""node_parameters applies rcl's matching rules to parameter files, without rclpy."""

from pathlib import Path

from dc_motor_common.parameter_files import node_parameters
import pytest


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_wildcards_namespaces_and_file_order(tmp_path: Path) -> None:
    package = _write(tmp_path / 'package.yaml', """
/**:
  ros__parameters:
    a: 10.0
    encoder:
      noise_std: 0.0
""")
    scenario = _write(tmp_path / 'scenario.yaml', """
/**/motor_sim:
  ros__parameters:
    encoder:
      noise_std: 0.001
/**:
  ros__parameters:
    a: 20.0
robot:
  motor_sim:
    ros__parameters:
      duration: 2.0
""")
    values = node_parameters([package, scenario], '/robot/motor_sim')
    # The package's /** is applied first, then /**/motor_sim, then the scenario's /** updates
    # the first key's values; /robot/motor_sim is its own key.
    assert values == {'a': 20.0, 'encoder.noise_std': 0.001, 'duration': 2.0}
    assert node_parameters([package, scenario], '/controller') == {
        'a': 20.0, 'encoder.noise_std': 0.0}
    assert 'duration' not in node_parameters([scenario], '/motor_sim')


@pytest.mark.parametrize('text', ['- 1\n- 2\n', '/**:\n  ros__parameters: [1]\n'],
                         ids=['not-a-mapping', 'parameters-not-a-mapping'])
def test_a_file_that_is_no_parameter_file_is_refused(tmp_path: Path, text: str) -> None:
    with pytest.raises(ValueError, match='parameter file|not a mapping'):
        node_parameters([_write(tmp_path / 'bad.yaml', text)], '/motor_sim')
