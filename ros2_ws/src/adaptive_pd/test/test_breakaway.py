"""Tests of the breakaway compensation (adaptive_pd.breakaway), alone and in the law."""

from dataclasses import dataclass
import math

from adaptive_pd import AdaptivePD, AdaptivePDParameters, SafetySettings
from adaptive_pd.breakaway import BreakawayCompensation
from numpy.testing import assert_allclose
import pytest

A_TRUE, MU_TRUE = 61.13, 34.74
COULOMB_V = MU_TRUE / A_TRUE  # mu/A, V
H = 1e-3  # sample time, s
BANDWIDTH = 10.0  # a, 1/s: the motor counts as stuck after 1/a = 0.1 s at rest
RAMP_S = 0.1
MAX_RATIO = 2.0


def stuck_run(compensation: BreakawayCompensation, samples: int, error_voltage: float,
              position: float = 0.2, noise: float = 0.0, band: float = 1e-5,
              start: int = 0) -> list:
    """Feed a motor held at ``position``; return the boosts, V."""
    return [compensation.update((start + k) * H, position, noise, error_voltage, band,
                                COULOMB_V, A_TRUE, BANDWIDTH) for k in range(samples)]


def test_a_stuck_motor_waits_one_time_constant_then_ramps_at_mu_over_a_per_ramp_time(
        ) -> None:
    compensation = BreakawayCompensation(RAMP_S, MAX_RATIO)
    boosts = stuck_run(compensation, 181, 0.01)
    settle = int(round(1.0 / BANDWIDTH / H))
    assert boosts[:settle] == [0.0] * settle
    # From the first stuck sample on, mu/A per ramp time, one sample at a time.
    ramp = [COULOMB_V * H / RAMP_S * (k - settle) for k in range(settle, 181)]
    assert_allclose(boosts[settle:], ramp, rtol=1e-12, atol=1e-15)
    assert compensation.stuck


def test_the_boost_is_capped_at_the_largest_ratio_and_pushes_with_the_error() -> None:
    compensation = BreakawayCompensation(RAMP_S, 1.3)
    boosts = stuck_run(compensation, 400, -0.01)
    assert max(abs(b) for b in boosts) == pytest.approx(0.3 * COULOMB_V, rel=1e-12)
    assert all(b <= 0.0 for b in boosts)


def test_no_boost_inside_the_band_or_without_friction_or_with_non_finite_input() -> None:
    compensation = BreakawayCompensation(RAMP_S, MAX_RATIO)
    assert stuck_run(compensation, 300, 1e-6, band=1e-5) == [0.0] * 300
    for t, noise, coulomb in ((0.5, math.nan, COULOMB_V), (math.inf, 0.0, COULOMB_V),
                              (0.5, 0.0, 0.0), (0.5, -1.0, COULOMB_V)):
        assert compensation.update(t, 0.2, noise, 0.01, 1e-5, coulomb, A_TRUE,
                                   BANDWIDTH) == 0.0


def test_noise_within_three_deviations_is_rest_and_a_breakaway_drops_the_boost() -> None:
    noise = 1e-3
    compensation = BreakawayCompensation(RAMP_S, MAX_RATIO)
    # Alternating +-2.9 deviations around 0.2 rad: rest, the boost ramps.
    error_voltage = 0.1  # e = 61 mrad: the hop is left to the linear loop
    boosts = [compensation.update(k * H, 0.2 + (2.9 if k % 2 else -2.9) * noise * 0.5, noise,
                                  error_voltage, 1e-5, COULOMB_V, A_TRUE, BANDWIDTH)
              for k in range(150)]
    assert boosts[-1] > 0.0
    boost = compensation.boost
    # A displacement of 3.1 deviations in the push direction: the motor broke away.
    assert compensation.update(150 * H, 0.2 + 3.1 * noise, noise, error_voltage, 1e-5,
                               COULOMB_V, A_TRUE, BANDWIDTH) == 0.0
    assert not compensation.stuck
    assert compensation.breakaway_voltage(1) == pytest.approx(
        error_voltage + COULOMB_V + boost)
    assert math.isnan(compensation.breakaway_voltage(-1))


