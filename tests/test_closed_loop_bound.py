"""scripts/closed_loop_bound.py: its Cramer-Rao bound against the figures of ESTIMATOR-NOTES."""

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


@pytest.mark.parametrize(('duration', 'expected'), [(0.1, 0.17), (0.2, 0.0042), (0.4, 0.00045)])
def test_open_loop_bound_on_a_matches_the_estimator_notes(
        duration: float, expected: float) -> None:
    """ESTIMATOR-NOTES section 4: std(A) 17 %, 0.42 %, 0.045 % (two digits printed)."""
    n = int(round(duration / bound.SAMPLE_TIME))
    volts = np.array([5.0 + 2.0 * math.sin(20.0 * k * bound.SAMPLE_TIME) for k in range(n)])
    a_bound, b_bound, mu_bound = bound.relative_bounds(volts)
    assert a_bound == pytest.approx(expected, rel=0.03)
    assert b_bound > 0.0 and mu_bound > 0.0


def test_table_runs_the_closed_loop_and_reports_each_setting() -> None:
    rows = bound.table([0.1], seeds=1)
    assert len(rows) == 2 + len(bound.SETTINGS)
    for row in rows[2:]:
        cells = [cell.strip() for cell in row.strip('|').split('|')]
        assert len(cells) == 8 and cells[2] == '0.1'
        low, high = (float(x) for x in cells[4].split('-'))
        assert 0.0 < low <= high
