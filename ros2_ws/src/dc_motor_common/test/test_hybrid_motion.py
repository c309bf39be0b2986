"""The exact held step of the friction model, against closed forms (dc_motor_common.hybrid_motion).

The simulator's and the estimator's tests check the step against references of their own;
these check what only the shared module promises: either sign of B, and the friction of each
direction.
"""

import math

from dc_motor_common.hybrid_motion import held_step, propagators, time_to_stop
import pytest

H = 1e-3


@pytest.mark.parametrize('viscous', [-400.0, -30.0, -1e-3, 0.0, 1e-3, 15.15, 499.0, 501.0,
                                     5e4],
                         ids=['-400', '-30', '-1e-3', '0', '1e-3', '15', '499', '501', '5e4'])
def test_propagators_match_the_closed_forms(viscous: float) -> None:
    decay, phi1, phi2 = propagators(viscous, H)
    assert decay == math.exp(-viscous * H)
    if viscous == 0.0:
        assert (phi1, phi2) == (H, H * H / 2.0)
        return
    # The closed forms lose digits to cancellation for small |B t|: compare within that loss.
    expected_phi1 = -math.expm1(-viscous * H) / viscous
    expected_phi2 = (H - expected_phi1) / viscous
    z = abs(viscous * H)
    assert phi1 == pytest.approx(expected_phi1, rel=1e-15)
    assert phi2 == pytest.approx(expected_phi2, rel=1e-15 / min(z, 1.0), abs=0.0)


@pytest.mark.parametrize('viscous', [-15.0, 0.0, 15.15, 3e3], ids=['-15', '0', '15', '3e3'])
def test_time_to_stop_brings_the_velocity_to_zero(viscous: float) -> None:
    speed, deceleration = 0.4, 30.0
    stop = time_to_stop(speed, deceleration, viscous)
    decay, phi1, _ = propagators(viscous, stop)
    # v(t) = v0 exp(-B t) - a phi1(t) at the stop, to the rounding of its two terms.
    assert abs(speed * decay - deceleration * phi1) <= 8.0 * math.ulp(speed)


def test_time_to_stop_is_inf_when_a_negative_viscous_drive_wins() -> None:
    # B = -100 1/s at 0.4 rad/s pushes with 40 rad/s^2 against a deceleration of 30.
    assert time_to_stop(0.4, 30.0, -100.0) == math.inf


def test_at_rest_the_static_friction_of_each_direction_holds() -> None:
    for drive in (-2.0, 0.0, 3.0):
        assert held_step(0.25, 0.0, drive, 15.0, H, 1.0, 1.0, 3.0, 2.0) == (0.25, 0.0)
    position, velocity = held_step(0.25, 0.0, 3.5, 15.0, H, 1.0, 1.0, 3.0, 2.0)
    assert position > 0.25 and velocity > 0.0
    position, velocity = held_step(0.25, 0.0, -2.5, 15.0, H, 1.0, 1.0, 3.0, 2.0)
    assert position < 0.25 and velocity < 0.0


@pytest.mark.parametrize('velocity', [0.5, -0.5], ids=['forward', 'backward'])
def test_moving_the_coulomb_friction_of_the_direction_acts(velocity: float) -> None:
    forward, backward, viscous, drive = 4.0, 9.0, 15.0, 1.0
    friction = forward if velocity > 0.0 else backward
    accel = drive - friction * math.copysign(1.0, velocity)
    decay, phi1, phi2 = propagators(viscous, H)
    assert held_step(0.0, velocity, drive, viscous, H, forward, backward, forward,
                     backward) == (velocity * phi1 + accel * phi2,
                                   velocity * decay + accel * phi1)
