"""Tests of the encoder model: resolution, quantization, noise statistics, reproducibility."""

from __future__ import annotations

import dataclasses
import math
import re
import sys

from dc_motor_sim import Encoder, EncoderParameters
from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.random import Generator, PCG64
from numpy.testing import assert_allclose
import pytest

PROPERTY_SETTINGS = settings(max_examples=200, deadline=None)
# Positions [rad] for the property tests: many turns of the output, both signs.
POSITIONS = st.floats(-1e4, 1e4)


@pytest.mark.parametrize(('counts', 'gear_ratio', 'expected'),
                         [(1000, 50.0, 2.0 * math.pi / 50000.0),
                          (4096, 1.0, 2.0 * math.pi / 4096.0),
                          (500, 12.5, 2.0 * math.pi / 6250.0),
                          (0, 50.0, 0.0)],
                         ids=['table1_gear', 'direct_drive', 'fractional_gear', 'ideal'])
def test_resolution(counts: int, gear_ratio: float, expected: float) -> None:
    params = EncoderParameters(counts_per_revolution=counts, gear_ratio=gear_ratio)
    assert_allclose(params.resolution, expected, rtol=1e-15)


def test_defaults() -> None:
    params = EncoderParameters()
    assert (params.counts_per_revolution, params.gear_ratio, params.noise_std, params.seed) == (
        0, 50.0, 0.0, 0)
    assert params.resolution == 0.0


@pytest.mark.parametrize(
    ('field', 'value', 'error', 'pattern'),
    [
        ('counts_per_revolution', -1, ValueError, '>= 0'),
        ('counts_per_revolution', 1000.0, TypeError, 'must be an integer'),
        ('counts_per_revolution', True, TypeError, 'must be an integer'),
        ('gear_ratio', 0.0, ValueError, '> 0'),
        ('gear_ratio', -50.0, ValueError, '> 0'),
        ('gear_ratio', math.nan, ValueError, '> 0'),
        ('gear_ratio', math.inf, ValueError, '> 0'),
        ('noise_std', -1e-3, ValueError, '>= 0'),
        ('noise_std', math.nan, ValueError, '>= 0'),
        ('noise_std', '1e-3', TypeError, 'must be a real number'),
        ('seed', -1, ValueError, '>= 0'),
        ('seed', 1.5, TypeError, 'must be an integer'),
    ],
    ids=lambda case: case.__name__ if isinstance(case, type) else str(case))
def test_encoder_parameters_reject_bad_values(field: str, value: object, error: type,
                                              pattern: str) -> None:
    with pytest.raises(error, match=rf'EncoderParameters\.{field}.*{re.escape(pattern)}'):
        EncoderParameters(**{field: value})  # type: ignore[arg-type]


def test_encoder_parameters_store_python_types() -> None:
    params = EncoderParameters(counts_per_revolution=np.int64(1000),  # type: ignore
                               gear_ratio=50, noise_std=np.float64(1e-3),
                               seed=np.uint32(7))  # type: ignore
    assert [type(value) for value in (params.counts_per_revolution, params.gear_ratio,
                                      params.noise_std, params.seed)] == [int, float, float, int]


def test_encoder_requires_encoder_parameters() -> None:
    with pytest.raises(TypeError, match='params must be an EncoderParameters'):
        Encoder({'noise_std': 1e-3})  # type: ignore[arg-type]


@given(POSITIONS)
@PROPERTY_SETTINGS
def test_ideal_noiseless_encoder_is_exact(position: float) -> None:
    assert Encoder().measure(position) == position


@pytest.mark.parametrize('counts', [1, 1000, 4096], ids=['one_count', 'table1_1000', '4096'])
@given(position=POSITIONS)
@PROPERTY_SETTINGS
def test_quantization(counts: int, position: float) -> None:
    encoder = Encoder(EncoderParameters(counts_per_revolution=counts))
    resolution = encoder.params.resolution
    reading = encoder.measure(position)
    assert reading == round(reading / resolution) * resolution, 'not a multiple'
    # Half a count, plus the rounding of position / resolution and of count * resolution.
    slack = 4.0 * sys.float_info.epsilon * (abs(position) + abs(reading))
    assert abs(reading - position) <= resolution / 2.0 + slack
    assert encoder.measure(reading) == reading, 'quantization should be idempotent'


def test_quantization_rounds_half_to_even() -> None:
    encoder = Encoder(EncoderParameters(counts_per_revolution=4096, gear_ratio=1.0))
    resolution = encoder.params.resolution
    for half_counts, counts in [(2.5, 2), (3.5, 4), (-2.5, -2), (0.5, 0)]:
        position = half_counts * resolution
        assert position / resolution == half_counts  # an exact tie
        assert encoder.measure(position) == counts * resolution