@pytest.mark.parametrize('levels', [1, 2, 3], ids=['one-count', 'two-counts', 'noisy'])
def test_the_band_is_the_mean_s_where_the_readings_spread(levels: int) -> None:
    """A stuck motor 1 mrad off under 1e-3 rad of noise: pushed if its readings spread.

    The error is inside one reading's band (2 kp noise) and outside that of the mean of 50
    readings (2 kp noise / sqrt(50)). Readings on three levels or more average their noise,
    so the mean's band applies and the motor is pushed; readings on one or two levels (a
    quantizing encoder reads one count, or the two around a boundary) know the position no
    better than one of them, and the motor holds.
    """
    noise, kp = 1e-3, 100.0 / A_TRUE
    error_voltage = kp * noise
    sample_band = 2.0 * kp * noise
    mean_band = sample_band / math.sqrt(50.0)
    compensation = BreakawayCompensation(RAMP_S, MAX_RATIO)
    boosts = []
    for k in range(200):
        position = 0.2 + 0.5 * noise * (k % levels - (levels - 1) / 2.0)
        boosts.append(compensation.update(k * H, position, noise, error_voltage, sample_band,
                                          COULOMB_V, A_TRUE, BANDWIDTH, mean_band))
    if levels < 3:
        assert boosts == [0.0] * 200 and compensation.holding
    else:
        assert boosts[-1] > 0.0 and compensation.stuck and not compensation.holding


def test_a_hop_that_would_pass_the_target_is_braked_by_friction() -> None:
    compensation = BreakawayCompensation(RAMP_S, MAX_RATIO)
    error_voltage = 1e-3  # kp e with kp = 1.636 V/rad: e = 0.6 mrad
    stuck_run(compensation, 150, error_voltage)
    boost = compensation.boost
    step = 6.3e-5  # one count of the 2000-count encoder behind the gear of 50, rad
    t = 150 * H
    first = compensation.update(t, 0.2 + step, 0.0, error_voltage, 1e-5, COULOMB_V, A_TRUE,
                                BANDWIDTH)
    speed = math.sqrt(2.0 * A_TRUE * (boost + error_voltage) * step)
    assert speed >= A_TRUE * error_voltage / BANDWIDTH  # the linear loop would overshoot
    brake_s = speed / MU_TRUE
    # Braking: no boost, and the law leaves out its friction compensation.
    assert first == 0.0 and compensation.braking and compensation.withholds_compensation
    samples = int(brake_s / H) + 2
    after, braked = [], 0
    for k in range(1, samples):
        after.append(compensation.update(t + k * H, 0.2 + step, 0.0, error_voltage, 1e-5,
                                         COULOMB_V, A_TRUE, BANDWIDTH))
        braked += compensation.braking
    assert braked == math.ceil(brake_s / H) - 1
    assert not compensation.braking
    # Known stuck after the brake: the next push starts at once, from half the learned
    # excess below the learned breakaway voltage.
    learned = compensation.breakaway_voltage(1)
    expected = learned - error_voltage - COULOMB_V - 0.5 * (learned - COULOMB_V)
    assert after[-1] == pytest.approx(expected, rel=1e-9)


def test_a_far_hop_is_left_to_the_linear_loop() -> None:
    compensation = BreakawayCompensation(RAMP_S, MAX_RATIO)
    error_voltage = 0.05  # e = 31 mrad: a v1 of a few cm/s does not pass the target
    stuck_run(compensation, 150, error_voltage)
    assert compensation.update(0.15, 0.2 + 6.3e-5, 0.0, error_voltage, 1e-5, COULOMB_V,
                               A_TRUE, BANDWIDTH) == 0.0
    assert compensation.update(0.151, 0.2 + 1.3e-4, 0.0, error_voltage, 1e-5, COULOMB_V,
                               A_TRUE, BANDWIDTH) == 0.0


