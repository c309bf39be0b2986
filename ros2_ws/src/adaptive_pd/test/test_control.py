"""Tests of the adaptive PD control law: gains, law, compensation, switching, closed loop.

The closed-loop tests integrate the paper's plant theta'' = A V - B theta' - mu sign(theta')
with stiction (stuck while theta' = 0 and |A V| <= mu) exactly: between control samples the
voltage is held, the plant is linear on each side of theta' = 0, and the zero crossings of
theta' are found in closed form. This is exact (no step-size error) and faster than RK4.
"""

from dataclasses import dataclass, fields
import math
import re
from typing import Callable, Optional

from adaptive_pd import (
    AdaptivePD,
    AdaptivePDParameters,
    BezierReference,
    compensation_sign,
    ControllerState,
    EstimateLike,
    pole_placement_gains,
    SafetySettings,
)
from hypothesis import given, settings, strategies as st
import numpy as np
from numpy.testing import assert_allclose
import pytest

A_TRUE, B_TRUE, MU_TRUE = 61.13, 15.15, 34.74
SAMPLE_TIME_S = 1e-3


@dataclass(frozen=True)
class FakeEstimate:
    """A read-only estimate, as the estimator publishes it."""

    A: float = A_TRUE
    B: float = B_TRUE
    mu: float = MU_TRUE
    velocity: float = 0.0
    acceleration: float = 0.0
    ready: bool = True


NOT_READY = FakeEstimate(A=1.0, B=1.0, mu=0.0, ready=False)


def constant_reference(position: float, velocity: float = 0.0) -> Callable[
        [float], tuple[float, float]]:
    def reference(t: float) -> tuple[float, float]:
        return position, velocity
    return reference


def kp_kv(a: float = 10.0, A: float = A_TRUE, B: float = B_TRUE) -> tuple[float, float]:
    return a * a / A, (2 * a - B) / A


# ---------------------------------------------------------------------------- gains

GAIN_CASES = [(10.0, A_TRUE, B_TRUE), (20.0, A_TRUE, B_TRUE), (10.0, 1.0, 1.0),
              (3.0, 0.5, -2.0), (250.0, 1e3, 400.0), (1e-3, 1e-6, 0.0)]
GAIN_IDS = ['paper-a10', 'paper-a20', 'initial-A0B0', 'negative-B', 'fast', 'tiny']


@pytest.mark.parametrize(('a', 'A', 'B'), GAIN_CASES, ids=GAIN_IDS)
def test_pole_placement_formula(a: float, A: float, B: float) -> None:
    kp, kv = pole_placement_gains(a, A, B)
    assert_allclose((kp, kv), (a * a / A, (2 * a - B) / A), rtol=1e-15)


@pytest.mark.parametrize(('a', 'A', 'B'), GAIN_CASES, ids=GAIN_IDS)
def test_closed_loop_has_a_double_pole_at_minus_a(a: float, A: float, B: float) -> None:
    kp, kv = pole_placement_gains(a, A, B)
    # s^2 + (kv A + B) s + kp A (paper eq. 43) must be (s + a)^2.
    coefficients = np.array([1.0, kv * A + B, kp * A])
    assert_allclose(coefficients, [1.0, 2 * a, a * a], rtol=1e-12)
    # Same with the state matrix of theta'' = -B theta' + A V, V = -kp theta - kv theta'.
    closed_loop = np.array([[0.0, 1.0], [-A * kp, -B - A * kv]])
    # A double root is only found to ~sqrt(eps) relative precision.
    for poles in (np.roots(coefficients), np.linalg.eigvals(closed_loop)):
        assert_allclose(poles.real, [-a, -a], rtol=1e-6)
        assert_allclose(poles.imag, [0.0, 0.0], atol=1e-6 * a)


@pytest.mark.parametrize(
    ('a', 'A', 'B', 'match'),
    [
        (10.0, 0.0, 1.0, r'A = 0\.0 rad/\(V s\^2\) must be > 0'),
        (10.0, -61.13, 15.15, r'A = -61\.13 rad/\(V s\^2\) must be > 0'),
        (0.0, 1.0, 1.0, r'a = 0\.0 1/s must be > 0'),
        (-5.0, 1.0, 1.0, r'a = -5\.0 1/s must be > 0'),
        (math.nan, 1.0, 1.0, r'a = nan must be finite'),
        (10.0, math.inf, 1.0, r'A = inf must be finite'),
        (10.0, 1.0, -math.inf, r'B = -inf must be finite'),
        (7.575, A_TRUE, B_TRUE, r'kv <= 0 because a <= B/2: a = 7\.575 1/s, B = 15\.15'),
        (5.0, A_TRUE, B_TRUE, r'kv <= 0 because a <= B/2.*needs a > B/2 = 7\.575 1/s'),
        (1e300, 1e-300, 0.0, r'gains overflow'),
    ],
    ids=['A-zero', 'A-negative', 'a-zero', 'a-negative', 'a-nan', 'A-inf', 'B-inf',
         'a-equals-B/2', 'a-below-B/2', 'overflow'])
