"""Tests of BezierReference against its Bernstein definition and closed form."""

import dataclasses
import math

from adaptive_pd import BezierReference
import numpy as np
from numpy.testing import assert_allclose
import pytest

CASES = [
    BezierReference(),
    BezierReference(start=-0.3, end=2.5, start_time=0.25, duration=0.4),
    BezierReference(start=1.0, end=-1.0, start_time=-1.0, duration=3.0),
]
IDS = ['paper-default', 'short-late', 'backwards']


def bernstein(ref: BezierReference, s: float) -> float:
    """Degree-8 Bezier curve with P0..P3 = start, P4 = mid, P5..P8 = end, at s in [0, 1]."""
    points = [ref.start] * 4 + [(ref.start + ref.end) / 2.0] + [ref.end] * 4
    return sum(p * math.comb(8, k) * s ** k * (1.0 - s) ** (8 - k)
               for k, p in enumerate(points))


def times(ref: BezierReference, count: int = 201) -> np.ndarray:
    return ref.start_time + ref.duration * np.linspace(0.0, 1.0, count)


def test_defaults_are_the_paper_offset() -> None:
    ref = BezierReference()
    assert (ref.start, ref.end, ref.start_time, ref.duration) == (0.2, 1.2, 0.0, 1.0)
    assert ref.end_time == 1.0
    assert ref(0.0) == (0.2, 0.0)


@pytest.mark.parametrize('ref', CASES, ids=IDS)
def test_equals_degree_8_bernstein_form_and_closed_polynomial(ref: BezierReference) -> None:
    for t in times(ref):
        s = (t - ref.start_time) / ref.duration
        closed = ref.start + (ref.end - ref.start) * (
            35 * s ** 4 - 84 * s ** 5 + 70 * s ** 6 - 20 * s ** 7)
        position, _ = ref(float(t))
        assert_allclose(position, bernstein(ref, s), rtol=0, atol=1e-12)
        assert_allclose(position, closed, rtol=0, atol=1e-12)


@pytest.mark.parametrize('ref', CASES, ids=IDS)
def test_end_conditions_rest_to_rest(ref: BezierReference) -> None:
    h = 1e-4 * ref.duration
    for t, position in ((ref.start_time, ref.start), (ref.end_time, ref.end)):
        p, v = ref(t)
        assert_allclose(p, position, rtol=0, atol=1e-12)
        assert_allclose(v, 0.0, atol=1e-12)
        assert_allclose(ref.acceleration(t), 0.0, atol=1e-12)
    # Jerk at both ends: one-sided difference of the acceleration, which is O(s^2) there.
    stroke = abs(ref.end - ref.start)
    scale = 420.0 * stroke / ref.duration ** 3
    assert abs(ref.acceleration(ref.start_time + h) / h) < 1e-3 * scale
    assert abs(ref.acceleration(ref.end_time - h) / h) < 1e-3 * scale


@pytest.mark.parametrize('ref', CASES, ids=IDS)
def test_constant_outside_the_move(ref: BezierReference) -> None:
    for t in (ref.start_time - 10.0, ref.start_time - 1e-9):
        assert ref(t) == (ref.start, 0.0)
        assert ref.acceleration(t) == 0.0
    for t in (ref.end_time + 1e-9, ref.end_time + 10.0):
        assert ref(t) == (ref.end, 0.0)
        assert ref.acceleration(t) == 0.0


@pytest.mark.parametrize('ref', CASES, ids=IDS)
def test_derivatives_match_central_differences(ref: BezierReference) -> None:
    h = 1e-6 * ref.duration
    stroke = abs(ref.end - ref.start)
    for t in times(ref, 101)[1:-1]:
        t = float(t)
        velocity = ref(t)[1]
        fd_velocity = (ref(t + h)[0] - ref(t - h)[0]) / (2 * h)
        fd_acceleration = (ref(t + h)[1] - ref(t - h)[1]) / (2 * h)
        # Truncation h^2 |f'''| / 6 is ~1e-11; round-off eps * |theta| / h is ~1e-10.
        assert_allclose(fd_velocity, velocity, rtol=0, atol=1e-8 * stroke / ref.duration)
        assert_allclose(fd_acceleration, ref.acceleration(t), rtol=0,
                        atol=1e-7 * stroke / ref.duration ** 2)


@pytest.mark.parametrize('ref', CASES, ids=IDS)
def test_point_symmetric_about_the_midpoint(ref: BezierReference) -> None:
    for s in np.linspace(0.0, 1.0, 51):
        early = ref.start_time + s * ref.duration
        late = ref.start_time + (1.0 - s) * ref.duration
        assert_allclose(ref(early)[0] - ref.start, ref.end - ref(late)[0], atol=1e-12)
        assert_allclose(ref(early)[1], ref(late)[1], atol=1e-12)
        assert_allclose(ref.acceleration(early), -ref.acceleration(late), atol=1e-9)
    middle = ref.start_time + ref.duration / 2
    assert_allclose(ref(middle)[0], (ref.start + ref.end) / 2, atol=1e-12)


@pytest.mark.parametrize('ref', CASES, ids=IDS)
def test_monotonic_with_peak_velocity_at_midpoint(ref: BezierReference) -> None:
    direction = math.copysign(1.0, ref.end - ref.start)
    samples = [ref(float(t)) for t in times(ref, 2001)]
    positions = np.array([p for p, _ in samples])
    velocities = np.array([v for _, v in samples])
    assert np.all(direction * np.diff(positions) >= 0.0)
    assert np.all(direction * velocities >= 0.0)
    peak = 35.0 / 16.0 * (ref.end - ref.start) / ref.duration
    assert_allclose(ref(ref.start_time + ref.duration / 2)[1], peak, rtol=1e-12)
    assert np.max(np.abs(velocities)) <= abs(peak) * (1 + 1e-12)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'duration': 0.0}, r'duration = 0\.0 s must be > 0'),
        ({'duration': -1.0}, r'duration = -1\.0 s must be > 0'),
        ({'duration': math.inf}, r'duration = inf s must be finite'),
        ({'start': math.nan}, r'start = nan rad must be finite'),
        ({'end': -math.inf}, r'end = -inf rad must be finite'),
        ({'start_time': math.nan}, r'start_time = nan s must be finite'),
    ],
    ids=['zero-duration', 'negative-duration', 'inf-duration', 'nan-start', 'inf-end',
         'nan-start-time'])
def test_invalid_parameters_raise(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BezierReference(**kwargs)


@pytest.mark.parametrize('t', [math.nan, math.inf, -math.inf], ids=['nan', 'inf', '-inf'])
def test_non_finite_time_raises(t: float) -> None:
    ref = BezierReference()
    with pytest.raises(ValueError, match='t = .* s must be finite'):
        ref(t)
    with pytest.raises(ValueError, match='t = .* s must be finite'):
        ref.acceleration(t)


def test_frozen() -> None:
    ref = BezierReference()
    with pytest.raises(dataclasses.FrozenInstanceError):
        ref.end = 2.0  # type: ignore[misc]