@pytest.mark.parametrize(('name', 'value'), [('ramp_time', 0.0), ('ramp_time', math.nan),
                                             ('max_ratio', 0.5), ('detect_deviations', 0.0)],
                         ids=['ramp-0', 'ramp-nan', 'ratio-below-1', 'detect-0'])
def test_bad_settings_are_refused(name: str, value: float) -> None:
    kwargs = {'ramp_time': RAMP_S, 'max_ratio': MAX_RATIO, 'detect_deviations': 3.0}
    kwargs[name] = value
    with pytest.raises(ValueError, match=name):
        BreakawayCompensation(**kwargs)


@pytest.mark.parametrize(('name', 'value'), [('breakaway_ramp_time', -1.0),
                                             ('breakaway_max_ratio', 0.9),
                                             ('breakaway_ramp_time', math.inf)],
                         ids=['ramp-negative', 'ratio-below-1', 'ramp-inf'])
def test_the_law_refuses_bad_breakaway_parameters(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        AdaptivePDParameters(**{name: value})


def test_the_breakaway_compensation_is_on_by_default_and_0_turns_it_off() -> None:
    assert AdaptivePD().parameters.breakaway_ramp_time == 0.1
    assert AdaptivePDParameters().breakaway_ramp_time == 0.1
    # Off: a stuck motor is never pushed.
    controller = AdaptivePD(breakaway_ramp_time=0.0, reference=lambda t: (1.2, 0.0))
    for k in range(300):
        controller.update(k * H, 1.2 - 6e-4, StuckEstimate())
        assert controller.state.breakaway_voltage == 0.0


@dataclass(frozen=True)
class StuckEstimate:
    """A ready estimate of the paper's motor at rest behind an exact encoder."""

    A: float = A_TRUE
    B: float = 15.15
    mu: float = MU_TRUE
    velocity: float = 0.0
    acceleration: float = 0.0
    ready: bool = True
    noise_std: float = 0.0


def test_the_law_leaves_out_the_friction_compensation_while_a_hop_is_braked() -> None:
    # The hop of test_a_hop_that_would_pass_the_target_is_braked_by_friction through the
    # law: e = 0.6 mrad, stuck, then one count forwards while the estimate says the motor
    # moves backwards (the compensation's sign follows the velocity, which a brake must
    # not follow).
    target = 1.2
    controller = AdaptivePD(breakaway_ramp_time=RAMP_S, reference=lambda t: (target, 0.0))
    position = target - 6e-4
    for k in range(150):
        controller.update(k * H, position, StuckEstimate())
    assert controller.state.breakaway_voltage > 0.0
    controller.update(150 * H, position + 6.3e-5, StuckEstimate(velocity=-0.5))
    state = controller.state
    assert state.compensation_voltage == 0.0
    assert state.voltage == state.pd_voltage


@pytest.mark.parametrize(('motion_check', 'ratio'), [(True, 1.5), (False, MAX_RATIO)],
                         ids=['monitor-on', 'monitor-off'])
def test_the_boost_stays_below_the_breakaway_the_motion_check_allows(
        motion_check: bool, ratio: float) -> None:
    # A motor that does not move under more than motion_breakaway_ratio (1.5) times mu is a
    # dead encoder to the monitor; the boost stops there, so a static friction it cannot
    # overcome leaves the motor stuck instead of latching that fault.
    controller = AdaptivePD(reference=lambda t: (1.2, 0.0),
                            safety=SafetySettings(motion_check=motion_check))
    boosts = []
    for k in range(1500):
        controller.update(k * H, 1.2 - 6e-4, StuckEstimate())
        boosts.append(controller.state.breakaway_voltage)
    assert controller.fault is None
    assert max(boosts) == pytest.approx((ratio - 1.0) * COULOMB_V, rel=1e-12)