def test_pole_placement_rejects(a: float, A: float, B: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        pole_placement_gains(a, A, B)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'a': 0.0}, r'a = 0\.0 1/s must be > 0'),
        ({'a': math.inf}, r'a = inf 1/s must be finite'),
        ({'A0': -1.0}, r'A0 = -1\.0 rad/\(V s\^2\) must be > 0'),
        ({'B0': math.nan}, r'B0 = nan 1/s must be finite'),
        ({'a': 1.0, 'B0': 2.0}, r'a = 1\.0 1/s must be > B0/2 = 1 1/s'),
        ({'voltage_limit': 0.0}, r'voltage_limit = 0\.0 V must be > 0'),
        ({'voltage_limit': math.nan}, r'voltage_limit = nan V must be finite'),
        ({'velocity_band': -0.1}, r'velocity_band = -0\.1 rad/s must be >= 0'),
        ({'command_band': math.inf}, r'command_band = inf V must be finite'),
        ({'compensation': 1}, r'compensation = 1 must be a bool'),
        ({'position_source': 'filtered'},
         r"position_source = 'filtered' must be one of 'estimate', 'measured'"),
        ({'refine_tolerance': -0.1}, r'refine_tolerance = -0\.1 - must be >= 0'),
        ({'chatter_samples': 2.5}, r'chatter_samples = 2\.5 must be an integer >= 0'),
    ],
    ids=['a-zero', 'a-inf', 'A0-negative', 'B0-nan', 'a-below-B0/2', 'limit-zero',
         'limit-nan', 'velocity-band-negative', 'command-band-inf', 'compensation-int',
         'position-source', 'refine-negative', 'chatter-float'])
