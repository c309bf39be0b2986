"""ParameterSet walks the settings dataclasses and rebuilds them from ROS values, no rclpy."""

from __future__ import annotations

from dataclasses import dataclass, field
import math

from dc_motor_common.parameters import group, parameter, ParameterSet, ParameterSettings
import pytest


@dataclass(frozen=True)
class Sensor:
    """A nested dataclass that knows only its field names."""

    counts: int = parameter(0, 'Counts per revolution; 0 is no quantization.', 'counts',
                            lower=0)
    noise_std: float = parameter(0.0, 'Noise of the reading.', 'rad', lower=0.0)
    frozen_from: float = parameter(math.inf, 'Frozen from this time on.', 's', lower=0.0)
    low: float = parameter(0.0, 'Lower end.', 'rad')
    high: float = parameter(1.0, 'Upper end.', 'rad')

    def __post_init__(self) -> None:
        if self.counts < 0:
            raise ValueError(f'counts = {self.counts!r} must be >= 0')
        if not self.high > self.low:
            raise ValueError(f'high = {self.high!r} must be > low = {self.low!r}')


@dataclass(frozen=True)
class Settings(ParameterSettings):
    """A settings class: a group, scalars, a renamed field."""

    sensor: Sensor = group(Sensor, 'sensor.', names={'frozen_from': 'fault.frozen_from'})
    sample_time: float = parameter(0.001, 'Sample period.', 's', lower=1e-6, upper=1.0,
                                   constraints='> 0')
    mode: str = parameter('lockstep', 'How steps are timed.', constraints="'lockstep'")
    publish_clock: bool = parameter(True, 'Publish /clock.')
    timeout: float = parameter(0.1, 'Timeout.', 's', lower=0.0, read_only=False,
                               name='lockstep.timeout')

    def __post_init__(self) -> None:
        if not self.sample_time > 0.0:
            raise ValueError(f'sample_time = {self.sample_time!r} is out of range')


PARAMETERS = ParameterSet(Settings)


def test_names_follow_the_fields_with_prefix_and_renames() -> None:
    assert PARAMETERS.names == (
        'sensor.counts', 'sensor.noise_std', 'fault.frozen_from', 'sensor.low', 'sensor.high',
        'sample_time', 'mode', 'publish_clock', 'lockstep.timeout')
    assert PARAMETERS['fault.frozen_from'].path == ('sensor', 'frozen_from')
    assert PARAMETERS.defaults() == {
        'sensor.counts': 0, 'sensor.noise_std': 0.0, 'fault.frozen_from': math.inf,
        'sensor.low': 0.0, 'sensor.high': 1.0, 'sample_time': 0.001, 'mode': 'lockstep',
        'publish_clock': True, 'lockstep.timeout': 0.1}


def test_types_ranges_and_texts() -> None:
    types = {item.name: item.type_name for item in PARAMETERS.parameters}
    assert (types['sensor.counts'], types['sample_time'], types['mode'],
            types['publish_clock']) == ('integer', 'double', 'string', 'bool')
    assert PARAMETERS['sensor.counts'].bounds == (0, 2 ** 63 - 1)
    assert PARAMETERS['sensor.noise_std'].bounds == (0.0, math.inf)
    assert PARAMETERS['sample_time'].bounds == (1e-6, 1.0)
    assert PARAMETERS['sensor.low'].bounds is None
    assert PARAMETERS['publish_clock'].bounds is None
    assert PARAMETERS['sample_time'].spec.text == 'Sample period. [s]'
    assert PARAMETERS['mode'].spec.text == 'How steps are timed.'
    assert [item.name for item in PARAMETERS.parameters if not item.spec.read_only] == [
        'lockstep.timeout']


