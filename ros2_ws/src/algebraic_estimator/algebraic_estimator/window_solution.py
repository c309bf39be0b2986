"""The normal equations of one identification window and their solution for A, B and Gamma.

Pure numpy. :class:`~algebraic_estimator.identifier.ParameterIdentifier` reduces a window to
its :class:`WindowInformation`; :func:`solve_normal` turns that (or the sum over disjoint
windows) into an :class:`IdentifierSolution`, and the ``gamma_*`` functions recover the
friction Gamma for given A and B.
"""

from dataclasses import dataclass
import math
from typing import Any, Optional, Tuple, Type, TypeVar

import numpy as np

from .kernels import FloatArray


@dataclass(frozen=True)
class IdentifierSolution:
    """What one identification window says about the motor at its current end.

    Attributes
    ----------
    A : float
        Gain, rad/(s^2 V).
    B : float
        Viscous coefficient, 1/s.
    gamma : float
        Constant friction acceleration over the window, rad/s^2 (mu times the motion sign).
    cov_unit : ndarray, shape (2, 2)
        Covariance of (A, B) per unit variance (rad^2) of white position noise.
    gamma_var_unit : float
        Variance of gamma per unit variance of position noise, from theta alone.
    duration : float
        Length of the window, s.
    condition : float
        Condition number of the (normalized) normal equations.
    chi2_unit : float
        Weighted squared misfit of the rows per unit noise variance: divided by the noise
        variance it is chi-square with ``dof`` degrees of freedom when the model holds, and
        large when the window violates it (a reversal or a change of the motor inside it).
    dof : int
        Redundant rows: independent rows minus the two unknowns.

    """

    A: float
    B: float
    gamma: float
    cov_unit: FloatArray
    gamma_var_unit: float
    duration: float
    condition: float
    chi2_unit: float = 0.0
    dof: int = 0


def gamma_from_terms(terms: Tuple[float, ...], a_val: float,
                     b_val: float) -> Tuple[float, float]:
    """Gamma (rad/s^2) and its variance per unit noise variance, for given A and B.

    Gamma = (A int w V + B int w' theta - int w'' theta) / int w, with the moments of theta
    corrected for the held voltage as in the rows.
    """
    w_v, d1_t, d1_c2, d1_c3, d2_t, d2_c2, d2_c3, int_w, g11, g12, g22 = terms
    m_d1 = d1_t + a_val * (d1_c2 - b_val * d1_c3)
    m_d2 = d2_t + a_val * (d2_c2 - b_val * d2_c3)
    gamma = (a_val * w_v + b_val * m_d1 - m_d2) / int_w
    var = (b_val * b_val * g11 - 2.0 * b_val * g12 + g22) / int_w ** 2
    # max(var, 0.0) by comparison, as the builtin makes it (at a tenth of its cost).
    return float(gamma), float(0.0 if 0.0 > var else var)


def gamma_moments(terms: Tuple[float, ...], b_val: float) -> Tuple[FloatArray, float]:
    """Return a window's friction terms for an inverse-variance mean of Gamma over windows.

    Gamma of one window is linear in its terms for given A and B (:func:`gamma_from_terms`),
    so the weighted mean over windows, sum(Gamma_w / var_w) / sum(1 / var_w), is the same
    formula applied to the sums of terms_w / (int w_w var_w): the windows can be pooled once
    and their mean evaluated later at any A, B (:func:`gamma_from_moments`). The variance is
    taken at ``b_val``.

    Returns
    -------
    (moments, weight)
        The 7 scaled terms and 1 / var_w; zeros and 0.0 when the variance is not positive.
    """
    w_v, d1_t, d1_c2, d1_c3, d2_t, d2_c2, d2_c3, int_w, g11, g12, g22 = terms
    var = (b_val * b_val * g11 - 2.0 * b_val * g12 + g22) / int_w ** 2
    if not (var > 0.0 and np.isfinite(var)):
        return np.zeros(7), 0.0
    linear = np.array([w_v, d1_t, d1_c2, d1_c3, d2_t, d2_c2, d2_c3])
    return linear / (int_w * var), 1.0 / var


def gamma_from_moments(moments: FloatArray, weight: float, a_val: float, b_val: float) -> float:
    """Inverse-variance mean of Gamma (rad/s^2) over the windows pooled in ``moments``."""
    w_v, d1_t, d1_c2, d1_c3, d2_t, d2_c2, d2_c3 = moments.tolist()
    m_d1 = d1_t + a_val * (d1_c2 - b_val * d1_c3)
    m_d2 = d2_t + a_val * (d2_c2 - b_val * d2_c3)
    return float((a_val * w_v + b_val * m_d1 - m_d2) / weight)


@dataclass(frozen=True)
class WindowInformation:
    """The normal equations of one window, per unit variance of white position noise.

    Information from disjoint windows adds: the sum of their ``normal`` and ``moment`` is the
    generalized least-squares problem of all of them together. That is how identification
    goes on through reversals, where each window must end.
    """

    normal: FloatArray
    moment: FloatArray
    chi2: float
    dof: int
    duration: float
    gamma_terms: Tuple[float, ...]

    def solve(self) -> Optional[IdentifierSolution]:
        """Solve these normal equations alone."""
        return solve_normal(self.normal, self.moment, self.chi2, self.dof, self.duration,
                            self.gamma_terms)


def solve_normal(normal: FloatArray, moment: FloatArray, chi2: float, dof: int,
                 duration: float, gamma_terms: Tuple[float, ...]) -> Optional[IdentifierSolution]:
    """Solve 2x2 normal equations for (A, B); None when they are singular.

    ``chi2`` and ``dof`` are passed through: the misfit of the rows (per unit noise variance)
    and their redundancy.
    """
    # Plain floats: numpy's per-call cost exceeds the arithmetic of a 2x2 system.
    (n00, n01), (n10, n11) = normal.tolist()
    m0, m1 = moment.tolist()
    det = n00 * n11 - n01 * n10
    if not (math.isfinite(det) and det > 0.0):
        return None
    c00, c01, c10, c11 = n11 / det, -n01 / det, -n10 / det, n00 / det
    cov = np.array(((c00, c01), (c10, c11)))
    trace = n00 + n11
    square = trace * trace / 4.0 - det
    disc = math.sqrt(0.0 if 0.0 > square else square)  # max(square, 0.0), see above
    low = trace / 2.0 - disc
    cond = (trace / 2.0 + disc) / low if low > 0.0 else float('inf')
    a_val, b_val = c00 * m0 + c01 * m1, c10 * m0 + c11 * m1
    gamma, gamma_var = gamma_from_terms(gamma_terms, a_val, b_val)
    return filled(IdentifierSolution, A=a_val, B=b_val, gamma=gamma, cov_unit=cov,
                  gamma_var_unit=gamma_var, duration=duration, condition=float(cond),
                  chi2_unit=chi2, dof=dof)


_T = TypeVar('_T')


def filled(cls: Type[_T], **values: Any) -> _T:
    """Return ``cls(**values)`` for a frozen dataclass given every field, without __init__.

    A frozen dataclass's __init__ sets each field through object.__setattr__, which costs
    more than the 2x2 solve; the instance's __dict__ filled directly is the same object.
    """
    instance = object.__new__(cls)
    instance.__dict__.update(values)
    return instance