def test_parameters_are_validated(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        AdaptivePDParameters(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=match):
        AdaptivePD(**kwargs)  # type: ignore[arg-type]


def test_zero_bands_are_allowed_and_mean_the_plain_sign() -> None:
    assert AdaptivePDParameters(velocity_band=0.0, command_band=0.0).command_band == 0.0
    assert compensation_sign(1e-12, -5.0, 0.0, 0.0) == 1.0
    assert compensation_sign(0.0, -1e-12, 0.0, 0.0) == -1.0
    assert compensation_sign(0.0, 0.0, 0.0, 0.0) == 0.0


def test_initial_state_uses_gains_from_A0_B0() -> None:
    controller = AdaptivePD()
    state = controller.state
    assert controller.parameters == AdaptivePDParameters()
    assert controller.parameters.initial_gains == (100.0, 19.0)
    assert (state.kp, state.kv) == (100.0, 19.0)
    assert (state.model_A, state.model_B, state.model_mu) == (1.0, 1.0, 0.0)
    assert not state.switched and not state.compensation_on and state.switch_count == 0
    assert state.reason.startswith('initial gains from A0, B0')
    assert state.voltage == 0.0 and not state.held
    assert math.isnan(state.t)
    assert isinstance(controller.reference, BezierReference)


def test_state_is_read_only() -> None:
    controller = AdaptivePD()
    with pytest.raises(AttributeError):
        controller.state = controller.state  # type: ignore[misc]
    with pytest.raises(AttributeError):
        controller.state.voltage = 1.0  # type: ignore[misc]


def test_from_parameters_matches_keywords() -> None:
    parameters = AdaptivePDParameters(a=12.0, A0=2.0, B0=3.0, voltage_limit=5.0,
                                      compensation=False, velocity_band=0.2,
                                      command_band=0.01)
    controller = AdaptivePD.from_parameters(parameters)
    assert controller.parameters == parameters
    assert (controller.state.kp, controller.state.kv) == pole_placement_gains(12.0, 2.0, 3.0)


# ---------------------------------------------------------------------------- law

def test_law_before_identification_is_pd_without_compensation() -> None:
    controller = AdaptivePD(reference=constant_reference(0.01, 0.002))
    voltage = controller.update(0.5, 0.009, FakeEstimate(velocity=0.001, ready=False))
    expected = 100.0 * 0.001 + 19.0 * (0.002 - 0.001)
    assert_allclose(voltage, expected, rtol=1e-12)
    state = controller.state
    assert_allclose(state.error, 0.001, rtol=1e-9)
    assert state.compensation_voltage == 0.0 and not state.compensation_on
    assert state.pd_voltage == state.voltage_unsaturated == voltage
    assert (state.t, state.reference_position, state.reference_velocity) == (0.5, 0.01, 0.002)
    assert (state.position, state.velocity) == (0.009, 0.001)


def test_default_reference_gives_the_paper_initial_error() -> None:
    controller = AdaptivePD()
    voltage = controller.update(0.0, 0.0, None)
    assert controller.state.error == 0.2
    assert controller.state.voltage_unsaturated == 100.0 * 0.2
    assert voltage == 10.0 and controller.state.saturated


@pytest.mark.parametrize('limit', [10.0, 3.0], ids=['paper-10V', '3V'])
def test_saturation_is_memoryless(limit: float) -> None:
    controller = AdaptivePD(reference=constant_reference(0.0), voltage_limit=limit)
    assert controller.update(0.0, -1.0, NOT_READY) == limit
    assert controller.state.saturated and controller.state.voltage_unsaturated == 100.0
    assert controller.update(0.001, 1.0, NOT_READY) == -limit
    assert controller.state.saturated
    # Right after saturation the command is the plain law of the current inputs.
    small = controller.update(0.002, 0.01, NOT_READY)
    fresh = AdaptivePD(reference=constant_reference(0.0), voltage_limit=limit)
    assert small == fresh.update(0.002, 0.01, NOT_READY) == pytest.approx(-1.0)
    assert not controller.state.saturated


# ---------------------------------------------------------------------------- compensation

@pytest.mark.parametrize(
    ('velocity', 'pd_voltage', 'expected'),
    [
        (1.0, -3.0, 1.0), (0.1, 0.0, 1.0), (-0.1, 5.0, -1.0), (-7.0, 0.0, -1.0),
        (0.0, 0.005, 1.0), (0.0, 2.0, 1.0), (0.0, -0.005, -1.0), (0.0, 0.0, 0.0),
        (0.0, 0.001, 0.2), (0.05, 0.0, 0.5), (0.05, -0.005, 0.0), (-0.02, 0.0025, -0.2 + 0.4),
    ],
    ids=['moving+', 'band-edge+', 'band-edge-', 'moving-', 'rest-push+', 'rest-push-big',
         'rest-push-', 'rest-zero', 'rest-small', 'half-band', 'braking-mid', 'blend'])
def test_compensation_sign_table(velocity: float, pd_voltage: float, expected: float) -> None:
    assert_allclose(compensation_sign(velocity, pd_voltage, 0.1, 0.005), expected, atol=1e-12)


finite = st.floats(min_value=-1e6, max_value=1e6)
bands = st.floats(min_value=1e-4, max_value=10.0)


@settings(database=None, deadline=None, max_examples=300)
@given(finite, finite, bands, bands, st.floats(min_value=-1e-2, max_value=1e-2))
def test_compensation_sign_is_bounded_and_lipschitz(
        velocity: float, pd_voltage: float, velocity_band: float, command_band: float,
        delta: float) -> None:
    sigma = compensation_sign(velocity, pd_voltage, velocity_band, command_band)
    assert -1.0 <= sigma <= 1.0
    moved = compensation_sign(velocity + delta, pd_voltage, velocity_band, command_band)
    pushed = compensation_sign(velocity, pd_voltage + delta, velocity_band, command_band)
    assert abs(moved - sigma) <= 2.0 * abs(delta) / velocity_band + 1e-9
    assert abs(pushed - sigma) <= abs(delta) / command_band + 1e-9


def switched_controller(**kwargs: float) -> AdaptivePD:
    controller = AdaptivePD(**kwargs)  # type: ignore[arg-type]
    controller.update(0.0, 0.0, FakeEstimate())
    assert controller.state.switched
    return controller


@pytest.mark.parametrize(
    ('position', 'velocity', 'sign'),
    [(1.2, 1.0, 1.0), (1.2, -1.0, -1.0), (1.2, 0.5, 1.0), (1.2, -0.1, -1.0),
     (1.1, 0.0, 1.0), (1.3, 0.0, -1.0)],
    ids=['moving+', 'moving-', 'moving+-against-error', 'moving-at-band',
         'rest-error+', 'rest-error-'])
def test_compensation_sign_and_scale_in_the_controller(
        position: float, velocity: float, sign: float) -> None:
    controller = switched_controller()
    controller.update(2.0, position, FakeEstimate(velocity=velocity))
    state = controller.state
    assert state.compensation_on
    assert_allclose(state.compensation_voltage, sign * MU_TRUE / A_TRUE, rtol=1e-12)
    kp, kv = kp_kv()
    assert_allclose(state.pd_voltage, kp * (1.2 - position) - kv * velocity, rtol=1e-12)
    assert state.voltage == state.pd_voltage + state.compensation_voltage


def test_velocity_noise_at_rest_does_not_flip_the_compensation() -> None:
    smooth = switched_controller(velocity_band=0.1, command_band=0.005)
    hard = switched_controller(velocity_band=0.0, command_band=0.0)
    noise = 0.02 * np.resize([1.0, -1.0], 50)  # 0.2 velocity bands, alternating
    outputs = {}
    for name, controller in (('smooth', smooth), ('hard', hard)):
        compensation = []
        for k, velocity in enumerate(noise):
            controller.update(2.0 + k * 1e-3, 1.2, FakeEstimate(velocity=float(velocity)))
            compensation.append(controller.state.compensation_voltage)
        outputs[name] = np.abs(np.diff(compensation))
    # Hard sign: +-mu/A every sample. Smooth sign: at most 2 * 0.2 band of mu/A.
    assert_allclose(outputs['hard'], 2 * MU_TRUE / A_TRUE, rtol=1e-12)
    assert np.max(outputs['smooth']) <= 0.4 * MU_TRUE / A_TRUE


def test_compensation_disabled_keeps_identified_gains_only() -> None:
    controller = switched_controller(compensation=False)
    controller.update(2.0, 1.1, FakeEstimate(velocity=1.0))
    state = controller.state
    assert state.switched and not state.compensation_on
    assert state.compensation_voltage == 0.0
    assert (state.kp, state.kv) == kp_kv()


def test_negative_mu_is_clipped_to_no_compensation() -> None:
    controller = AdaptivePD()
    controller.update(0.0, 0.0, FakeEstimate(mu=-0.5, velocity=1.0))
    state = controller.state
    assert state.switched and state.model_mu == 0.0 and state.compensation_voltage == 0.0
    assert 'mu < 0 clipped to 0' in state.reason


# ---------------------------------------------------------------------------- switching

def test_switches_exactly_once_per_rising_edge() -> None:
    controller = AdaptivePD()
    ready = [False, False, True, True, True, False, False, True, True, False, True]
    counts, switched = [], []
    for k, flag in enumerate(ready):
        controller.update(k * 1e-3, 0.0, FakeEstimate(ready=flag))
        counts.append(controller.state.switch_count)
        switched.append(controller.state.switched)
    assert counts == [0, 0, 1, 1, 1, 1, 1, 2, 2, 2, 3]
    assert switched == ready
    assert controller.state.reason.startswith('switched: estimator ready with A = 61.13')


def test_ready_from_the_first_sample_switches_at_once() -> None:
    controller = AdaptivePD()
    controller.update(0.0, 0.0, FakeEstimate())
    state = controller.state
    assert state.switched and state.compensation_on and state.switch_count == 1
    assert (state.kp, state.kv) == kp_kv()
    assert (state.model_A, state.model_B, state.model_mu) == (A_TRUE, B_TRUE, MU_TRUE)


def test_latched_gains_ignore_later_estimates_while_ready() -> None:
    controller = AdaptivePD()
    controller.update(0.0, 0.0, FakeEstimate())
    latched = controller.state
    for k, (A, B, mu) in enumerate([(30.0, 5.0, 10.0), (90.0, 19.9, 60.0), (1e-3, -4.0, 0.0)]):
        controller.update(0.01 * (k + 1), 1.2, FakeEstimate(A=A, B=B, mu=mu, velocity=1.0))
        state = controller.state
        assert (state.kp, state.kv) == (latched.kp, latched.kv)
        assert (state.model_A, state.model_B, state.model_mu) == (A_TRUE, B_TRUE, MU_TRUE)
        assert_allclose(state.compensation_voltage, MU_TRUE / A_TRUE, rtol=1e-12)
        assert state.switch_count == 1


def test_refinements_within_the_tolerance_retune_without_a_new_switch() -> None:
    controller = AdaptivePD()
    controller.update(0.0, 0.0, FakeEstimate())
    refined = (A_TRUE * 1.01, B_TRUE * 0.98, MU_TRUE * 1.03)
    controller.update(0.01, 1.2, FakeEstimate(A=refined[0], B=refined[1], mu=refined[2]))
    state = controller.state
    assert (state.kp, state.kv) == kp_kv(A=refined[0], B=refined[1])
    assert (state.model_A, state.model_B, state.model_mu) == refined
    assert state.switch_count == 1 and state.reason.startswith('refined: ')
    # Beyond the tolerance (5 %) of the latched values: ignored, the refinement stays.
    controller.update(0.02, 1.2, FakeEstimate(A=refined[0] * 1.06, B=refined[1],
                                              mu=refined[2]))
    assert controller.state.model_A == refined[0]
    # refine_tolerance 0 is the paper's single latch.
    paper = AdaptivePD(refine_tolerance=0.0)
    paper.update(0.0, 0.0, FakeEstimate())
    paper.update(0.01, 1.2, FakeEstimate(A=refined[0], B=refined[1], mu=refined[2]))
    assert paper.state.model_A == A_TRUE and paper.state.reason.startswith('switched: ')


FALLBACKS: list[tuple[Optional[FakeEstimate], Optional[str], str]] = [
    (None, None, r'^fallback: no estimate$'),
    (FakeEstimate(ready=False), None, r'^fallback: estimator not ready$'),
    (FakeEstimate(A=math.nan), None, r'^fallback: estimate non-finite \(A = nan\)$'),
    (FakeEstimate(B=math.inf), None, r'^fallback: estimate non-finite \(B = inf\)$'),
    (FakeEstimate(mu=-math.inf), None, r'^fallback: estimate non-finite \(mu = -inf\)$'),
    (FakeEstimate(velocity=math.nan), None,
     r'^fallback: estimate non-finite \(velocity = nan\)$'),
    (None, 'no estimate for 0.05 s', r'^fallback: stale estimate \(no estimate for 0.05 s\)$'),
]
FALLBACK_IDS = ['none', 'not-ready', 'A-nan', 'B-inf', 'mu-inf', 'velocity-nan', 'stale']


@pytest.mark.parametrize(('estimate', 'stale', 'match'), FALLBACKS, ids=FALLBACK_IDS)
def test_fallback_and_switch_again(
        estimate: Optional[FakeEstimate], stale: Optional[str], match: str) -> None:
    # The paper's law exactly: no velocity noise budget (tested on its own below).
    controller = AdaptivePD(reference=constant_reference(0.01), velocity_noise_budget=0.0)
    controller.update(0.0, 0.0, FakeEstimate())
    if stale is not None:
        controller.mark_stale(stale)
        state = controller.state
        assert not state.switched and not state.compensation_on
        assert (state.kp, state.kv) == (100.0, 19.0)
    voltage = controller.update(0.001, 0.0, estimate)
    state = controller.state
    assert not state.switched and not state.compensation_on and state.switch_count == 1
    assert (state.kp, state.kv) == (100.0, 19.0)
    assert (state.model_A, state.model_B, state.model_mu) == (1.0, 1.0, 0.0)
    assert state.compensation_voltage == 0.0
    assert re.match(match, state.reason), state.reason
    velocity = 0.0 if estimate is None or not math.isfinite(estimate.velocity) else (
        estimate.velocity)
    assert voltage == 100.0 * 0.01 - 19.0 * velocity
    # The next usable estimate is a new rising edge; the gains come from it, not the old one.
    controller.update(0.002, 0.0, FakeEstimate(A=50.0, B=10.0))
    state = controller.state
    assert state.switched and state.switch_count == 2
    assert (state.kp, state.kv) == pole_placement_gains(10.0, 50.0, 10.0)


def test_refused_identified_gains_then_first_valid_estimate_switches() -> None:
    controller = AdaptivePD()
    controller.update(0.0, 0.0, FakeEstimate(B=30.0))
    state = controller.state
    assert not state.switched and state.switch_count == 0
    assert (state.kp, state.kv) == (100.0, 19.0)
    assert state.reason.startswith('refused identified gains: kv <= 0 because a <= B/2')
    controller.update(0.001, 0.0, FakeEstimate(A=0.0))
    assert controller.state.reason.startswith('refused identified gains: A = 0.0')
    controller.update(0.002, 0.0, FakeEstimate(mu=math.nan))
    assert controller.state.reason == 'refused identified gains: estimate non-finite (mu = nan)'
    controller.update(0.003, 0.0, FakeEstimate(A=1e-300, mu=1e300))
    assert controller.state.reason.startswith('refused identified gains: ')
    assert not controller.state.switched
    # ready stayed true all along: the first acceptable estimate is latched, once.
    controller.update(0.004, 0.0, FakeEstimate())
    controller.update(0.005, 0.0, FakeEstimate())
    assert controller.state.switched and controller.state.switch_count == 1


def test_no_bump_at_the_switch_instant() -> None:
    reference = BezierReference()
    # The synthetic samples move forward under a negative command (the velocity term wins):
    # the first-motion check would call that a reversed motor.
    unchecked = SafetySettings(enabled=False)
    controller = AdaptivePD(reference=reference, safety=unchecked)
    for k in range(24):
        controller.update(k * 1e-3, 0.001 * k, FakeEstimate(velocity=0.5 * k, ready=False))
    switch_inputs = (0.024, 0.03, FakeEstimate(velocity=0.9))
    voltage = controller.update(*switch_inputs)
    fresh = AdaptivePD(reference=reference, safety=unchecked)
    assert voltage == fresh.update(*switch_inputs)
    assert repr(controller.state) == repr(fresh.state)
    kp, kv = kp_kv()
    theta_ref, omega_ref = reference(0.024)
    pd = kp * (theta_ref - 0.03) + kv * (omega_ref - 0.9)
    sigma = compensation_sign(0.9, pd, 0.1, 0.005)
    assert_allclose(voltage, pd + MU_TRUE / A_TRUE * sigma, rtol=1e-12)


def test_missing_velocity_uses_zero() -> None:
    reference = constant_reference(0.01, 0.003)
    for estimate in (None, FakeEstimate(velocity=math.nan, ready=False)):
        controller = AdaptivePD(reference=reference, velocity_noise_budget=0.0)
        voltage = controller.update(0.0, 0.0, estimate)
        assert voltage == 100.0 * 0.01 + 19.0 * 0.003
        assert controller.state.velocity == 0.0


def test_reset_restores_the_initial_state() -> None:
    controller = AdaptivePD()
    pristine = repr(controller.state)
    controller.update(0.0, 0.0, FakeEstimate())
    controller.update(0.001, math.nan, FakeEstimate())
    controller.reset()
    assert repr(controller.state) == pristine
    controller.update(0.0, 0.0, FakeEstimate())
    assert controller.state.switch_count == 1


# ---------------------------------------------------------------------------- invalid inputs

def test_non_finite_inputs_hold_the_previous_voltage() -> None:
    controller = AdaptivePD(reference=constant_reference(0.01))
    assert controller.update(0.0, math.nan, FakeEstimate()) == 0.0
    state = controller.state
    assert state.held and state.hold_reason == 'position = nan rad is non-finite'
    assert not state.switched, 'a held sample must not change the mode'
    voltage = controller.update(0.001, 0.0, NOT_READY)
    assert voltage == 1.0 and not controller.state.held
    assert controller.update(0.002, math.inf, FakeEstimate()) == voltage
    assert controller.update(math.nan, 0.0, FakeEstimate()) == voltage
    state = controller.state
    assert state.held and state.hold_reason == 't = nan s is non-finite' and state.t == 0.002
    assert not state.switched and state.voltage == voltage


def test_non_finite_reference_holds() -> None:
    controller = AdaptivePD(reference=constant_reference(math.nan))
    assert controller.update(0.0, 0.0, None) == 0.0
    assert controller.state.hold_reason.startswith('reference (nan rad, 0.0 rad/s)')


def test_nan_command_from_overflow_holds() -> None:
    # The law alone: the safety limits would stop a position of 1e308 rad first.
    controller = AdaptivePD(reference=constant_reference(0.0),
                            safety=SafetySettings(enabled=False))
    controller.update(0.0, 0.01, NOT_READY)
    previous = controller.state.voltage
    # kp e = -inf and kv (0 - velocity) = +inf: inf - inf.
    voltage = controller.update(0.001, 1e308, FakeEstimate(velocity=-1e308, ready=False))
    assert voltage == previous
    assert controller.state.hold_reason == 'command is NaN (overflow of the PD terms)'


def test_numpy_inputs_do_not_warn_on_overflow() -> None:
    controller = AdaptivePD(reference=constant_reference(0.0),
                            safety=SafetySettings(enabled=False))
    voltage = controller.update(np.float64(0.0), np.float64(-1e308), None)
    assert voltage == 10.0
    # With the limits on, that position is outside the window: 0 V and a fault.
    checked = AdaptivePD(reference=constant_reference(0.0))
    assert checked.update(np.float64(0.0), np.float64(-1e308), None) == 0.0
    assert checked.fault is not None and checked.fault.check == 'tracking'


arbitrary = st.floats(allow_nan=True, allow_infinity=True)
estimates = st.one_of(st.none(), st.builds(
    FakeEstimate, A=arbitrary, B=arbitrary, mu=arbitrary, velocity=arbitrary,
    acceleration=arbitrary, ready=st.booleans()))
steps = st.lists(st.tuples(arbitrary, arbitrary, estimates, st.booleans()), max_size=25)


@settings(database=None, deadline=None, max_examples=300)
@given(steps, st.sampled_from([0.5, 10.0]), st.booleans())
def test_command_is_always_finite_and_within_the_limit(
        sequence: list[tuple[float, float, Optional[FakeEstimate], bool]], limit: float,
        compensation: bool) -> None:
    controller = AdaptivePD(voltage_limit=limit, compensation=compensation)
    for t, position, estimate, stale in sequence:
        if stale:
            controller.mark_stale('test')
        voltage = controller.update(t, position, estimate)
        assert math.isfinite(voltage) and abs(voltage) <= limit
        assert voltage == controller.state.voltage
        assert isinstance(controller.state, ControllerState)


def test_controller_state_fields() -> None:
    names = {field.name for field in fields(ControllerState)}
    assert {'t', 'reference_position', 'reference_velocity', 'error', 'kp', 'kv',
            'compensation_voltage', 'compensation_on', 'switched', 'switch_count', 'reason',
            'voltage_unsaturated', 'voltage', 'saturated'} <= names


# ---------------------------------------------------------------------------- closed loop

def advance(theta: float, omega: float, accel_input: float, duration: float, B: float = B_TRUE,
            mu: float = MU_TRUE) -> tuple[float, float]:
    """Exact solution over `duration` s of theta'' = u - B theta' - mu sign(theta'), stiction.

    `accel_input` u = A V (rad/s^2) is held. On each side of theta' = 0 the ODE is linear,
    omega(t) = w + (omega0 - w) exp(-B t) with w = (u - mu d)/B, d the direction of motion;
    when w has the opposite sign omega reaches 0 at t = ln((omega0 - w)/(-w))/B, where the
    motor sticks if |u| <= mu or restarts in the direction of u.
    """
    left = duration
    while left > 0.0:
        if omega == 0.0:
            if abs(accel_input) <= mu:
                return theta, 0.0
            direction = math.copysign(1.0, accel_input)
        else:
            direction = math.copysign(1.0, omega)
        w = (accel_input - mu * direction) / B
        step, stops = left, False
        if direction * w < 0.0:
            to_zero = math.log((omega - w) / -w) / B
            if to_zero < left:
                step, stops = to_zero, True
        decay = math.exp(-B * step)
        theta += w * step + (omega - w) * (1.0 - decay) / B
        omega = 0.0 if stops else w + (omega - w) * decay
        left -= step
    return theta, omega


def test_exact_plant_integrator() -> None:
    # From rest with u > mu: theta = w t - w (1 - exp(-B t))/B, w = (u - mu)/B.
    u, t = 100.0, 0.3
    w = (u - MU_TRUE) / B_TRUE
    theta, omega = advance(0.0, 0.0, u, t)
    assert_allclose(theta, w * t - w * (1 - math.exp(-B_TRUE * t)) / B_TRUE, rtol=1e-12)
    assert_allclose(omega, w * (1 - math.exp(-B_TRUE * t)), rtol=1e-12)
    # Stiction: |u| <= mu does not move a motor at rest.
    assert advance(0.1, 0.0, -MU_TRUE, 1.0) == (0.1, 0.0)
    # Coasting with u = 0 stops at ln(1 + B omega0/mu)/B and stays.
    omega0 = 2.0
    stop = math.log(1 + B_TRUE * omega0 / MU_TRUE) / B_TRUE
    theta_stop = (omega0 - MU_TRUE * stop) / B_TRUE
    theta, omega = advance(0.0, omega0, 0.0, 1.0)
    assert omega == 0.0
    assert_allclose(theta, theta_stop, rtol=1e-12)


def simulate(controller: AdaptivePD, estimate_at: Callable[[float, float], FakeEstimate],
             duration: float = 2.5) -> dict[str, np.ndarray]:
    """Run the loop at 1 kHz from theta(0) = theta'(0) = 0 with a held voltage."""
    theta, omega = 0.0, 0.0
    log: dict[str, list[float]] = {'t': [], 'theta': [], 'omega': [], 'voltage': [],
                                   'error': [], 'saturated': []}
    for k in range(int(round(duration / SAMPLE_TIME_S))):
        t = k * SAMPLE_TIME_S
        voltage = controller.update(t, theta, estimate_at(t, omega))
        for key, value in (('t', t), ('theta', theta), ('omega', omega), ('voltage', voltage),
                           ('error', controller.state.error),
                           ('saturated', controller.state.saturated)):
            log[key].append(value)
        theta, omega = advance(theta, omega, A_TRUE * voltage, SAMPLE_TIME_S)
    log['final'] = [theta, omega]
    return {key: np.asarray(value) for key, value in log.items()}


def true_estimate(t: float, omega: float) -> FakeEstimate:
    return FakeEstimate(velocity=omega)


def stuck_error_bound(command_band: float, a: float = 10.0) -> float:
    """Largest |e| at which the compensated motor stays stuck, rad (see the parameters)."""
    kp = a * a / A_TRUE
    return command_band / (kp * (1.0 + A_TRUE * command_band / MU_TRUE))


@pytest.mark.parametrize('command_band', [0.005, 0.0005], ids=['default-band', 'narrow-band'])
def test_closed_loop_with_compensation_tracks_to_the_stiction_band(
        command_band: float) -> None:
    controller = AdaptivePD(command_band=command_band, velocity_band=0.1)
    log = simulate(controller, true_estimate)
    assert not np.any(log['saturated']), 'true gains from t = 0 never need the rails'
    assert np.max(np.abs(log['voltage'])) < 0.2 * 10.0
    bound = stuck_error_bound(command_band)
    # After the reference stops (t = 1 s) the error decays at the double pole -a without
    # overshoot; inside the command band the compensation fades with kp e, and the motor,
    # still moving, stops in the dead zone the band leaves: at rest there for good, short of
    # the target, closer than its edge by the distance it coasted.
    after_move = log['error'][log['t'] >= 1.0]
    assert np.all(np.diff(after_move) <= 1e-12) and np.all(after_move >= 0.0)
    assert np.all(log['error'][log['t'] >= 2.0] <= bound * 1.01)
    theta, omega = log['final']
    assert abs(omega) < 1e-9
    assert 0.5 * bound < 1.2 - theta <= bound
    assert controller.state.switch_count == 1


def test_closed_loop_without_compensation_sticks_short_of_the_target() -> None:
    controller = AdaptivePD(compensation=False)
    log = simulate(controller, true_estimate)
    assert not np.any(log['saturated'])
    kp = 100.0 / A_TRUE
    error = log['error'][-1]
    # Friction stalls the motor where A kp e = mu, i.e. e = mu/a^2 = 0.347 rad (creeping
    # towards that edge from the far side, with PD poles at -a).
    assert abs(A_TRUE * kp * error) <= MU_TRUE * (1 + 1e-3)
    assert error > 0.99 * MU_TRUE / 100.0
    assert error > 100 * stuck_error_bound(0.005)


def test_closed_loop_switch_after_initial_gains_leaves_the_rails() -> None:
    def estimate_at(t: float, omega: float) -> FakeEstimate:
        if t < 0.024:
            return FakeEstimate(A=1.0, B=1.0, mu=0.0, velocity=omega, ready=False)
        return FakeEstimate(velocity=omega)

    controller = AdaptivePD()
    log = simulate(controller, estimate_at)
    assert log['voltage'][0] == 10.0 and log['saturated'][0]
    assert not np.any(log['saturated'][log['t'] >= 0.024])
    assert controller.state.switch_count == 1
    assert abs(log['error'][-1]) <= stuck_error_bound(0.005) * 1.001


def test_estimate_protocol_accepts_read_only_estimates() -> None:
    estimate: EstimateLike = FakeEstimate()
    assert AdaptivePD().update(0.0, 0.0, estimate) == pytest.approx(
        kp_kv()[0] * 0.2 + MU_TRUE / A_TRUE)


@dataclass(frozen=True)
class NoisyEstimate(FakeEstimate):
    """An estimate that reports the noise of its velocity and of the position."""

    velocity_std: float = 0.0
    noise_std: float = 0.0


@pytest.mark.parametrize(('velocity_std', 'expected_kv', 'expected_kp'), [
    (0.0, 19.0, 100.0), (0.01, 19.0, 100.0), (0.5, 1.0, 100.0 * math.sqrt(1.0 / 19.0)),
    (1e9, 0.5e-9, 100.0)],
    ids=['exact', 'small-noise', 'paper-noise', 'unknown'])
def test_velocity_noise_budget_limits_the_initial_velocity_gain(
        velocity_std: float, expected_kv: float, expected_kp: float) -> None:
    # kp0 = 100 V/rad, kv0 = 19 V s/rad; a cut of kv lowers kp by its square root
    # (kp_budget_power 0.5), except while the velocity is unknown.
    controller = AdaptivePD(reference=constant_reference(0.01, 0.5))
    estimate = NoisyEstimate(ready=False, velocity=0.2, velocity_std=velocity_std)
    voltage = controller.update(0.0, 0.0, estimate)
    assert_allclose(controller.state.kv, expected_kv, rtol=1e-12)
    assert_allclose(controller.state.kp, expected_kp, rtol=1e-12)
    assert_allclose(voltage, expected_kp * 0.01 + expected_kv * (0.5 - 0.2), rtol=1e-12)
    # kp_budget_power 0 is the paper's kp0 whatever the cut of kv.
    plain = AdaptivePD(reference=constant_reference(0.01, 0.5), kp_budget_power=0.0)
    plain.update(0.0, 0.0, estimate)
    assert plain.state.kp == 100.0
    # Once switched, the identified gains are used as designed, whatever the noise.
    controller.update(0.001, 0.0, NoisyEstimate(velocity_std=velocity_std))
    assert (controller.state.kp, controller.state.kv) == kp_kv()


def test_bands_widen_to_three_noise_deviations() -> None:
    controller = switched_controller()
    kp, kv = kp_kv()
    # At rest with an error whose command at standstill is half of the widened band: partial
    # sign. The band is the position's: the velocity's deviation does not widen it.
    noise, velocity_std = 1e-3, 0.03
    band = 3.0 * kp * noise
    error = 0.5 * band / kp
    controller.update(2.0, 1.2 - error, NoisyEstimate(velocity=0.0, noise_std=noise,
                                                      velocity_std=velocity_std))
    assert_allclose(controller.state.compensation_voltage, 0.5 * MU_TRUE / A_TRUE, rtol=1e-9)
    # The velocity band is three of its deviations: a velocity of one deviation, with the
    # error at the same half band, is a third of the way to motion.
    controller.update(2.001, 1.2 - error, NoisyEstimate(velocity=velocity_std, noise_std=noise,
                                                        velocity_std=velocity_std))
    third = 1.0 / 3.0
    assert_allclose(controller.state.compensation_voltage,
                    (third + (1.0 - third) * 0.5) * MU_TRUE / A_TRUE, rtol=1e-9)


def test_a_slow_motion_with_an_overshooting_velocity_estimate_stays_compensated() -> None:
    """Crawling to the target over the last counts, the velocity estimate is no help.

    Behind a quantizing encoder the estimate of a motion of a few counts per 10 ms jumps at
    each new count (here 1.7 times the true 1.7e-3 rad/s, with a deviation of 1.7e-3
    rad/s). Both hypotheses the sign blends, moving forward and at standstill under
    kp e > 0, ask for the full forward compensation. Weighing the standstill direction
    by the whole PD command, whose -kv velocity and its band come from the same estimate,
    gives 0.89 of it here: a shortfall of 3.9 rad/s^2, which stops the motor within the
    sample (docs/derivation.md, section 11).
    """
    controller = switched_controller()
    kp, kv = kp_kv()
    count = 2.0 * math.pi / 1e5
    noise = count / math.sqrt(12.0)
    velocity, velocity_std = 2.9e-3, 1.7e-3
    error = 5.8 * count
    controller.update(2.0, 1.2 - error, NoisyEstimate(velocity=velocity, noise_std=noise,
                                                      velocity_std=velocity_std))
    state = controller.state
    assert_allclose(state.compensation_voltage, MU_TRUE / A_TRUE, rtol=1e-12)
    # The command at standstill is well outside its band; the whole PD command is inside
    # the band its velocity noise would give it.
    assert kp * error > 3.0 * kp * noise
    pd = kp * error - kv * velocity
    assert_allclose(state.pd_voltage, pd, rtol=1e-12)
    blended = compensation_sign(velocity, pd, 3.0 * velocity_std,
                                3.0 * (kp * noise + kv * velocity_std))
    assert blended < 0.9


def test_a_friction_offset_is_compensated_with_the_gains() -> None:
    """An estimate with an offset c adds c/A to the compensation, latched at the switch."""
    @dataclass
    class WithOffset:
        A: float = 61.13
        B: float = 15.15
        mu: float = 34.74
        velocity: float = 1.0
        acceleration: float = 0.0
        ready: bool = True
        c: float = 6.0

    law = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    law.update(0.0, 0.0, WithOffset())
    state = law.state
    assert state.switched and state.compensation_on
    assert state.compensation_voltage == pytest.approx((34.74 + 6.0) / 61.13, rel=1e-12)
    # Moving backwards the Coulomb part turns, the offset does not.
    law.update(0.001, 0.0, WithOffset(velocity=-1.0, c=float('nan')))
    assert law.state.compensation_voltage == pytest.approx((-34.74 + 6.0) / 61.13, rel=1e-12)
    # Without an offset (an estimator that does not identify one) nothing changes.
    plain = AdaptivePD(a=10.0, A0=1.0, B0=1.0)
    plain.update(0.0, 0.0, WithOffset(c=0.0))
    assert plain.state.compensation_voltage == pytest.approx(34.74 / 61.13, rel=1e-12)


@dataclass(frozen=True)
class RestEstimate(NoisyEstimate):
    """An estimate at rest with the estimator's averaged position."""

    position: float = math.nan
    position_std: float = math.nan


def test_estimated_position_at_rest_narrows_the_command_band() -> None:
    kp, _ = kp_kv()
    noise, n = 1e-3, 50
    averaged_std = noise / math.sqrt(n)
    # The error the measured sample shows is inside the raw band (3 kp noise), the averaged
    # position's error is outside its own band (3 kp noise / sqrt(50)): full compensation.
    measured, averaged = 1.2 - 2.0 * noise, 1.2 - 0.5 * noise
    estimate = RestEstimate(velocity=0.0, noise_std=noise, velocity_std=0.0, position=averaged,
                            position_std=averaged_std)
    law = switched_controller()
    voltage = law.update(2.0, measured, estimate)
    state = law.state
    assert (state.position, state.measured_position) == (averaged, measured)
    assert state.error == pytest.approx(0.5 * noise, rel=1e-12)
    assert 3.0 * kp * averaged_std < kp * state.error
    assert state.compensation_voltage == pytest.approx(MU_TRUE / A_TRUE, rel=1e-12)
    assert voltage == pytest.approx(kp * 0.5 * noise + MU_TRUE / A_TRUE, rel=1e-12)
    # The paper's measured position: the sample's error, within the band of the raw noise.
    paper = switched_controller(position_source='measured')
    paper.update(2.0, measured, estimate)
    assert paper.state.position == measured
    band = 3.0 * kp * noise
    assert paper.state.compensation_voltage == pytest.approx(
        kp * 2.0 * noise / band * MU_TRUE / A_TRUE, rel=1e-12)


@pytest.mark.parametrize(('position', 'position_std'), [
    (math.nan, 1e-4), (1.2, math.nan), (1.2 - 7e-3, 1e-4), (1.2, 2e-3), (1.2, -1e-4)],
    ids=['position-nan', 'std-nan', 'beyond-six-deviations', 'std-above-noise',
         'std-negative'])
def test_an_unbelievable_estimated_position_is_not_used(position: float,
                                                        position_std: float) -> None:
    law = switched_controller()
    estimate = RestEstimate(noise_std=1e-3, position=position, position_std=position_std)
    law.update(2.0, 1.2, estimate)
    assert law.state.position == 1.2 and law.state.error == 0.0
    # Without any estimate the measurement is used, too.
    law.update(2.001, 1.1, None)
    assert law.state.position == 1.1


def test_commands_from_rail_to_rail_cut_the_initial_gains() -> None:
    """Three commands in a row on alternate rails: kv0 halves, kp0 falls by sqrt(2)."""
    law = AdaptivePD(reference=constant_reference(0.0))
    kp0, kv0 = law.state.kp, law.state.kv
    # A velocity estimate that flips +-1 rad/s puts -+19 V on the command (kv0 = 19 V s/rad):
    # the third swing (the fourth command) cuts, and the fifth command uses the cut gains.
    for k in range(4):
        law.update(0.001 * k, 0.0, FakeEstimate(ready=False, velocity=(-1.0) ** k))
    assert law.state.saturated and law.state.kv == kv0
    assert law.state.reason.startswith('initial gains cut after 3 commands from rail to rail')
    law.update(0.004, 0.0, FakeEstimate(ready=False, velocity=1.0))
    assert law.state.kv == pytest.approx(kv0 / 2.0, rel=1e-12)
    assert law.state.kp == pytest.approx(kp0 / math.sqrt(2.0), rel=1e-12)
    # One rail held, or chatter_samples 0 (the paper's): no cut.
    for samples, velocities in ((3, [1.0] * 6), (0, [(-1.0) ** k for k in range(6)])):
        other = AdaptivePD(reference=constant_reference(0.0), chatter_samples=samples)
        for k, velocity in enumerate(velocities):
            other.update(0.001 * k, 0.0, FakeEstimate(ready=False, velocity=velocity))
        assert (other.state.kp, other.state.kv) == (kp0, kv0)
    # The cut gains stay after a fallback; reset restores the design.
    law.update(0.01, 0.0, FakeEstimate())
    assert law.state.switched
    law.update(0.011, 0.0, FakeEstimate(ready=False))
    assert not law.state.switched and law.state.kv == pytest.approx(kv0 / 2.0, rel=1e-12)
    law.reset()
    assert (law.state.kp, law.state.kv) == (kp0, kv0)