def test_values_and_build_are_inverse() -> None:
    changed = {'sensor.counts': 4096, 'fault.frozen_from': 2.0, 'sample_time': 0.002,
               'mode': 'x', 'lockstep.timeout': 0.0, 'timeout': 'not a parameter: ignored'}
    settings = PARAMETERS.build(changed)
    assert settings.sensor == Sensor(counts=4096, frozen_from=2.0)
    assert (settings.sample_time, settings.mode, settings.timeout) == (0.002, 'x', 0.0)
    values = PARAMETERS.values(settings)
    assert list(values) == list(PARAMETERS.names)
    assert PARAMETERS.build(values) == settings
    # Missing names come from the base.
    assert PARAMETERS.build({'sensor.noise_std': 1e-3}, base=settings).sensor.counts == 4096
    assert PARAMETERS.build({}) == Settings()


def test_a_settings_class_converts_itself() -> None:
    assert Settings.parameter_set() is Settings.parameter_set()  # walked once
    assert Settings.parameter_set().names == PARAMETERS.names
    settings = Settings.from_parameters({'sensor.counts': 7})
    assert settings == PARAMETERS.build({'sensor.counts': 7})
    assert settings.parameter_values() == PARAMETERS.values(settings)
    assert Settings.from_parameters({'mode': 'y'}, base=settings).sensor.counts == 7


@pytest.mark.parametrize(('values', 'match'), [
    ({'sample_time': 1}, r'^sample_time = 1 has the wrong type: must be double$'),
    ({'publish_clock': 1}, r'^publish_clock = 1 has the wrong type: must be bool$'),
    ({'sensor.counts': 10.0}, r'^sensor\.counts = 10\.0 has the wrong type: must be integer'),
    ({'sensor.counts': -1}, r'^sensor\.counts: counts = -1 must be >= 0$'),
    ({'sensor.high': -1.0}, r'^sensor\.high: high = -1\.0 must be > low'),
    # Each alone is valid: only the combination is refused.
    ({'sensor.low': 0.5, 'sensor.high': 0.2}, r'^sensor\.low, sensor\.high: high = 0\.2'),
    ({'sample_time': 0.0}, r'^sample_time = 0\.0 is out of range$'),
    ({'sample_time': 2.0}, r'^sample_time = 2\.0 is out of range: must be in \[1e-06, 1\] '
     r'\[s\]$'),
    ({'sensor.noise_std': -1e-3}, r'^sensor\.noise_std = -0\.001 is out of range: must be '
     r'in \[0, inf\] \[rad\]$'),
], ids=['int-for-double', 'int-for-bool', 'double-for-int', 'nested-refused',
        'nested-relation', 'nested-combination', 'settings-refused', 'above-range',
        'below-range'])
def test_a_refused_value_names_the_parameter(values: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PARAMETERS.build(values)


def test_a_combination_valid_together_is_accepted() -> None:
    # low = 2.0 alone is above the default high, but not above high = 3.0.
    settings = PARAMETERS.build({'sensor.low': 2.0, 'sensor.high': 3.0})
    assert (settings.sensor.low, settings.sensor.high) == (2.0, 3.0)


def test_a_field_that_is_no_parameter_is_refused() -> None:
    @dataclass(frozen=True)
    class Undescribed:
        described: float = parameter(1.0, 'Described.', 's')
        bare: float = 2.0

    with pytest.raises(TypeError, match=r'^Undescribed\.bare is not described'):
        ParameterSet(Undescribed)

    @dataclass(frozen=True)
    class Nested:
        inner: Sensor = field(default_factory=Sensor)

    with pytest.raises(TypeError, match=r'^Nested\.inner is not described'):
        ParameterSet(Nested)


def test_a_name_used_twice_is_refused() -> None:
    @dataclass(frozen=True)
    class Twice:
        sensor: Sensor = group(Sensor, 'a.')
        other: Sensor = group(Sensor, 'a.')

    with pytest.raises(ValueError, match=r'ROS names used twice: \[.a\.counts.'):
        ParameterSet(Twice)


def test_a_default_that_is_no_ros_value_is_refused() -> None:
    with pytest.raises(TypeError, match='must be a bool, int, float or str'):
        parameter((1.0, 2.0), 'A pair.')
