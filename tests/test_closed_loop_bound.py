"""scripts/closed_loop_bound.py: its Cramer-Rao bound against docs/background.md section 4."""

import importlib
import math
from pathlib import Path
import sys

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / 'scripts'
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))
bound = importlib.import_module('closed_loop_bound')
peer_output_error = importlib.import_module('peer_output_error')


def open_loop_volts(duration: float) -> np.ndarray:
    n = int(round(duration / bound.SAMPLE_TIME))
    return np.array([5.0 + 2.0 * math.sin(20.0 * k * bound.SAMPLE_TIME) for k in range(n)])


@pytest.mark.parametrize(('duration', 'expected'), [(0.1, 0.17), (0.2, 0.0042), (0.4, 0.00045)])
def test_open_loop_bound_on_a_matches_the_estimator_notes(
        duration: float, expected: float) -> None:
    """docs/background.md section 4, theta'(0) unknown: std(A) 17 %, 0.42 %, 0.045 %."""
    a_bound, b_bound, mu_bound = bound.relative_bounds(open_loop_volts(duration),
                                                       unknown_velocity=True)
    assert a_bound == pytest.approx(expected, rel=0.03)
    assert b_bound > 0.0 and mu_bound > 0.0


def test_known_initial_velocity_never_raises_the_bound() -> None:
    """The information of four unknowns is a principal block of that of five.

    So the covariance of A, B, mu with theta'(0) known is the five-unknown one minus a
    positive semi-definite Schur term: every deviation is at most the five-unknown one
    (up to the finite differences' 1e-8). theta'(0) is correlated with A and B (its
    response, phi1(t), is close to theirs early on), so the Schur term is not small: the
    bound on A falls by a quarter or more at every length.
    """
    volts = open_loop_volts(0.4)
    ends = [100, 200, 400]
    known = bound.bounds_at(volts, ends)
    unknown = bound.bounds_at(volts, ends, unknown_velocity=True)
    assert np.all(known <= unknown * (1.0 + 1e-6))
    assert np.all(known[:, 0] < 0.8 * unknown[:, 0])


def test_known_velocity_bound_is_the_closed_form_sensitivities() -> None:
    """An independent Jacobian: the motor's closed-form response (peers), not its stepping.

    In open loop the motor never stops, so for a fixed B the positions are linear in
    theta(0), A, mu (``peer_output_error._linear_responses``: exact), and the B column is the
    central difference of those responses. Both ways give the same Fisher information to the
    finite-difference error (1e-6 relative here).
    """
    volts = open_loop_volts(0.3)
    truth = bound.TRUE
    held = np.concatenate([[0.0], volts])
    sign = np.ones(held.size)

    def response(viscous: float) -> np.ndarray:
        cols = peer_output_error._linear_responses(held, sign, viscous, bound.SAMPLE_TIME)
        return np.asarray(cols[:, 2] * truth.A + cols[:, 3] * truth.mu)

    step = 1e-4 * truth.B
    cols = peer_output_error._linear_responses(held, sign, truth.B, bound.SAMPLE_TIME)
    jacobian = np.column_stack([cols[:, 2], (response(truth.B + step)
                                             - response(truth.B - step)) / (2.0 * step),
                                cols[:, 3], cols[:, 0]])
    covariance = np.linalg.inv(jacobian.T @ jacobian / bound.NOISE ** 2)
    expected = np.sqrt(np.diag(covariance))[:3] / np.array([truth.A, truth.B, truth.mu])
    np.testing.assert_allclose(bound.bounds_at(volts, [volts.size])[0], expected, rtol=1e-6)


def test_table_runs_the_closed_loop_and_reports_each_setting() -> None:
    rows = bound.table([0.1], seeds=1)
    assert len(rows) == 2 + len(bound.SETTINGS)
    for row in rows[2:]:
        cells = [cell.strip() for cell in row.strip('|').split('|')]
        assert len(cells) == 8 and cells[2] == '0.1'
        low, high = (float(x) for x in cells[4].split('-'))
        assert 0.0 < low <= high
