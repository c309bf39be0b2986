"""The friction of each direction of motion, from the windows' friction terms.

The part of :class:`~algebraic_estimator.AlgebraicEstimator` that pools each window's
friction term Gamma = mu s + c (eq. 41, s the direction of the window) per direction: the
symmetric model's mu and offset c (:meth:`DirectionFriction._friction`), and A with one B
and one Coulomb level per direction (:meth:`DirectionFriction.direction_estimates`).
"""

import math
from typing import Optional, Tuple

import numpy as np

from .base import EstimatorBase
from .estimates import DirectionEstimates
from .kernels import FloatArray
from .window_solution import gamma_from_moments, gamma_moments, IdentifierSolution

__all__ = ['DirectionFriction', 'direction_index']


class DirectionFriction(EstimatorBase):
    """The friction per direction of motion, from the closed windows and the current one."""

    def _pooled_gamma(self) -> Tuple[FloatArray, FloatArray]:
        """Friction terms and weights per direction, closed windows and the current one."""
        moments = self._archive_gamma.copy()
        weights = self._archive_gamma_weight.copy()
        if self._window_info is not None and self._window_sign != 0 and self._window_ok:
            k = direction_index(self._window_sign)
            extra, weight = gamma_moments(self._window_info.gamma_terms, self._current_viscous())
            moments[k] += extra
            weights[k] += weight
        return moments, weights

    def _friction(self, sol: IdentifierSolution) -> Tuple[float, float]:
        """(mu, c): inverse-variance means of each window's friction (eq. 41 averaged).

        Each window of one direction s gives Gamma = mu s + c. Without an offset, mu is the
        weighted mean of s Gamma over all windows; with one, mu and c are half the difference
        and half the sum of the two directions' means, once both are seen (c = 0 before).
        """
        moments, weights = self._pooled_gamma()
        means = [gamma_from_moments(moments[k], weights[k], sol.A, sol.B)
                 if weights[k] > 0.0 else math.nan for k in (0, 1)]
        forward, backward = means
        both = weights[0] > 0.0 and weights[1] > 0.0
        if both and self._settings.friction_offset:
            mu, offset = 0.5 * (forward - backward), 0.5 * (forward + backward)
        elif both:
            mu = (weights[0] * forward - weights[1] * backward) / (weights[0] + weights[1])
            offset = 0.0
        elif weights[0] > 0.0:
            mu, offset = forward, 0.0
        elif weights[1] > 0.0:
            mu, offset = -backward, 0.0
        else:
            return 0.0, 0.0
        if not (math.isfinite(mu) and math.isfinite(offset)):
            return 0.0, 0.0
        return max(mu, 0.0), offset

    def direction_estimates(self) -> Optional[DirectionEstimates]:
        """Return A with one B and one Coulomb level per direction, from the windows so far.

        None until both directions have been identified from (see :class:`DirectionEstimates`).
        A real drive's friction is often asymmetric; the symmetric model's B and mu are then
        compromises between the two directions, and this says by how much they differ.
        """
        normal = self._archive_sign_normal.copy()
        moment = self._archive_sign_moment.copy()
        info = self._window_info
        if info is not None and self._window_sign != 0 and self._window_ok:
            k = direction_index(self._window_sign)
            normal[k] += info.normal
            moment[k] += info.moment
        moments, weights = self._pooled_gamma()
        if not (weights[0] > 0.0 and weights[1] > 0.0):
            return None
        # Unknowns (A, B_pos, B_neg): each direction's rows see A and its own B.
        joint = np.zeros((3, 3))
        rhs = np.zeros(3)
        for k in (0, 1):
            index = [0, 1 + k]
            joint[np.ix_(index, index)] += normal[k]
            rhs[index] += moment[k]
        try:
            a_val, b_pos, b_neg = (float(x) for x in np.linalg.solve(joint, rhs))
        except np.linalg.LinAlgError:
            return None
        mu_pos = gamma_from_moments(moments[0], weights[0], a_val, b_pos)
        mu_neg = -gamma_from_moments(moments[1], weights[1], a_val, b_neg)
        values = (a_val, b_pos, b_neg, mu_pos, mu_neg)
        if not all(math.isfinite(v) for v in values):
            return None
        return DirectionEstimates(*values)


def direction_index(sign: int) -> int:
    """Index of a direction of motion in the per-direction archives: 0 forward, 1 backward."""
    return 0 if sign > 0 else 1