def test_non_finite_position_raises() -> None:
    encoder = Encoder(EncoderParameters(counts_per_revolution=1000, noise_std=1e-3))
    for position in [math.nan, math.inf, -math.inf]:
        with pytest.raises(ValueError, match=r'position must be finite \[rad\]'):
            encoder.measure(position)


@pytest.mark.parametrize('counts', [0, 1000], ids=['ideal', 'quantized'])
def test_noise_statistics(counts: int) -> None:
    noise_std = 1e-3  # rad, as in section 4 of the paper
    samples = 100_000
    encoder = Encoder(EncoderParameters(counts_per_revolution=counts, noise_std=noise_std,
                                        seed=2024))
    quiet = Encoder(EncoderParameters(counts_per_revolution=counts))
    position = 0.3217
    errors = np.array([encoder.measure(position) for _ in range(samples)])
    errors -= quiet.measure(position)
    # Five standard errors: of the mean, of the sample standard deviation (Gaussian data), and
    # of the fraction within one standard deviation (binomial, p = erf(1 / sqrt 2)).
    assert abs(errors.mean()) <= 5.0 * noise_std / math.sqrt(samples)
    assert abs(errors.std(ddof=1) - noise_std) <= 5.0 * noise_std / math.sqrt(2 * (samples - 1))
    inside = math.erf(1.0 / math.sqrt(2.0))
    assert abs(np.mean(np.abs(errors) <= noise_std) - inside) <= 5.0 * math.sqrt(
        inside * (1.0 - inside) / samples)


def test_noise_is_the_documented_pcg64_stream() -> None:
    noise_std = 1e-3
    encoder = Encoder(EncoderParameters(noise_std=noise_std, seed=42))
    rng = Generator(PCG64(42))
    expected = [noise_std * float(rng.standard_normal()) for _ in range(1000)]
    assert [encoder.measure(0.0) for _ in range(1000)] == expected


def test_same_seed_same_readings_bit_for_bit() -> None:
    params = EncoderParameters(counts_per_revolution=1000, noise_std=1e-3, seed=7)
    positions = np.linspace(-3.0, 3.0, 500)
    first = [Encoder(params).measure(position) for position in positions[:1]]
    one, two = Encoder(params), Encoder(params)
    readings_one = [one.measure(position) for position in positions]
    readings_two = [two.measure(position) for position in positions]
    assert readings_one == readings_two
    assert readings_one[:1] == first
    other = Encoder(EncoderParameters(counts_per_revolution=1000, noise_std=1e-3, seed=8))
    assert [other.measure(position) for position in positions] != readings_one


def test_reset_restarts_the_noise_sequence() -> None:
    encoder = Encoder(EncoderParameters(noise_std=1e-3, seed=3))
    first = [encoder.measure(1.0) for _ in range(100)]
    second = [encoder.measure(1.0) for _ in range(100)]
    assert first != second
    encoder.reset()
    assert [encoder.measure(1.0) for _ in range(100)] == first


# Fault injection: a frozen encoder ----------------------------------------------------------

def test_frozen_encoder_repeats_its_last_reading_from_the_freeze_on() -> None:
    params = EncoderParameters(counts_per_revolution=2000, noise_std=1e-3, seed=5,
                               frozen_from=0.5)
    healthy = Encoder(dataclasses.replace(params, frozen_from=math.inf))
    frozen = Encoder(params)
    times = np.arange(1000) * 1e-3
    positions = 3.0 * np.sin(times)
    readings = [frozen.measure(float(x), float(t)) for x, t in zip(positions, times)]
    expected = [healthy.measure(float(x)) for x in positions[:500]]
    assert readings[:500] == expected
    assert readings[500:] == [expected[-1]] * 500
    frozen.reset()
    assert frozen.measure(float(positions[0]), 0.0) == expected[0]


def test_encoder_frozen_from_the_start_repeats_its_first_reading() -> None:
    encoder = Encoder(EncoderParameters(noise_std=1e-3, seed=1, frozen_from=0.0))
    first = encoder.measure(0.25, 0.0)
    assert first != 0.25
    assert [encoder.measure(x, 1e-3 * k) for k, x in enumerate([1.0, -2.0, 3.0], 1)] == (
        [first] * 3)


def test_frozen_encoder_needs_the_time() -> None:
    encoder = Encoder(EncoderParameters(frozen_from=1.0))
    with pytest.raises(ValueError, match=r'time must be given \[s\]'):
        encoder.measure(0.0)
    with pytest.raises(ValueError, match=r'time must be given \[s\]'):
        encoder.measure(0.0, math.nan)
    assert Encoder().measure(0.5, 123.0) == 0.5


@pytest.mark.parametrize('value', [-1e-3, math.nan, -math.inf], ids=str)
def test_frozen_from_rejects_bad_values(value: float) -> None:
    with pytest.raises(ValueError, match=r'EncoderParameters\.frozen_from.*>= 0'):
        EncoderParameters(frozen_from=value)
    assert EncoderParameters(frozen_from=2).frozen_from == 2.0
